"""Boxes: a frozen set of axis-aligned boxes with scores, class labels and a source per box.

Coordinates are float32 xyxy in continuous, half-open pixel coordinates: a box covers
``x1 <= x < x2`` and ``y1 <= y < y2``, so its width is ``x2 - x1``. The pixel with integer index
``(row r, column c)`` covers ``[c, c + 1) x [r, r + 1)``. Conversions from other conventions
(OpenCV's 1-based inclusive corners, darknet's normalised centre/size) live here and only here.

A box's *source* is a name (:data:`SOURCES`: ``supervised``, ``unsupervised``, ``grid``,
``keypoint``); a component adds one of its own with :func:`add_source`. Boxes hold each source as
an int8 code, the same in every process for the built-in ones; :meth:`Boxes.to_arrays` adds the
names of the codes when a box has an added source, so they read back by name elsewhere.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: A box source's name: a lower-case identifier (see :func:`add_source`).
Source = str
#: The built-in sources, by code (codes are stored: never reorder them).
SOURCES: tuple[Source, ...] = ("supervised", "unsupervised", "grid", "keypoint")
_SOURCE_NAME = re.compile(r"[a-z][a-z0-9_]*")
_CODES: dict[str, int] = {name: code for code, name in enumerate(SOURCES)}
NO_LABEL = -1


def add_source(source: str) -> str:
    """Make ``source`` a box source (nothing if it is one already); returns it.

    Raises:
        ValueError: ``source`` is not a lower-case identifier (``[a-z][a-z0-9_]*``), or the int8
            codes are all taken.
    """
    if not isinstance(source, str) or not _SOURCE_NAME.fullmatch(source):
        raise ValueError(f"source: expected a lower-case identifier ([a-z][a-z0-9_]*), "
                         f"got {source!r}")
    if source not in _CODES:
        if len(_CODES) > np.iinfo(np.int8).max:
            raise ValueError(f"source: expected at most {len(_CODES)} sources, got {source!r}")
        _CODES[source] = len(_CODES)
    return source


def all_sources() -> tuple[Source, ...]:
    """Every source, by code: :data:`SOURCES`, then those :func:`add_source` added."""
    return tuple(_CODES)


def source_code(source: str) -> int:
    """The code of ``source``; ValueError naming the valid ones otherwise."""
    if source not in _CODES:
        raise ValueError(f"source: expected one of {list(_CODES)}, got {source!r}")
    return _CODES[source]


def _as_xyxy(xyxy: ArrayLike, *, name: str = "xyxy") -> NDArray[np.float32]:
    arr = np.asarray(xyxy, dtype=np.float32)
    if arr.size == 0:
        return np.zeros((0, 4), dtype=np.float32)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name}: expected shape (N, 4), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: expected finite coordinates, got NaN or inf")
    return arr


@dataclass(frozen=True, eq=False)
class Boxes:
    """N boxes.

    Attributes:
        xyxy: (N, 4) float32, half-open pixel coordinates, x2 >= x1 and y2 >= y1.
        scores: (N,) float32 detector or objectness score (higher is more confident).
        labels: (N,) int64 class index into ``class_names``; ``NO_LABEL`` (-1) for none.
        sources: (N,) int8 source code per box (:func:`source_code`).
        class_names: names for the label indices (may be empty).
        data: per-box columns that travel with the boxes through indexing, scaling and
            concatenation (e.g. ``"loc"``: (N,) float32 likelihood of change); each (N, ...).
    """

    xyxy: NDArray[np.float32]
    scores: NDArray[np.float32]
    labels: NDArray[np.int64]
    sources: NDArray[np.int8]
    class_names: tuple[str, ...] = ()
    data: Mapping[str, NDArray[Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.xyxy.shape[0] if self.xyxy.ndim == 2 else -1
        if self.xyxy.dtype != np.float32 or self.xyxy.ndim != 2 or self.xyxy.shape[1] != 4:
            raise ValueError(
                f"xyxy: expected float32 (N, 4), got {self.xyxy.dtype} {self.xyxy.shape}"
            )
        for name, arr, dtype in (
            ("scores", self.scores, np.float32),
            ("labels", self.labels, np.int64),
            ("sources", self.sources, np.int8),
        ):
            if arr.dtype != dtype or arr.shape != (n,):
                raise ValueError(
                    f"{name}: expected {np.dtype(dtype)} ({n},), got {arr.dtype} {arr.shape}"
                )
        if n and ((self.xyxy[:, 2] < self.xyxy[:, 0]) | (self.xyxy[:, 3] < self.xyxy[:, 1])).any():
            bad = int(np.flatnonzero((self.xyxy[:, 2] < self.xyxy[:, 0])
                                     | (self.xyxy[:, 3] < self.xyxy[:, 1]))[0])
            raise ValueError(
                f"xyxy: expected x2 >= x1 and y2 >= y1, got box {bad} = {self.xyxy[bad].tolist()}"
            )
        if n and (self.sources.min() < 0 or self.sources.max() >= len(_CODES)):
            raise ValueError(f"sources: expected codes in [0, {len(_CODES)}), got out of range")
        for key, column in self.data.items():
            if not isinstance(column, np.ndarray) or column.shape[:1] != (n,):
                shape = getattr(column, "shape", None)
                raise ValueError(
                    f"data[{key!r}]: expected an array of shape ({n}, ...), got {shape}")
        object.__setattr__(self, "data", MappingProxyType(dict(self.data)))
        arrays: list[NDArray[Any]] = [self.xyxy, self.scores, self.labels, self.sources,
                                      *self.data.values()]
        for arr in arrays:
            arr.flags.writeable = False

    @classmethod
    def create(
        cls,
        xyxy: ArrayLike,
        *,
        scores: ArrayLike | None = None,
        labels: ArrayLike | None = None,
        source: Source | Sequence[Source] = "unsupervised",
        class_names: Sequence[str] = (),
    ) -> Boxes:
        """Build Boxes from array-likes; scores default to 1, labels to NO_LABEL.

        ``source`` is one source for all boxes or one per box.
        """
        box = _as_xyxy(xyxy).copy()
        n = box.shape[0]
        sc = np.ones(n, np.float32) if scores is None else np.asarray(scores, np.float32)
        lb = np.full(n, NO_LABEL, np.int64) if labels is None else np.asarray(labels, np.int64)
        if isinstance(source, str):
            src = np.full(n, source_code(source), np.int8)
        else:
            src = np.array([source_code(s) for s in source], dtype=np.int8).reshape(-1)
        return cls(box, sc.reshape(-1).copy(), lb.reshape(-1).copy(), src, tuple(class_names))

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, NDArray[Any]]) -> Boxes:
        """Boxes from :meth:`to_arrays`' output (e.g. read back from the reference store, or in
        another process)."""
        data = {k[len("data."):]: v for k, v in arrays.items() if k.startswith("data.")}
        sources = arrays["sources"].astype(np.int8)
        if "source_names" in arrays:
            codes = np.array([source_code(add_source(str(s))) for s in arrays["source_names"]],
                             np.int8)
            sources = codes[sources.astype(np.intp)]
        return cls(arrays["xyxy"].astype(np.float32), arrays["scores"].astype(np.float32),
                   arrays["labels"].astype(np.int64), sources,
                   tuple(str(s) for s in arrays["class_names"]), data)

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """Plain arrays (``xyxy``, ``scores``, ``labels``, ``sources``, ``class_names``,
        ``data.<key>`` per column, and ``source_names``, the name of each code, when a box has
        an added source) that :meth:`from_arrays` turns back into equal Boxes."""
        arrays: dict[str, NDArray[Any]] = {
            "xyxy": self.xyxy, "scores": self.scores, "labels": self.labels,
            "sources": self.sources, "class_names": np.array(self.class_names, dtype=str),
            **{f"data.{k}": v for k, v in self.data.items()}}
        if len(self) and int(self.sources.max()) >= len(SOURCES):
            arrays["source_names"] = np.array(all_sources(), dtype=str)
        return arrays

    def with_data(self, **columns: ArrayLike) -> Boxes:
        """The same boxes with the given per-box ``data`` columns added or replaced."""
        data = {**self.data, **{k: np.asarray(v) for k, v in columns.items()}}
        return self._replace(self.xyxy.copy(), data=data)

    def _replace(self, xyxy: NDArray[np.float32], *, index: Any = None,
                 data: Mapping[str, NDArray[Any]] | None = None) -> Boxes:
        """New boxes with ``xyxy`` and every other column (selected by ``index`` when given)."""
        def pick(a: NDArray[Any]) -> NDArray[Any]:
            return (a if index is None else a[index]).copy()

        columns = self.data if data is None else data
        return Boxes(xyxy, pick(self.scores), pick(self.labels), pick(self.sources),
                     self.class_names, {k: pick(v) for k, v in columns.items()})

    @classmethod
    def empty(cls, *, class_names: Sequence[str] = ()) -> Boxes:
        """No boxes."""
        return cls.create(np.zeros((0, 4), np.float32), class_names=class_names)

    def __len__(self) -> int:
        return int(self.xyxy.shape[0])

    def __getitem__(self, index: ArrayLike | slice) -> Boxes:
        """Select boxes by boolean mask, integer indices or slice (order kept as given)."""
        if isinstance(index, slice):
            idx: NDArray[np.intp] | slice = index
        else:
            arr = np.asarray(index)
            if arr.dtype == bool:
                if arr.shape != (len(self),):
                    raise ValueError(f"index: expected bool mask ({len(self)},), got {arr.shape}")
                idx = np.flatnonzero(arr)
            elif arr.size == 0:
                idx = np.zeros(0, np.intp)
            elif np.issubdtype(arr.dtype, np.integer):
                idx = arr.reshape(-1).astype(np.intp)
            else:
                raise TypeError(f"index: expected bool mask, integers or slice, got {arr.dtype}")
        return self._replace(self.xyxy[idx].copy(), index=idx)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # A mappingproxy does not pickle; worker processes get the plain arrays, with the names
        # of added sources (their codes may differ there).
        return Boxes.from_arrays, (self.to_arrays(),)

    @property
    def areas(self) -> NDArray[np.float32]:
        """(N,) float32 box areas in square pixels."""
        return box_areas(self.xyxy)

    @property
    def source_names(self) -> list[Source]:
        """Source name per box."""
        names = all_sources()
        return [names[int(c)] for c in self.sources]

    def label_names(self) -> list[str | None]:
        """Class name per box, None for boxes without a label."""
        return [
            self.class_names[int(lb)] if 0 <= lb < len(self.class_names) else None
            for lb in self.labels
        ]

    def clip(self, width: float, height: float) -> Boxes:
        """Boxes clipped to the image ``[0, width) x [0, height)``."""
        box = self.xyxy.copy()
        np.clip(box[:, 0::2], 0.0, width, out=box[:, 0::2])
        np.clip(box[:, 1::2], 0.0, height, out=box[:, 1::2])
        return self._replace(box)

    def scaled(self, sx: float, sy: float) -> Boxes:
        """Boxes with x multiplied by ``sx`` and y by ``sy`` (e.g. working to original size)."""
        box = self.xyxy * np.array([sx, sy, sx, sy], np.float32)
        return self._replace(box.astype(np.float32))

    def shifted(self, dx: float, dy: float) -> Boxes:
        """Boxes moved by ``dx`` in x and ``dy`` in y (e.g. a tile's to its image's pixels)."""
        return self._replace(self.xyxy + np.array([dx, dy, dx, dy], np.float32))

    def filter_area(self, *, min_area: float = 0.0, max_area: float = np.inf) -> Boxes:
        """Boxes with ``min_area <= area <= max_area`` (both inclusive), order kept."""
        a = self.areas
        return self[(a >= min_area) & (a <= max_area)]

    def sorted_by_score(self) -> Boxes:
        """Boxes best score first; ties keep their order (stable)."""
        return self[np.argsort(-self.scores, kind="stable")]


def concatenate(parts: Sequence[Boxes]) -> Boxes:
    """All boxes of ``parts`` in order; class names must agree where both sides have labels, and
    every part must have the same ``data`` columns."""
    names: tuple[str, ...] = ()
    for p in parts:
        if p.class_names and names and p.class_names != names:
            raise ValueError("parts: expected the same class_names in every part with labels")
        names = names or p.class_names
    if not parts:
        return Boxes.empty()
    keys = [sorted(p.data) for p in parts]
    if any(k != keys[0] for k in keys):
        raise ValueError(f"parts: expected the same data columns in every part, got {keys}")
    return Boxes(
        np.concatenate([p.xyxy for p in parts]).astype(np.float32),
        np.concatenate([p.scores for p in parts]).astype(np.float32),
        np.concatenate([p.labels for p in parts]).astype(np.int64),
        np.concatenate([p.sources for p in parts]).astype(np.int8),
        names,
        {k: np.concatenate([p.data[k] for p in parts]) for k in keys[0]},
    )


def box_areas(xyxy: ArrayLike) -> NDArray[np.float32]:
    """(N,) areas of (N, 4) xyxy boxes."""
    b = _as_xyxy(xyxy)
    return ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])).astype(np.float32)


def iou_matrix(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """(N, M) intersection over union of (N, 4) and (M, 4) xyxy boxes; 0 where the union is 0."""
    pa = _as_xyxy(a, name="a").astype(np.float64)
    pb = _as_xyxy(b, name="b").astype(np.float64)
    iw = np.minimum(pa[:, None, 2], pb[None, :, 2]) - np.maximum(pa[:, None, 0], pb[None, :, 0])
    ih = np.minimum(pa[:, None, 3], pb[None, :, 3]) - np.maximum(pa[:, None, 1], pb[None, :, 1])
    inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
    area_a = (pa[:, 2] - pa[:, 0]) * (pa[:, 3] - pa[:, 1])
    area_b = (pb[:, 2] - pb[:, 0]) * (pb[:, 3] - pb[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    out: NDArray[np.float64] = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
    return out


#: Candidate pairs :func:`greedy_nms_sorted` tests at a time (bounds its memory).
NMS_PAIRS = 1 << 20


def _overlapping_pairs(boxes: NDArray[np.float64], iou_threshold: float
                       ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(first, second) positions, first < second, of every pair of (N, 4) boxes whose IoU is
    greater than ``iou_threshold`` (IoU in float64 as ``inter / union``). Candidates come from a
    sweep along x: sorted by x1, a box can only overlap the boxes that start before it ends."""
    n = boxes.shape[0]
    by_x = np.argsort(boxes[:, 0], kind="stable")
    x1, y1, x2, y2 = (np.ascontiguousarray(boxes[by_x, k]) for k in range(4))
    areas = (x2 - x1) * (y2 - y1)
    ends = np.maximum(np.searchsorted(x1, x2, side="left"), np.arange(1, n + 1))
    counts = ends - np.arange(1, n + 1)  # candidates after each box in x order
    total = np.cumsum(counts)
    firsts: list[NDArray[np.intp]] = []
    seconds: list[NDArray[np.intp]] = []
    start = 0
    while start < n:  # sources in chunks of at most NMS_PAIRS candidate pairs (or one source)
        done = int(total[start - 1]) if start else 0
        stop = min(n, max(start + 1, int(np.searchsorted(total, done + NMS_PAIRS, "right"))))
        c = counts[start:stop]
        a = np.repeat(np.arange(start, stop), c)
        b = np.arange(a.size) - np.repeat(np.cumsum(c) - c, c) + a + 1
        iw = np.minimum(x2[a], x2[b]) - np.maximum(x1[a], x1[b])
        ih = np.minimum(y2[a], y2[b]) - np.maximum(y1[a], y1[b])
        inter = iw * ih
        union = areas[a] + areas[b] - inter  # float addition commutes: either box's area first
        with np.errstate(divide="ignore", invalid="ignore"):
            over = (iw > 0) & (ih > 0) & (union > 0) & (inter / union > iou_threshold)
        pa, pb = by_x[a[over]], by_x[b[over]]
        firsts.append(np.minimum(pa, pb))
        seconds.append(np.maximum(pa, pb))
        start = stop
    if not firsts:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    return np.concatenate(firsts), np.concatenate(seconds)


def greedy_nms_sorted(boxes: NDArray[np.float64], iou_threshold: float) -> NDArray[np.int64]:
    """Positions kept by greedy NMS over (N, 4) float64 xyxy boxes already in visiting order: a
    box is kept unless its IoU with an earlier kept box is greater than ``iou_threshold``.

    Vectorised: the pairs that overlap by more than the threshold come from a sweep along x
    (:func:`_overlapping_pairs`); the greedy answer is then the one fixed point of "keep a box
    unless an earlier kept box overlaps it", reached by iterating from "keep all" (each round
    settles at least the boxes one step further down a chain of overlaps). Plain numpy, so no
    compiler is loaded for it."""
    n = boxes.shape[0]
    first, second = _overlapping_pairs(boxes, iou_threshold)
    keep = np.ones(n, np.bool_)
    while True:
        suppressed = np.zeros(n, np.bool_)
        suppressed[second[keep[first]]] = True
        if np.array_equal(~suppressed, keep):
            break
        keep = ~suppressed
    return np.flatnonzero(keep).astype(np.int64)


def nms(
    xyxy: ArrayLike, priority: ArrayLike, *, iou_threshold: float = 0.5
) -> NDArray[np.intp]:
    """Greedy non-maximum suppression.

    Visits boxes by descending ``priority`` (ties: lower index first) and drops every later box
    whose IoU with a kept box is greater than ``iou_threshold``.

    Returns:
        (K,) indices of kept boxes, highest priority first.
    """
    box = _as_xyxy(xyxy)
    pr = np.asarray(priority, dtype=np.float64).reshape(-1)
    if pr.shape[0] != box.shape[0]:
        raise ValueError(f"priority: expected ({box.shape[0]},), got {pr.shape}")
    if not 0.0 <= iou_threshold <= 1.0:
        raise ValueError(f"iou_threshold: expected a value in [0, 1], got {iou_threshold}")
    if box.shape[0] == 0:
        return np.zeros(0, np.intp)
    order = np.argsort(-pr, kind="stable")
    kept = greedy_nms_sorted(np.ascontiguousarray(box[order], dtype=np.float64),
                             float(iou_threshold))
    return order[kept].astype(np.intp)


def batched_nms(
    xyxy: ArrayLike, priority: ArrayLike, groups: ArrayLike, *, iou_threshold: float = 0.5
) -> NDArray[np.intp]:
    """NMS within each group (e.g. per class); (K,) kept indices, highest priority first."""
    box = _as_xyxy(xyxy)
    g = np.asarray(groups).reshape(-1)
    pr = np.asarray(priority, dtype=np.float64).reshape(-1)
    if g.shape[0] != box.shape[0]:
        raise ValueError(f"groups: expected ({box.shape[0]},), got {g.shape}")
    kept = [np.flatnonzero(g == k)[nms(box[g == k], pr[g == k], iou_threshold=iou_threshold)]
            for k in np.unique(g)]
    if not kept:
        return np.zeros(0, np.intp)
    allk = np.concatenate(kept)
    return allk[np.argsort(-pr[allk], kind="stable")].astype(np.intp)


def soft_nms(
    xyxy: ArrayLike, scores: ArrayLike, *, sigma: float, max_kept: int
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Gaussian soft non-maximum suppression (Bodla et al., ICCV 2017).

    Repeatedly takes the remaining box of the highest current score (ties: lower index first)
    and multiplies every remaining box's score by ``exp(-IoU**2 / sigma)`` of its IoU with the
    taken one, until ``max_kept`` are taken or none remain. An overlapping box is kept with a
    lower score instead of dropped.

    Returns:
        (K,) indices in the order taken and (K,) float64 their scores then (non-increasing).

    Raises:
        ValueError: ``scores`` of another length, ``sigma`` not positive or ``max_kept``
            negative.
    """
    box = _as_xyxy(xyxy)
    current = np.array(scores, dtype=np.float64).reshape(-1)
    if current.shape[0] != box.shape[0]:
        raise ValueError(f"scores: expected ({box.shape[0]},), got {current.shape}")
    if not sigma > 0:
        raise ValueError(f"sigma: expected a positive value, got {sigma}")
    if max_kept < 0:
        raise ValueError(f"max_kept: expected a count >= 0, got {max_kept}")
    iou = iou_matrix(box, box)
    left = np.ones(box.shape[0], np.bool_)
    taken: list[int] = []
    kept_scores: list[float] = []
    while left.any() and len(taken) < max_kept:
        k = int(np.flatnonzero(left)[np.argmax(current[left])])
        taken.append(k)
        kept_scores.append(float(current[k]))
        left[k] = False
        current *= np.exp(-iou[k] ** 2 / sigma)
    return np.array(taken, np.intp), np.array(kept_scores, np.float64)


def from_opencv_inclusive(corners: ArrayLike) -> NDArray[np.float32]:
    """(N, 4) OpenCV 1-based inclusive corners (BING's minX, minY, maxX, maxY) to xyxy.

    The 1-based pixel ``k`` is our 0-based pixel ``k - 1`` covering ``[k - 1, k)``, so an inclusive
    range ``[a, b]`` becomes the half-open ``[a - 1, b)``.
    """
    c = _as_xyxy(corners, name="corners").astype(np.float32)
    return (c - np.array([1, 1, 0, 0], np.float32)).astype(np.float32)


def from_darknet_cxcywh(
    cxcywh: ArrayLike, *, width: float, height: float
) -> NDArray[np.float32]:
    """(N, 4) darknet boxes (centre x, centre y, width, height as fractions of the image) to xyxy
    pixels of a ``width`` x ``height`` image."""
    c = _as_xyxy(cxcywh, name="cxcywh").astype(np.float64)
    half_w, half_h = c[:, 2] / 2, c[:, 3] / 2
    out = np.stack(
        [(c[:, 0] - half_w) * width, (c[:, 1] - half_h) * height,
         (c[:, 0] + half_w) * width, (c[:, 1] + half_h) * height],
        axis=1,
    )
    return out.astype(np.float32)
