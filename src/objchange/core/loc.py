"""Likelihood of change (LOC): nearest-neighbour distances and the LOC grid.

The LOC of a query object is the Euclidean distance from its feature to the nearest reference
feature. The LOC of a grid cell is the weighted mean LOC of the boxes intersecting it (positive
area overlap, see :class:`objchange.core.grid.Grid`), with a weight per proposal source.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.boxes import Boxes, all_sources
from objchange.core.errors import InputError
from objchange.core.grid import Grid

#: LOC of a query feature with nothing to compare with: the largest distance between two
#: L2-normalised vectors (antipodal unit vectors are 2 apart).
MAX_DISTANCE = 2.0

DEFAULT_SOURCE_WEIGHTS: Mapping[str, float] = MappingProxyType(
    {"supervised": 1.0, "unsupervised": 1.0 / 20.0, "grid": 1.0, "keypoint": 1.0}
)


def nearest_neighbour_distance(
    query: ArrayLike, reference: ArrayLike, *, chunk: int = 4096
) -> tuple[NDArray[np.float32], NDArray[np.intp]]:
    """Exact nearest-neighbour Euclidean distance of each query vector among reference vectors.

    Args:
        query: (N, C) vectors.
        reference: (M, C) vectors.
        chunk: query rows per block (bounds memory at ``chunk * M`` floats).

    Returns:
        distances: (N,) float32; :data:`MAX_DISTANCE` for every query when M == 0.
        indices: (N,) index of the nearest reference vector (lowest index on ties); -1 when M == 0.
    """
    q = np.asarray(query, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if q.ndim != 2:
        raise ValueError(f"query: expected shape (N, C), got {q.shape}")
    if r.ndim != 2 or (r.shape[0] and r.shape[1] != q.shape[1]):
        raise ValueError(f"reference: expected shape (M, {q.shape[1]}), got {r.shape}")
    if chunk < 1:
        raise ValueError(f"chunk: expected a positive integer, got {chunk}")
    n = q.shape[0]
    if r.shape[0] == 0:
        return np.full(n, MAX_DISTANCE, np.float32), np.full(n, -1, np.intp)
    # The search runs in float32 (one BLAS product per chunk: ||r||^2 - 2 q.r ranks the same as
    # the squared distance); the winner's distance is then recomputed exactly in float64.
    q32, r32 = q.astype(np.float32), r.astype(np.float32)
    r_sq = np.einsum("ij,ij->i", r32, r32)
    idx = np.empty(n, dtype=np.intp)
    for start in range(0, n, chunk):
        score = r_sq[None, :] - 2.0 * (q32[start : start + chunk] @ r32.T)
        idx[start : start + chunk] = np.argmin(score, axis=1)
    dist = np.linalg.norm(q - r[idx], axis=1).astype(np.float32)
    return dist, idx


@dataclass(frozen=True)
class SourceWeights:
    """Grid weight per proposal source (the paper: supervised 1, unsupervised 1/20)."""

    weights: Mapping[str, float] = field(default_factory=lambda: DEFAULT_SOURCE_WEIGHTS)

    def __post_init__(self) -> None:
        full = dict(DEFAULT_SOURCE_WEIGHTS)
        for name, value in self.weights.items():
            if name not in all_sources():
                raise InputError("weights", f"expected keys among {list(all_sources())}, got "
                                 f"{name!r}")
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"weights[{name!r}]",
                                 f"expected a finite weight >= 0, got {value:g}")
            full[name] = float(value)
        object.__setattr__(self, "weights", MappingProxyType(full))

    def __reduce__(self) -> tuple[type[SourceWeights], tuple[dict[str, float]]]:
        # A mappingproxy does not pickle; worker processes get the plain mapping.
        return SourceWeights, (dict(self.weights),)

    def of(self, boxes: Boxes) -> NDArray[np.float64]:
        """(N,) weight of each box by its source.

        Raises:
            ValueError: a box's source has no weight (an added source needs one).
        """
        table = np.array([self.weights.get(s, np.nan) for s in all_sources()], dtype=np.float64)
        weights: NDArray[np.float64] = table[boxes.sources.astype(np.intp)]
        if np.isnan(weights).any():
            missing = sorted({s for s, w in zip(boxes.source_names, weights, strict=True)
                              if np.isnan(w)})
            raise ValueError(f"weights: expected a weight for every source, got none for "
                             f"{missing}")
        return weights


def loc_grid(
    xyxy: ArrayLike, loc: ArrayLike, weights: ArrayLike, grid: Grid
) -> NDArray[np.float32]:
    """(h, w) float32 LOC grid: per cell, the weighted mean LOC of the boxes intersecting it.

    Args:
        xyxy: (N, 4) boxes in the grid's image pixels.
        loc: (N,) LOC per box.
        weights: (N,) weight per box (>= 0).
        grid: the cell grid.

    Cells that no box with positive weight intersects get 0; so does every cell when N == 0.
    """
    box = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    lv = np.asarray(loc, dtype=np.float64).reshape(-1)
    wv = np.asarray(weights, dtype=np.float64).reshape(-1)
    if lv.shape[0] != box.shape[0] or wv.shape[0] != box.shape[0]:
        raise ValueError(
            f"loc, weights: expected ({box.shape[0]},) each, got {lv.shape} and {wv.shape}"
        )
    if (wv < 0).any() or not np.isfinite(wv).all():
        raise ValueError("weights: expected finite values >= 0")
    num = grid.paint(box, wv * lv)
    den = grid.paint(box, wv)
    # Integer counts are exact in float64, unlike prefix-sum differences of real weights.
    count = grid.paint(box, (wv > 0).astype(np.float64))
    out = np.divide(num, den, out=np.zeros_like(num), where=count > 0.5)
    return out.astype(np.float32)
