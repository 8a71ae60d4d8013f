"""Overlapping tiles of an image, for sliced (SAHI-style) detection (pure geometry)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.grid import Grid


def tile_windows(width: int, height: int, tiles: tuple[int, int], overlap: float
                 ) -> NDArray[np.int64]:
    """(rows * columns, 4) int64 windows ``x0, y0, x1, y1`` (half-open pixels) of a grid of
    ``tiles`` = (rows, columns) equal tiles covering a ``width`` x ``height`` image, neighbours
    sharing ``overlap`` (in [0, 1)) of a tile's side, row by row."""
    rows, columns = tiles
    if min(rows, columns) < 1 or not 0 <= overlap < 1:
        raise ValueError(f"tiles, overlap: expected (rows, columns) of at least 1 and overlap "
                         f"in [0, 1), got {tiles!r}, {overlap!r}")
    tw = min(width, int(np.ceil(width / (columns - (columns - 1) * overlap))))
    th = min(height, int(np.ceil(height / (rows - (rows - 1) * overlap))))
    out = []
    for i in range(rows):
        for j in range(columns):
            x0 = min(width - tw, round(j * tw * (1 - overlap)))
            y0 = min(height - th, round(i * th * (1 - overlap)))
            out.append((x0, y0, x0 + tw, y0 + th))
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def busiest_windows(windows: ArrayLike, grid: Grid, loc: ArrayLike, count: int,
                    overlap: float) -> NDArray[np.intp]:
    """Indices of at most ``count`` of the (N, 4) ``windows`` (the grid's pixels, neighbours
    sharing ``overlap`` of a side) that hold the highest cells of the (h, w) cell values
    ``loc``: in the order of the cells' values (ties: row by row), a cell not yet well inside a
    chosen window (its centre at least ``overlap / 2`` of the window's side from each edge)
    chooses the window it is deepest in (the least of its four distances to the edges over the
    window's sides; ties: the first window)."""
    w = np.asarray(windows, dtype=np.float64).reshape(-1, 4)
    v = np.asarray(loc, dtype=np.float64)
    xc = (grid.x_edges[:-1] + grid.x_edges[1:]) / 2
    yc = (grid.y_edges[:-1] + grid.y_edges[1:]) / 2
    side = np.maximum(w[:, 2:] - w[:, :2], 1e-9)
    chosen: list[int] = []
    for flat in np.argsort(-v, axis=None, kind="stable").tolist():
        if len(chosen) == count:
            break
        i, j = divmod(flat, v.shape[1])
        dx = np.minimum(xc[j] - w[:, 0], w[:, 2] - xc[j]) / side[:, 0]
        dy = np.minimum(yc[i] - w[:, 1], w[:, 3] - yc[i]) / side[:, 1]
        depth = np.minimum(dx, dy)
        if chosen and depth[chosen].max() >= overlap / 2:
            continue
        best = int(np.argmax(depth))
        if depth[best] > 0 and best not in chosen:
            chosen.append(best)
    return np.array(chosen, dtype=np.intp)
