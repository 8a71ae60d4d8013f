"""Overlapping tiles of an image, for sliced (SAHI-style) detection (pure geometry)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def tile_windows(width: int, height: int, tiles: int, overlap: float) -> NDArray[np.int64]:
    """(tiles * tiles, 4) int64 windows ``x0, y0, x1, y1`` (half-open pixels) of a ``tiles`` x
    ``tiles`` grid of equal tiles covering a ``width`` x ``height`` image, neighbours sharing
    ``overlap`` (in [0, 1)) of a tile's side, row by row."""
    if tiles < 1 or not 0 <= overlap < 1:
        raise ValueError(f"tiles, overlap: expected tiles >= 1 and overlap in [0, 1), got "
                         f"{tiles!r}, {overlap!r}")
    tw = min(width, int(np.ceil(width / (tiles - (tiles - 1) * overlap))))
    th = min(height, int(np.ceil(height / (tiles - (tiles - 1) * overlap))))
    out = []
    for i in range(tiles):
        for j in range(tiles):
            x0 = min(width - tw, round(j * tw * (1 - overlap)))
            y0 = min(height - th, round(i * th * (1 - overlap)))
            out.append((x0, y0, x0 + tw, y0 + th))
    return np.array(out, dtype=np.int64).reshape(-1, 4)
