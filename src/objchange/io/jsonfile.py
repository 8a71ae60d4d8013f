"""Reading JSON input files with errors that name the argument."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from objchange.core.locations import location, read_bytes


def read_json(path: str | Path, *, name: str) -> Any:
    """The parsed JSON of ``path`` (a local path or a URL, :mod:`objchange.core.locations`);
    FileNotFoundError or ValueError naming ``name`` otherwise."""
    p = location(path)
    try:
        return json.loads(read_bytes(p, name=name).decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{name}: {p} is not valid JSON ({exc})") from exc


def is_number(value: object) -> bool:
    """True for a JSON number (int or float), False for anything else, booleans included."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def box_rows(value: object) -> list[list[float]] | None:
    """A JSON ``[[x1, y1, x2, y2], ...]`` list as floats; None unless every box is a list of four
    JSON numbers (strings such as ``"250"`` and booleans are not numbers)."""
    if not isinstance(value, list) or not all(
        isinstance(b, list) and len(b) == 4 and all(is_number(v) for v in b) for b in value
    ):
        return None
    return [[float(v) for v in b] for b in value]
