"""Pixel-level metrics of LOC grids, as change-detection papers report them (F1, IoU).

Each pixel has a value: its own in a pixel-level map (``loc_pixels``, :func:`map_counts`;
``pixel_source`` "loc_pixels"), else the LOC of the grid cell that contains its centre
(:func:`pixel_cells`; "loc"); it is predicted change at threshold ``t`` when its value >= t, and
don't-care pixels count neither way. Set level (:func:`best_f1`): TP, FP and FN summed over all
pairs, reported at the distinct value that maximises that F1 (the highest among ties), with
precision, recall and IoU = TP / (TP + FP + FN); None when no pair has a change pixel.
``F1_per_image``: the mean of each pair's own best F1 over pairs with a change pixel. Counts are
kept per distinct value, so they merge exactly across pairs (:func:`merge`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.grid import Grid

PIXEL_METRIC_NAMES: tuple[str, ...] = ("F1", "precision", "recall", "IoU", "threshold")
#: What a pixel's value comes from: its grid cell, or a pixel-level map.
PIXEL_SOURCES: tuple[str, ...] = ("loc", "loc_pixels")


@dataclass(frozen=True)
class PixelCounts:
    """Change and no-change pixels per distinct LOC value.

    Attributes:
        values: (T,) float64 distinct LOC values, ascending.
        positives: (T,) int64 valid change pixels whose LOC is each value.
        negatives: (T,) int64 valid no-change pixels whose LOC is each value.
    """

    values: NDArray[np.float64]
    positives: NDArray[np.int64]
    negatives: NDArray[np.int64]

    @property
    def n_positive(self) -> int:
        return int(self.positives.sum())


def pixel_cells(image_size: tuple[int, int], grid_shape: tuple[int, int]) -> NDArray[np.intp]:
    """(H, W) flat index ``i * w + j`` of the cell of an (h, w) grid over a ``(W, H)`` image that
    contains each pixel's centre."""
    width, height = image_size
    grid = Grid((float(width), float(height)), grid_shape)
    h, w = grid.shape
    rows = np.clip(np.searchsorted(grid.y_edges, np.arange(height) + 0.5, side="right") - 1,
                   0, h - 1)
    cols = np.clip(np.searchsorted(grid.x_edges, np.arange(width) + 0.5, side="right") - 1,
                   0, w - 1)
    out: NDArray[np.intp] = rows[:, None] * w + cols[None, :]
    return out


@dataclass(frozen=True)
class CellPixels:
    """What :func:`pixel_counts` needs of a pair's ground truth for one grid shape: its valid
    change and no-change pixels counted per cell of an (h, w) grid (a pixel in the cell that
    contains its centre), so the methods of a pair count them once.

    Attributes:
        grid_shape: (h, w).
        positives, negatives: (h * w,) int64 counts per flat cell index ``i * w + j``.
    """

    grid_shape: tuple[int, int]
    positives: NDArray[np.int64]
    negatives: NDArray[np.int64]

    @classmethod
    def of(cls, change: ArrayLike, valid: ArrayLike | None, grid_shape: tuple[int, int]
           ) -> CellPixels:
        """Counts of an (H, W) bool change mask and optional (H, W) bool valid mask (default
        all) per cell of a ``grid_shape`` grid."""
        cv = np.asarray(change)
        if cv.dtype != bool or cv.ndim != 2:
            raise TypeError(f"change: expected an (H, W) bool array, got {cv.dtype} {cv.shape}")
        keep = np.ones(cv.shape, dtype=bool) if valid is None else np.asarray(valid)
        if keep.dtype != bool or keep.shape != cv.shape:
            raise ValueError(f"valid: expected a bool array of the change mask's shape "
                             f"{cv.shape}, got {keep.dtype} {keep.shape}")
        height, width = cv.shape
        cells = pixel_cells((width, height), grid_shape)
        n_cells = grid_shape[0] * grid_shape[1]
        return cls(grid_shape, np.bincount(cells[keep & cv], minlength=n_cells),
                   np.bincount(cells[keep & ~cv], minlength=n_cells))

    def counts(self, loc: ArrayLike) -> PixelCounts:
        """The :class:`PixelCounts` of an (h, w) LOC grid of this shape."""
        lv = _checked_loc(loc)
        if lv.shape != self.grid_shape:
            raise ValueError(f"loc: expected a grid of shape {self.grid_shape}, got {lv.shape}")
        return _collapse(lv.ravel(), self.positives, self.negatives)


def map_counts(values: ArrayLike, change: ArrayLike, valid: ArrayLike | None = None
               ) -> PixelCounts:
    """The :class:`PixelCounts` of one pair's (H, W) pixel-level map (each pixel its own value)
    against (H, W) bool change pixels and optional (H, W) bool valid pixels (default all)."""
    lv = _checked_loc(values)
    cv = np.asarray(change)
    if cv.dtype != bool or cv.shape != lv.shape:
        raise ValueError(f"change: expected a bool mask of the map's shape {lv.shape}, got "
                         f"{cv.dtype} {cv.shape}")
    keep = np.ones(cv.shape, dtype=bool) if valid is None else np.asarray(valid)
    if keep.dtype != bool or keep.shape != cv.shape:
        raise ValueError(f"valid: expected a bool array of the map's shape {lv.shape}, got "
                         f"{keep.dtype} {keep.shape}")
    return _collapse(lv[keep], cv[keep].astype(np.int64), (~cv[keep]).astype(np.int64))


def _checked_loc(loc: ArrayLike) -> NDArray[np.float64]:
    lv = np.asarray(loc, dtype=np.float64)
    if lv.ndim != 2 or lv.size == 0:
        raise ValueError(f"loc: expected a non-empty (h, w) grid, got shape {lv.shape}")
    if not np.isfinite(lv).all():
        raise ValueError("loc: expected finite values, got NaN or inf")
    return lv


def pixel_counts(
    loc: ArrayLike, change: ArrayLike, valid: ArrayLike | None = None
) -> PixelCounts:
    """The :class:`PixelCounts` of one pair: (h, w) LOC grid, (H, W) bool change pixels and
    optional (H, W) bool valid pixels (default all). Values with no valid pixel are dropped."""
    lv = _checked_loc(loc)
    return CellPixels.of(change, valid, (lv.shape[0], lv.shape[1])).counts(lv)


def _collapse(values: NDArray[np.float64], pos: NDArray[np.integer],
              neg: NDArray[np.integer]) -> PixelCounts:
    """Counts summed per distinct value (ascending), values without any pixel dropped."""
    distinct, inverse = np.unique(values, return_inverse=True)
    # Float64 sums of integer counts are exact below 2**53 pixels.
    p = np.bincount(inverse.ravel(), weights=pos, minlength=distinct.size).astype(np.int64)
    n = np.bincount(inverse.ravel(), weights=neg, minlength=distinct.size).astype(np.int64)
    used = (p + n) > 0
    return PixelCounts(distinct[used], p[used], n[used])


def merge(counts: Iterable[PixelCounts]) -> PixelCounts:
    """The exact counts of several pairs together (equal LOC values pooled)."""
    items = list(counts)
    if not items:
        return PixelCounts(np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64))
    return _collapse(np.concatenate([c.values for c in items]),
                     np.concatenate([c.positives for c in items]),
                     np.concatenate([c.negatives for c in items]))


@dataclass(frozen=True)
class PixelScores:
    """F1, precision, recall and IoU at ``threshold`` (prediction = LOC >= threshold)."""

    F1: float
    precision: float
    recall: float
    IoU: float
    threshold: float

    def as_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in PIXEL_METRIC_NAMES}


@dataclass(frozen=True)
class PixelMetrics:
    """One method's pixel-level metrics: the set-level best-F1 scores (``best``) and the mean
    per-pair best F1 (``f1_per_image``); None where no pair has a change pixel. ``source``:
    what the pixels' values came from, ``"loc"`` (their cells) or ``"loc_pixels"`` (the
    pixel-level maps)."""

    best: PixelScores | None = None
    f1_per_image: float | None = None
    source: str = "loc"

    def to_json(self) -> dict[str, Any]:
        """``{"pixel": {"F1", "precision", "recall", "IoU", "threshold"} or null,
        "F1_per_image": number or null, "pixel_source": "loc" or "loc_pixels"}``."""
        return {"pixel": None if self.best is None else self.best.as_dict(),
                "F1_per_image": self.f1_per_image, "pixel_source": self.source}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], *, name: str = "metrics") -> PixelMetrics:
        """The inverse of :meth:`to_json` (absent keys: None, as in files written before the
        pixel metrics); ValueError naming ``name`` for a malformed entry."""
        def number(value: object, key: str) -> float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{name}[{key!r}]: expected a number, got {value!r}")
            return float(value)

        raw = obj.get("pixel")
        if raw is not None and not (isinstance(raw, Mapping)
                                    and set(raw) == set(PIXEL_METRIC_NAMES)):
            raise ValueError(f"{name}['pixel']: expected null or an object with "
                             f"{list(PIXEL_METRIC_NAMES)}, got {raw!r}")
        best = None if raw is None else PixelScores(
            *(number(raw[k], f"pixel.{k}") for k in PIXEL_METRIC_NAMES))
        per_image = obj.get("F1_per_image")
        source = obj.get("pixel_source", "loc")
        if source not in PIXEL_SOURCES:
            raise ValueError(f"{name}['pixel_source']: expected one of {list(PIXEL_SOURCES)}, "
                             f"got {source!r}")
        return cls(best, None if per_image is None else number(per_image, "F1_per_image"),
                   str(source))


def best_f1(counts: PixelCounts) -> PixelScores | None:
    """The scores at the distinct LOC value that maximises F1 (the highest among ties); None
    when there is no change pixel."""
    n_pos = counts.n_positive
    if n_pos == 0:
        return None
    tp = np.cumsum(counts.positives[::-1])
    fp = np.cumsum(counts.negatives[::-1])
    fn = n_pos - tp
    f1 = 2 * tp / (2 * tp + fp + fn)
    k = int(np.argmax(f1))
    return PixelScores(
        F1=float(f1[k]), precision=float(tp[k] / (tp[k] + fp[k])), recall=float(tp[k] / n_pos),
        IoU=float(tp[k] / (tp[k] + fp[k] + fn[k])), threshold=float(counts.values[::-1][k]),
    )


@dataclass
class PixelF1:
    """Accumulates pixel counts per pair: ``update`` per pair, ``merge`` another accumulator,
    ``compute`` the metrics, ``reset``."""

    per_pair: dict[str, PixelCounts] = field(default_factory=dict)
    source: str = "loc"

    def update(self, pair_id: str, loc: ArrayLike, change: ArrayLike,
               valid: ArrayLike | None = None) -> PixelScores | None:
        """Count one pair (once per pair id); returns its own best-F1 scores."""
        lv = _checked_loc(loc)
        return self.update_cells(pair_id, lv, CellPixels.of(change, valid,
                                                             (lv.shape[0], lv.shape[1])))

    def update_cells(self, pair_id: str, loc: ArrayLike, cells: CellPixels
                     ) -> PixelScores | None:
        """:meth:`update` with the pair's truth already counted per cell (:class:`CellPixels`,
        shared by the methods of a pair)."""
        return self.update_counts(pair_id, cells.counts(loc))

    def update_counts(self, pair_id: str, counts: PixelCounts) -> PixelScores | None:
        """:meth:`update` with the pair already counted (e.g. :func:`map_counts`)."""
        if pair_id in self.per_pair:
            raise ValueError(f"pair_id: expected a new pair id, got {pair_id!r} a second time")
        self.per_pair[pair_id] = counts
        return best_f1(counts)

    def merge(self, other: PixelF1) -> None:
        """Add ``other``'s pairs (pair ids must not repeat)."""
        twice = sorted(set(self.per_pair) & set(other.per_pair))
        if twice:
            raise ValueError(f"other: expected new pair ids, got {twice[:3]} a second time")
        self.per_pair.update(other.per_pair)

    def compute(self) -> PixelMetrics:
        overall = best_f1(merge(self.per_pair.values()))
        own = [s.F1 for s in map(best_f1, self.per_pair.values()) if s is not None]
        return PixelMetrics(overall, float(np.mean(own)) if own else None, self.source)

    def reset(self) -> None:
        self.per_pair.clear()
