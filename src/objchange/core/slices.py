"""Overlapping tiles of an image, for sliced (SAHI-style) detection (pure geometry)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.grid import Grid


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


def busiest_windows(windows: ArrayLike, grid: Grid, loc: ArrayLike, count: int
                    ) -> NDArray[np.intp]:
    """Indices of the ``count`` (N, 4) ``windows`` (the grid's pixels) whose cells hold the
    highest maximum of the (h, w) cell values ``loc`` (cells a window intersects), best first,
    ties in window order; a window over no cell ranks last."""
    v = np.asarray(loc, dtype=np.float64)
    i0, i1, j0, j1 = grid.cell_ranges(windows)
    peak = np.array([v[a:b, c:d].max() if b > a and d > c else -np.inf
                     for a, b, c, d in zip(i0, i1, j0, j1, strict=True)])
    return np.argsort(-peak, kind="stable")[:count].astype(np.intp)
