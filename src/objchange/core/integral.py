"""Feature maps with their stride, integral images over every channel, and exact box means.

A feature map of shape (C, H, W) with stride ``s`` assigns cell ``(i, j)`` the pixel square
``[j s, (j + 1) s) x [i s, (i + 1) s)`` and treats the map as piecewise constant over those
squares. The mean feature of a box is then the area-weighted mean over the cells it covers,
fractions of cells included. Its integral over ``[0, u) x [0, v)`` (``u, v`` in cell units) is the
bilinear interpolation of the zero-padded integral image at ``(u, v)``, because a piecewise
constant density integrates to a function that is bilinear inside every cell. Four bilinear
look-ups per box therefore give the exact mean for any box, in O(1) per box and channel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse


@dataclass(frozen=True, eq=False)
class FeatureMap:
    """A (C, H, W) float32 feature map whose cell (i, j) covers pixels
    ``[j stride, (j + 1) stride) x [i stride, (i + 1) stride)``."""

    data: NDArray[np.float32]
    stride: float
    _integral: IntegralImage | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.data.ndim != 3 or self.data.dtype != np.float32:
            raise ValueError(
                f"data: expected float32 (C, H, W), got {self.data.dtype} {self.data.shape}"
            )
        if self.data.shape[1] < 1 or self.data.shape[2] < 1:
            raise ValueError(f"data: expected at least one cell, got shape {self.data.shape}")
        if not self.stride > 0:
            raise ValueError(f"stride: expected a positive number, got {self.stride}")

    @property
    def channels(self) -> int:
        return int(self.data.shape[0])

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(H, W) in cells."""
        return int(self.data.shape[1]), int(self.data.shape[2])

    def integral(self) -> IntegralImage:
        """The integral image of this map (made once: every method of a pair reads it)."""
        if self._integral is None:
            object.__setattr__(self, "_integral", IntegralImage.of(self))
        assert self._integral is not None
        return self._integral

    def cell_vectors(self) -> NDArray[np.float32]:
        """(H * W, C) the cell features, row-major (cell (i, j) at row i * W + j, as
        :meth:`objchange.core.grid.Grid.cell_boxes`)."""
        return np.ascontiguousarray(self.data.reshape(self.channels, -1).T)


@dataclass(frozen=True, eq=False)
class IntegralImage:
    """Zero-padded integral image of a feature map.

    ``table[i, j, c]`` (shape (H + 1, W + 1, C), float64) is the sum of channel ``c`` over cells
    ``[0, i) x [0, j)``; channels are last so that one look-up reads a contiguous vector.
    """

    table: NDArray[np.float64]
    stride: float

    @classmethod
    def of(cls, fmap: FeatureMap) -> IntegralImage:
        c, h, w = fmap.data.shape
        table = np.zeros((h + 1, w + 1, c), dtype=np.float64)
        np.cumsum(np.cumsum(fmap.data.transpose(1, 2, 0), axis=0, dtype=np.float64), axis=1,
                  out=table[1:, 1:])
        return cls(table, float(fmap.stride))

    @property
    def grid_shape(self) -> tuple[int, int]:
        return int(self.table.shape[0] - 1), int(self.table.shape[1] - 1)

    def box_sums(self, xyxy: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact integrals of the map over (N, 4) pixel boxes, clipped to the map.

        Returns:
            sums: (N, C) float64, the integral in cell-area units (a whole cell counts 1).
            areas: (N,) float64, the clipped box areas in cell units.
        """
        box = np.asarray(xyxy, dtype=np.float64)
        if box.size == 0:
            return np.zeros((0, self.table.shape[2])), np.zeros(0)
        if box.ndim != 2 or box.shape[1] != 4:
            raise ValueError(f"xyxy: expected shape (N, 4), got {box.shape}")
        if not np.isfinite(box).all():
            raise ValueError("xyxy: expected finite coordinates, got NaN or inf")
        h, w = self.grid_shape
        u = np.clip(box[:, 0::2] / self.stride, 0.0, w)  # (N, 2): u1, u2
        v = np.clip(box[:, 1::2] / self.stride, 0.0, h)  # (N, 2): v1, v2
        u2 = np.maximum(u[:, 1], u[:, 0])
        v2 = np.maximum(v[:, 1], v[:, 0])
        corners = ((u2, v2, 1.0), (u[:, 0], v2, -1.0), (u2, v[:, 0], -1.0),
                   (u[:, 0], v[:, 0], 1.0))
        # Each box is a sparse combination of 16 table entries (4 corners x 4 bilinear taps):
        # one sparse-dense product gathers them all.
        rows, cols, vals = [], [], []
        n = box.shape[0]
        for cu, cv, sign in corners:
            j = np.minimum(np.floor(cu).astype(np.intp), w - 1)
            i = np.minimum(np.floor(cv).astype(np.intp), h - 1)
            fu, fv = cu - j, cv - i
            for di, dj, weight in ((0, 0, (1 - fu) * (1 - fv)), (0, 1, fu * (1 - fv)),
                                   (1, 0, (1 - fu) * fv), (1, 1, fu * fv)):
                rows.append(np.arange(n))
                cols.append((i + di) * (w + 1) + (j + dj))
                vals.append(sign * weight)
        taps = sparse.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n, (h + 1) * (w + 1)),
        )
        sums = np.asarray(taps @ self.table.reshape((h + 1) * (w + 1), -1), dtype=np.float64)
        areas = (u2 - u[:, 0]) * (v2 - v[:, 0])
        return sums, areas

    def box_means(self, xyxy: ArrayLike) -> NDArray[np.float32]:
        """(N, C) float32 exact area-weighted mean feature of (N, 4) pixel boxes.

        Boxes are clipped to the map first. A box with no area inside the map has no mean: that
        is a ValueError naming the first such box.
        """
        sums, areas = self.box_sums(xyxy)
        empty = np.flatnonzero(areas <= 0)
        if empty.size:
            box = np.asarray(xyxy, dtype=np.float64)[empty[0]].tolist()
            raise ValueError(
                f"xyxy: expected boxes with positive area inside the "
                f"{self.grid_shape[1] * self.stride:g} x {self.grid_shape[0] * self.stride:g} px "
                f"map, got {empty.size} without, the first is box {int(empty[0])} = {box}"
            )
        return (sums / areas[:, None]).astype(np.float32)
