"""Reading JSON input files with errors that name the argument."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_json(path: str | Path, *, name: str) -> Any:
    """The parsed JSON of ``path``; FileNotFoundError or ValueError naming ``name`` otherwise."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{name}: no such file: {p}")
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{name}: {p} is not valid JSON ({exc})") from exc
