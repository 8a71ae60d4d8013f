"""The paper's evaluation: per-image 11-point interpolated AP of a LOC grid, mAP, mAP@X%recall.

A cell is a change cell when the ground truth covers more than ``min_fraction`` of it (default
0: any positive-area overlap; :func:`change_cells`, :func:`change_cells_from_mask`). Thresholding
the LOC grid at every distinct value gives one precision/recall point each, equal values entering
together (:func:`precision_recall`); AP and AP@X average the interpolated precision over the
recall levels k / 10 up to X % (:func:`interpolated_ap`). A cell that is not a change cell and is
at least :data:`DONT_CARE_FRACTION` don't care is left out (:func:`valid_cells`). A pair without
a valid change cell has no AP (None) and is left out of every mean (:func:`mean_or_none`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.grid import Grid

RECALL_LEVELS: tuple[int, ...] = (10, 20, 50, 100)
DONT_CARE_FRACTION = 0.5


def change_cells(
    changes: ArrayLike, grid: Grid, *, min_fraction: float = 0.0
) -> NDArray[np.bool_]:
    """(h, w) bool ground truth from (K, 4) change boxes in the grid's image pixels.

    A cell is a change cell when the union of the boxes covers more than ``min_fraction`` of its
    area (0: any positive-area overlap). No boxes: all False.
    """
    _check_fraction(min_fraction)
    box = np.asarray(changes, dtype=np.float64).reshape(-1, 4)
    if box.shape[0] == 0:
        return np.zeros(grid.shape, dtype=bool)
    return grid.covered_fraction(box) > min_fraction


def mask_fractions(mask: ArrayLike, grid_shape: tuple[int, int]) -> NDArray[np.float64]:
    """(h, w) float64: the fraction of each cell's area covered by the nonzero pixels of an
    (H, W) mask in query pixels; pixel (r, c) covers ``[c, c + 1) x [r, r + 1)`` (exact, also
    for fractional cell edges: a sum of non-negative pixel-overlap products, so a cell that no
    mask pixel overlaps gets exactly 0, never a round-off residue)."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"mask: expected a non-empty (H, W) array, got shape {m.shape}")
    height, width = m.shape
    grid = Grid(image_size=(float(width), float(height)), shape=grid_shape)
    oy, ox = _pixel_overlaps(grid.y_edges, height), _pixel_overlaps(grid.x_edges, width)
    cell_area = (width / grid.shape[1]) * (height / grid.shape[0])
    out: NDArray[np.float64] = (oy @ (m != 0).astype(np.float64) @ ox.T) / cell_area
    return out


def _pixel_overlaps(edges: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """(cells, n) length of cell ``[edges[k], edges[k + 1])`` inside pixel ``[p, p + 1)``."""
    pixels = np.arange(n, dtype=np.float64)[None, :]
    lo = np.maximum(edges[:-1, None], pixels)
    hi = np.minimum(edges[1:, None], pixels + 1.0)
    overlap: NDArray[np.float64] = np.clip(hi - lo, 0.0, None)
    return overlap


def change_cells_from_mask(
    mask: ArrayLike, grid_shape: tuple[int, int], *, min_fraction: float = 0.0
) -> NDArray[np.bool_]:
    """(h, w) bool ground truth from an (H, W) change mask (nonzero = change) in query pixels:
    a cell is a change cell when change pixels cover more than ``min_fraction`` of its area
    (:func:`mask_fractions`)."""
    _check_fraction(min_fraction)
    out: NDArray[np.bool_] = mask_fractions(mask, grid_shape) > min_fraction
    return out


def valid_cells(truth: ArrayLike, dont_care: ArrayLike) -> NDArray[np.bool_]:
    """(h, w) bool: the cells that count in the PR curve, given the (h, w) bool change cells
    ``truth`` and the (h, w) fraction of each cell that is don't care: change cells, and the
    other cells less than :data:`DONT_CARE_FRACTION` don't care."""
    tv, dv = np.asarray(truth), np.asarray(dont_care, dtype=np.float64)
    if tv.dtype != bool:
        raise TypeError(f"truth: expected a bool array, got {tv.dtype}")
    if tv.shape != dv.shape:
        raise ValueError(f"dont_care: expected the ground-truth shape {tv.shape}, got "
                         f"{dv.shape}")
    out: NDArray[np.bool_] = tv | (dv < DONT_CARE_FRACTION)
    return out


def _check_fraction(min_fraction: float) -> None:
    if not 0.0 <= min_fraction < 1.0:
        raise ValueError(f"min_fraction: expected a value in [0, 1), got {min_fraction}")


@dataclass(frozen=True)
class PRCurve:
    """Precision/recall at every distinct LOC threshold, highest threshold first.

    Attributes:
        thresholds: (T,) float64 distinct LOC values, descending; a cell is "change" at
            threshold t when its LOC >= t.
        true_positives: (T,) int64 change cells predicted at each threshold.
        predicted: (T,) int64 cells predicted at each threshold.
        n_positive: number of ground-truth change cells.
    """

    thresholds: NDArray[np.float64]
    true_positives: NDArray[np.int64]
    predicted: NDArray[np.int64]
    n_positive: int

    @property
    def precision(self) -> NDArray[np.float64]:
        return self.true_positives / self.predicted

    @property
    def recall(self) -> NDArray[np.float64]:
        if self.n_positive == 0:
            return np.full(self.thresholds.shape, np.nan)
        return self.true_positives / self.n_positive


def precision_recall(loc: ArrayLike, truth: ArrayLike, valid: ArrayLike | None = None) -> PRCurve:
    """PR curve of a LOC grid against a same-shape boolean ground-truth grid (ties together),
    over the cells where the same-shape bool ``valid`` is True (default: all cells)."""
    lv = np.asarray(loc, dtype=np.float64)
    tv = np.asarray(truth)
    if tv.dtype != bool:
        raise TypeError(f"truth: expected a bool array, got {tv.dtype}")
    if lv.shape != tv.shape:
        raise ValueError(f"loc: expected the ground-truth shape {tv.shape}, got {lv.shape}")
    if not np.isfinite(lv).all():
        raise ValueError("loc: expected finite values, got NaN or inf")
    keep = np.ones(tv.shape, dtype=bool) if valid is None else np.asarray(valid)
    if keep.dtype != bool or keep.shape != tv.shape:
        raise ValueError(f"valid: expected a bool array of the ground-truth shape {tv.shape}, "
                         f"got {keep.dtype} {keep.shape}")
    flat, gt = lv[keep], tv[keep]
    order = np.argsort(-flat, kind="stable")
    sorted_loc, sorted_gt = flat[order], gt[order]
    tp = np.cumsum(sorted_gt, dtype=np.int64)
    # The last position of each run of equal values closes one threshold.
    last = np.flatnonzero(np.append(sorted_loc[1:] != sorted_loc[:-1], True))
    return PRCurve(
        thresholds=sorted_loc[last],
        true_positives=tp[last],
        predicted=(last + 1).astype(np.int64),
        n_positive=int(gt.sum()),
    )


def interpolated_ap(curve: PRCurve, *, max_recall_percent: int = 100) -> float | None:
    """11-point interpolated AP over the recall levels k/10 <= max_recall_percent/100.

    The mean over those levels ``r`` of the maximum precision at recall >= r (0 where no point
    reaches r), the levels compared exactly in integers (``tp * 10 >= k * n_pos``; the VOC07
    code's ``np.arange(0, 1.1, 0.1)`` misses a recall of exactly 0.3). None when the ground truth
    has no change cell.
    """
    if not 0 <= max_recall_percent <= 100:
        raise ValueError(f"max_recall_percent: expected 0..100, got {max_recall_percent}")
    if curve.n_positive == 0:
        return None
    levels = np.arange(0, max_recall_percent // 10 + 1)
    # reaches[k, t]: the point at threshold t has recall >= k / 10, compared in integers.
    reaches = curve.true_positives[None, :] * 10 >= levels[:, None] * curve.n_positive
    best = np.where(reaches, curve.precision[None, :], 0.0).max(axis=1)
    return float(best.mean())


@dataclass(frozen=True)
class PairScores:
    """One pair's 11-point AP and AP@X (X in :data:`RECALL_LEVELS`); None without (valid) change
    cells."""

    ap: float | None
    ap_at: Mapping[int, float | None]

    def __post_init__(self) -> None:
        object.__setattr__(self, "ap_at", MappingProxyType(dict(self.ap_at)))

    def __reduce__(self) -> tuple[type[PairScores], tuple[float | None, dict[int, float | None]]]:
        # A mappingproxy does not pickle; worker processes get the plain mapping.
        return PairScores, (self.ap, dict(self.ap_at))


def pair_scores(loc: ArrayLike, truth: ArrayLike, valid: ArrayLike | None = None) -> PairScores:
    """AP and AP@X of one pair's LOC grid against its (same-shape, bool) change cells, over its
    ``valid`` cells (same-shape bool; default all) (AP@100 equals AP)."""
    curve = precision_recall(loc, truth, valid)
    return PairScores(interpolated_ap(curve),
                      {x: interpolated_ap(curve, max_recall_percent=x) for x in RECALL_LEVELS})


def mean_or_none(values: Iterable[float | None]) -> float | None:
    """Mean of the values that are not None; None when there are none."""
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None
