"""Numbered run folders (``runs/detect/1``, ``2``, ...) for outputs when none is given, as
ultralytics does."""

from __future__ import annotations

import re
from pathlib import Path

#: Where ``objchange detect`` writes without ``--out`` (relative to the working folder).
DETECT_RUNS = Path("runs") / "detect"

_NUMBER = re.compile(r"[0-9]+")


def next_run_folder(root: str | Path = DETECT_RUNS) -> Path:
    """Create and return ``root/N``, N one more than the largest number naming an entry of
    ``root`` (1 in a new or empty ``root``); race-safe: a number another process took meanwhile
    is skipped."""
    base = Path(root)
    base.mkdir(parents=True, exist_ok=True)
    n = max((int(p.name) for p in base.iterdir() if _NUMBER.fullmatch(p.name)), default=0) + 1
    while True:
        folder = base / str(n)
        try:
            folder.mkdir()
        except FileExistsError:
            n += 1
            continue
        return folder
