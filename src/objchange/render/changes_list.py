"""HTML of a result's change objects and verdict (its ``"changes"`` record,
:meth:`objchange.changes.Changes.to_json`), for the experiment's report and the drive's page."""

from __future__ import annotations

import html

from objchange.changes import Changes, changes_from_json


def changes_or_none(value: object) -> Changes | None:
    """The :class:`Changes` a ``Changes.to_json()`` record holds; None when ``value`` is not
    one (missing, or written by another version)."""
    try:
        return changes_from_json(value, name="changes")
    except ValueError:
        return None


def verdict_text(changes: Changes) -> str:
    """``changed (score 0.83 >= 0.50), 2 change objects`` or ``no change found (score 0.12 <
    0.50)``, and the objects' count where there are any."""
    if changes.changed:
        verdict = f"changed (score {changes.score:.2f} >= {changes.threshold:.2f})"
    else:
        verdict = f"no change found (score {changes.score:.2f} < {changes.threshold:.2f})"
    count = len(changes.objects)
    return verdict + (f", {count} change object{'s' * (count != 1)}" if count else "")


def changes_html(changes: Changes, *, title: str = "") -> str:
    """A ``<div class="changes">``: ``title``, the verdict and one list item per object (its
    caption, e.g. ``new person 0.91``, the image it is in and its box)."""
    e = html.escape
    head = f"<b>{e(title)}</b>: " if title else ""
    items = "".join(
        f'<li><span class="caption">{e(o.caption)}</span> in the {e(o.image)} at '
        f'[{", ".join(f"{v:.0f}" for v in o.box)}]</li>' for o in changes.objects)
    return (f'<div class="changes"><p>{head}{e(verdict_text(changes))}</p>'
            + (f"<ul>{items}</ul>" if items else "") + "</div>")
