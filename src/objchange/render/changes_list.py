"""HTML of a result's change objects and verdict (its ``"changes"`` record,
:meth:`objchange.changes.Changes.to_json`), for the experiment's report and the drive's page."""

from __future__ import annotations

import html

from objchange.changes import ChangeObject, Changes


def changes_from_json(value: object) -> Changes | None:
    """The :class:`Changes` a ``Changes.to_json()`` record holds; None when ``value`` is not
    one (missing, or written by another version)."""
    if not isinstance(value, dict) or not isinstance(value.get("objects", []), list):
        return None
    try:
        objects = tuple(ChangeObject(tuple(float(v) for v in o["box"]),  # type: ignore[arg-type]
                                     o["kind"], o["image"], o.get("label"), float(o["score"]))
                        for o in value.get("objects", []))
        return Changes(objects, float(value["score"]), float(value["threshold"]))
    except (KeyError, TypeError, ValueError, AttributeError):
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
