"""Reading JSON input files with errors that name the argument, and checking boxes read."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.locations import location, read_bytes


def _parse_int(text: str) -> int | float:
    """A JSON integer; one too long for Python's integer parsing limit (4,300 digits by
    default) as a float (+-inf), so that checks downstream report it as not finite."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def read_json(path: str | Path, *, name: str) -> Any:
    """The parsed JSON of ``path`` (a local path or a URL, :mod:`objchange.core.locations`);
    FileNotFoundError or ValueError naming ``name`` otherwise. ``NaN``, ``Infinity``, numbers
    beyond the float range (``1e400``) and integers longer than Python parses read as float
    NaN / +-inf: callers check what must be finite."""
    p = location(path)
    try:
        return json.loads(read_bytes(p, name=name).decode("utf-8"), parse_int=_parse_int)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{name}: {p} is not valid JSON ({exc})") from exc


#: The types of JSON numbers as :func:`json.loads` makes them (``bool`` is not among them).
_NUMBER_TYPES = frozenset({int, float})


def box_rows(value: object) -> list[list[float]] | None:
    """A JSON ``[[x1, y1, x2, y2], ...]`` list as floats (an integer beyond the float range as
    +-inf); None unless every box is a list of four JSON numbers (strings such as ``"250"`` and
    booleans are not numbers)."""
    if not isinstance(value, list):
        return None
    rows = []
    for box in value:
        if (not isinstance(box, list) or len(box) != 4
                or not all(map(_NUMBER_TYPES.__contains__, map(type, box)))):
            return None
        try:
            rows.append([float(v) for v in box])
        except OverflowError:
            rows.append([_float(v) for v in box])
    return rows


def _float(value: float) -> float:
    """``value`` as a float; an integer beyond the float range as +-inf."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def box_error(boxes: NDArray[np.float64], *, what: str = "boxes", label: str = "box {k}"
              ) -> str | None:
    """Why (K, 4) xyxy ``boxes`` (called ``what``) are not valid (not finite, or not x2 > x1 and
    y2 > y1), naming the first bad one as ``label`` (``{k}`` in it: its index) ``= [...]``; None
    when they all are."""
    finite = np.isfinite(boxes).all(axis=1)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        return f"expected finite {what}, got {label.replace('{k}', str(k))} = {boxes[k].tolist()}"
    bad = np.flatnonzero((boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1]))
    if bad.size:
        k = int(bad[0])
        return (f"expected {what} with x2 > x1 and y2 > y1, got {label.replace('{k}', str(k))} "
                f"= {boxes[k].tolist()}")
    return None
