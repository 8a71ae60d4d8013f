"""One-line descriptions of what a method did (its result's ``info``), for the CLI and reports."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from objchange.changes import Changes
from objchange.result import ChangeResult


def alignment_text(summary: Mapping[str, Any]) -> str:
    """One alignment's :meth:`objchange.core.align.Alignment.summary` in words, e.g.
    ``"homography found (412 inliers of 655 matches, median error 1.31 px)"``."""
    model = summary.get("model", "homography")
    if summary.get("found"):
        error = summary.get("error_px")
        err = "" if error is None else f", median error {float(error):.2f} px"
        return (f"{model} found ({summary.get('inliers', 0)} inliers of "
                f"{summary.get('matches', 0)} matches{err})")
    return f"{model} not found ({summary.get('matches', 0)} matches)"


def alignment_line(info: Mapping[str, Any]) -> str | None:
    """``"alignment: ..."`` for a result ``info`` with an ``"alignment"`` summary; None when the
    method did not align."""
    summary = info.get("alignment")
    if summary is None:
        return None
    tail = "" if summary.get("found") else "; compared at the identity only"
    return f"alignment: {alignment_text(summary)}{tail}"


def result_lines(result: ChangeResult, *, label: str = "top change object") -> list[str]:
    """The lines the CLI prints after a detection: the verdict with its best change object
    (when the result has one; else the top proposal, when there is one) and the alignment (when
    the method aligned)."""
    lines = [] if result.changes is None else [verdict_line(result.changes)]
    top = result.top_objects(1) if result.changes is None else result.objects[:0]
    if len(top):
        name = top.label_names()[0] or top.source_names[0]
        lines.append(f"{label}: {name} at {[round(float(v)) for v in top.xyxy[0]]}, "
                     f"LOC {float(top.data['loc'][0]):.3f}")
    alignment = alignment_line(result.info)
    if alignment is not None:
        lines.append(alignment)
    return lines


def verdict_line(changes: Changes) -> str:
    """``changed: yes (score 0.93, threshold 0.50); new cat 0.91 at [40, 300, 250, 440]`` (the
    best change object, when there is one), or ``changed: no (score 0.08, threshold 0.50)``."""
    head = (f"changed: {'yes' if changes.changed else 'no'} (score {changes.score:.2f}, "
            f"threshold {changes.threshold:.2f})")
    if not changes.changed or not changes.objects:
        return head
    best = changes.objects[0]
    where = "" if best.image == "query" else " in the reference"
    return f"{head}; {best.caption} at {[round(v) for v in best.box]}{where}"
