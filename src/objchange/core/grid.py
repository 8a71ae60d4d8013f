"""The coarse image grid that LOC values and ground truth live on.

A grid of ``h x w`` cells over a ``W x H`` image: cell ``(i, j)`` covers
``x in [j W / w, (j + 1) W / w)`` and ``y in [i H / h, (i + 1) H / h)``. For the LOC grid of a
working image whose sides are multiples of 32, ``(h, w) = (H / 32, W / 32)`` and every cell is a
32 x 32 pixel square. A box *intersects* a cell when their overlap has positive area: touching
edges do not count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

CELL_SIZE = 32


def grid_shape_for(width: int, height: int, *, cell_size: int = CELL_SIZE) -> tuple[int, int]:
    """(h, w) = (floor(height / cell_size), floor(width / cell_size)), the paper's LOC grid."""
    if width < cell_size or height < cell_size:
        raise ValueError(
            f"image: expected at least {cell_size} x {cell_size} px for a LOC grid, "
            f"got {width} x {height}"
        )
    return height // cell_size, width // cell_size


def cell_edges(size: float, n: int) -> NDArray[np.float64]:
    """(n + 1,) strictly increasing edges ``k * size / n`` of ``n`` equal cells over
    ``[0, size)``; the first is exactly 0 and the last exactly ``size`` (``k * (size / n)`` can
    fall short of ``size`` in float64, e.g. ``25 * (253 / 25) < 253``)."""
    edges = np.arange(n + 1, dtype=np.float64) * size / n
    edges[-1] = size
    return edges


@dataclass(frozen=True)
class Grid:
    """An ``h x w`` cell grid over an ``image_size = (W, H)`` image."""

    image_size: tuple[float, float]
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        h, w = self.shape
        if h < 1 or w < 1:
            raise ValueError(f"shape: expected at least one cell (h, w >= 1), got {self.shape}")
        if not (self.image_size[0] > 0 and self.image_size[1] > 0):
            raise ValueError(f"image_size: expected positive (W, H), got {self.image_size}")

    @property
    def x_edges(self) -> NDArray[np.float64]:
        return cell_edges(self.image_size[0], self.shape[1])

    @property
    def y_edges(self) -> NDArray[np.float64]:
        return cell_edges(self.image_size[1], self.shape[0])

    def cell_boxes(self) -> NDArray[np.float64]:
        """(h * w, 4) float64 pixel xyxy of every cell, row-major: cell (i, j) is row i * w + j."""
        h, w = self.shape
        xe, ye = self.x_edges, self.y_edges
        jj, ii = np.meshgrid(np.arange(w), np.arange(h))
        j, i = jj.reshape(-1), ii.reshape(-1)
        return np.stack([xe[j], ye[i], xe[j + 1], ye[i + 1]], axis=1)

    def cell_ranges(
        self, xyxy: ArrayLike
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        """Cells each of (N, 4) boxes intersects with positive area: rows ``[i0, i1)`` and
        columns ``[j0, j1)``; a box that intersects no cell gets an empty range."""
        box = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
        h, w = self.shape
        xe, ye = self.x_edges, self.y_edges
        j0 = np.clip(np.searchsorted(xe, box[:, 0], side="right") - 1, 0, w)
        j1 = np.clip(np.searchsorted(xe, box[:, 2], side="left"), 0, w)
        i0 = np.clip(np.searchsorted(ye, box[:, 1], side="right") - 1, 0, h)
        i1 = np.clip(np.searchsorted(ye, box[:, 3], side="left"), 0, h)
        empty = (box[:, 2] <= box[:, 0]) | (box[:, 3] <= box[:, 1])
        j1 = np.where(empty | (j1 < j0), j0, j1)
        i1 = np.where(empty | (i1 < i0), i0, i1)
        return i0, i1, j0, j1

    def paint(self, xyxy: ArrayLike, values: ArrayLike) -> NDArray[np.float64]:
        """(h, w) float64: per cell, the sum of ``values`` (N,) of the boxes intersecting it."""
        i0, i1, j0, j1 = self.cell_ranges(xyxy)
        val = np.asarray(values, dtype=np.float64).reshape(-1)
        h, w = self.shape
        diff = np.zeros((h + 1, w + 1), dtype=np.float64)
        np.add.at(diff, (i0, j0), val)
        np.add.at(diff, (i0, j1), -val)
        np.add.at(diff, (i1, j0), -val)
        np.add.at(diff, (i1, j1), val)
        out: NDArray[np.float64] = np.cumsum(np.cumsum(diff, axis=0), axis=1)[:h, :w]
        return out

    def covered_fraction(self, xyxy: ArrayLike) -> NDArray[np.float64]:
        """(h, w) float64: the exact fraction of each cell's area covered by the union of the
        (N, 4) boxes (coordinate compression over box and cell edges)."""
        box = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
        h, w = self.shape
        xs = np.unique(np.concatenate([self.x_edges, np.clip(box[:, 0::2].ravel(), 0,
                                                              self.image_size[0])]))
        ys = np.unique(np.concatenate([self.y_edges, np.clip(box[:, 1::2].ravel(), 0,
                                                              self.image_size[1])]))
        # Elementary rectangles [xs[a], xs[a+1]) x [ys[b], ys[b+1]) covered by some box.
        a0 = np.searchsorted(xs, np.clip(box[:, 0], 0, self.image_size[0]))
        a1 = np.searchsorted(xs, np.clip(box[:, 2], 0, self.image_size[0]))
        b0 = np.searchsorted(ys, np.clip(box[:, 1], 0, self.image_size[1]))
        b1 = np.searchsorted(ys, np.clip(box[:, 3], 0, self.image_size[1]))
        nx, ny = xs.size - 1, ys.size - 1
        diff = np.zeros((ny + 1, nx + 1), dtype=np.int64)
        np.add.at(diff, (b0, a0), 1)
        np.add.at(diff, (b0, a1), -1)
        np.add.at(diff, (b1, a0), -1)
        np.add.at(diff, (b1, a1), 1)
        covered = np.cumsum(np.cumsum(diff, axis=0), axis=1)[:ny, :nx] > 0
        area = np.outer(np.diff(ys), np.diff(xs)) * covered
        col = np.clip(np.searchsorted(self.x_edges, xs[:-1], side="right") - 1, 0, w - 1)
        row = np.clip(np.searchsorted(self.y_edges, ys[:-1], side="right") - 1, 0, h - 1)
        per_cell = np.zeros((h, w), dtype=np.float64)
        np.add.at(per_cell, (row[:, None], col[None, :]), area)
        cell_area = np.outer(np.diff(self.y_edges), np.diff(self.x_edges))
        out: NDArray[np.float64] = per_cell / cell_area
        return out
