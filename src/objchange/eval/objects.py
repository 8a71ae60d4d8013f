"""Object-level metrics of change objects, and the pair verdict's metrics.

A predicted change object (:class:`objchange.changes.ChangeObject`) is matched against the
ground truth of its image (a query object against the pair's change boxes, a reference object
against its disappeared boxes): the unit of matching is (pair, image), :class:`Unit`. Metrics:
box AP (:func:`box_ap`; ``AP50`` at IoU 0.5, ``AP`` the mean over 0.50, 0.55, ..., 0.95 as COCO's
AP [.5:.95]), recall at 10 predictions a pair (:func:`recall_at`), and the verdict's AUROC
(:func:`auroc`; pairs with a change box, mask or disappeared box against pairs without) and
accuracy. Ground-truth boxes under :data:`MIN_TRUTH_FRACTION` of their image's area are don't
care (:func:`split_truth`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.changes import ChangeObject, Changes
from objchange.core.boxes import iou_matrix

IOU_THRESHOLDS: tuple[float, ...] = tuple(round(0.5 + 0.05 * k, 2) for k in range(10))
RECALL_COUNT = 10
#: Ground-truth boxes under this fraction of their image's area are don't care.
MIN_TRUTH_FRACTION = 0.001


@dataclass(frozen=True)
class ObjectMetrics:
    """Box AP at IoU 0.5, COCO AP [.5:.95] and recall at 10 boxes a pair (None: no ground-truth
    box)."""

    AP50: float | None
    AP: float | None
    recall_at_10: float | None

    def to_json(self) -> dict[str, float | None]:
        return {"AP50": self.AP50, "AP": self.AP, "recall_at_10": self.recall_at_10}


@dataclass(frozen=True)
class VerdictMetrics:
    """The verdict's AUROC (None unless pairs with and without change occur), accuracy at the
    default threshold (None without pairs) and that threshold (None when thresholds differ
    between pairs)."""

    AUROC: float | None
    accuracy: float | None
    threshold: float | None

    def to_json(self) -> dict[str, float | None]:
        return {"AUROC": self.AUROC, "accuracy": self.accuracy, "threshold": self.threshold}


def _number(obj: Mapping[str, Any], key: str, name: str) -> float | None:
    v = obj.get(key)
    if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
        raise ValueError(f"{name}[{key!r}]: expected a number or null, got {v!r}")
    return None if v is None else float(v)


def objects_from_json(obj: Any, *, name: str) -> ObjectMetrics:
    if not isinstance(obj, Mapping):
        raise ValueError(f"{name}: expected an object with AP50, AP and recall_at_10")
    return ObjectMetrics(*(_number(obj, k, name) for k in ("AP50", "AP", "recall_at_10")))


def verdict_from_json(obj: Any, *, name: str) -> VerdictMetrics:
    if not isinstance(obj, Mapping):
        raise ValueError(f"{name}: expected an object with AUROC, accuracy and threshold")
    return VerdictMetrics(*(_number(obj, k, name) for k in ("AUROC", "accuracy", "threshold")))


@dataclass(frozen=True, eq=False)
class Unit:
    """One (pair, image) unit: its predictions' (N, 4) boxes and (N,) scores, best first, its
    (K, 4) ground-truth boxes and its (J, 4) don't-care boxes."""

    boxes: NDArray[np.float64]
    scores: NDArray[np.float64]
    truth: NDArray[np.float64]
    ignore: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))


def split_truth(truth: ArrayLike, image_size: tuple[int, int], *,
                min_fraction: float = MIN_TRUTH_FRACTION
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(K, 4) boxes split into those that count and the don't-care ones (area under
    ``min_fraction`` of the ``image_size`` = (width, height) image's)."""
    b = np.asarray(truth, dtype=np.float64).reshape(-1, 4)
    small = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) < min_fraction * image_size[0] * image_size[1]
    return b[~small], b[small]


def _ious(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return iou_matrix(a, b) if len(a) and len(b) else np.zeros((len(a), len(b)))


def _greedy_matches(units: Sequence[Unit], order: NDArray[np.intp], owner: NDArray[np.intp],
                    local: NDArray[np.intp], threshold: float) -> NDArray[np.int8]:
    """(P,) outcome of each pooled prediction visited in ``order``: 1 true positive, 0 false
    positive, -1 don't care (matches only a don't-care box)."""
    ious = [_ious(u.boxes, u.truth) for u in units]
    dont = [_ious(u.boxes, u.ignore).max(axis=1, initial=0.0) for u in units]
    taken = [np.zeros(len(u.truth), bool) for u in units]
    out = np.zeros(order.size, np.int8)
    for rank, k in enumerate(order.tolist()):
        u, i = int(owner[k]), int(local[k])
        row = np.where(taken[u], -1.0, ious[u][i])
        best = int(row.argmax()) if row.size else -1
        if best >= 0 and row[best] >= threshold:
            taken[u][best] = True
            out[rank] = 1
        elif dont[u][i] >= threshold:
            out[rank] = -1
    return out


def _pooled(units: Sequence[Unit]) -> tuple[NDArray[np.intp], NDArray[np.intp],
                                            NDArray[np.intp]]:
    scores = np.concatenate([u.scores for u in units]) if units else np.zeros(0)
    owner = np.concatenate([np.full(len(u.scores), k, np.intp) for k, u in enumerate(units)]
                           ) if units else np.zeros(0, np.intp)
    local = np.concatenate([np.arange(len(u.scores), dtype=np.intp) for u in units]
                           ) if units else np.zeros(0, np.intp)
    order = np.argsort(-scores, kind="stable").astype(np.intp)
    return order, owner, local


def coco_ap(tp: ArrayLike, n_truth: int) -> float | None:
    """COCO's 101-point interpolated AP of predictions in score order (``tp`` (P,) bool) against
    ``n_truth`` ground-truth boxes; None when ``n_truth`` is 0."""
    hits = np.asarray(tp, dtype=bool)
    if n_truth == 0:
        return None
    if hits.size == 0:
        return 0.0
    tps = np.cumsum(hits)
    recall = tps / n_truth
    precision = tps / np.arange(1, hits.size + 1)
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    levels = np.linspace(0.0, 1.0, 101)
    at = np.searchsorted(recall, levels, side="left")
    return float(np.where(at < hits.size, envelope[np.minimum(at, hits.size - 1)], 0.0).mean())


def box_ap(units: Sequence[Unit], threshold: float) -> float | None:
    """Pooled box AP at IoU ``threshold``; None without ground-truth boxes.

    Every unit's predictions pooled and visited by descending score (ties: unit order, then the
    unit's own order); each is a true positive when some still unmatched ground-truth box of its
    unit has IoU >= ``threshold`` with it (the one of highest IoU is matched), don't care when it
    matches only a don't-care box (``Unit.ignore``), else a false positive; then
    :func:`coco_ap`.
    """
    order, owner, local = _pooled(units)
    outcome = _greedy_matches(units, order, owner, local, threshold)
    return coco_ap(outcome[outcome >= 0] == 1, sum(len(u.truth) for u in units))


def recall_at(units_by_pair: Sequence[Sequence[Unit]], count: int = RECALL_COUNT,
              threshold: float = 0.5) -> float | None:
    """The fraction of ground-truth boxes matched by the ``count`` best predictions of their
    pair (both images together); None without ground-truth boxes."""
    total = sum(len(u.truth) for units in units_by_pair for u in units)
    if total == 0:
        return None
    found = 0
    for units in units_by_pair:
        order, owner, local = _pooled(units)
        found += int((_greedy_matches(units, order[:count], owner, local, threshold) == 1).sum())
    return found / total


def auroc(scores: ArrayLike, labels: ArrayLike) -> float | None:
    """Area under the ROC curve of ``scores`` for the bool ``labels`` (Mann-Whitney; ties one
    half); None unless both labels occur."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels, dtype=bool)
    pos, neg = s[y], s[~y]
    if pos.size == 0 or neg.size == 0:
        return None
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (pos.size * neg.size))


def _side(objects: Sequence[ChangeObject], image: str
          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    kept = [o for o in objects if o.image == image]
    return (np.array([o.box for o in kept], np.float64).reshape(-1, 4),
            np.array([o.score for o in kept], np.float64))


@dataclass
class ObjectScores:
    """Accumulates pairs' change objects and verdicts (``update``), computes the metrics."""

    units: dict[str, tuple[Unit, Unit]] = field(default_factory=dict)
    verdicts: dict[str, tuple[float, bool, float]] = field(default_factory=dict)

    min_fraction: float = MIN_TRUTH_FRACTION

    def update(self, pair_id: str, changes: Changes, *, query_truth: ArrayLike,
               reference_truth: ArrayLike, has_change: bool, query_size: tuple[int, int],
               reference_size: tuple[int, int]) -> None:
        """Add one pair: its changes, its (K, 4) query change boxes and (D, 4) disappeared
        boxes, whether it holds a change, and its images' (width, height)."""
        if pair_id in self.units:
            raise ValueError(f"pair_id: expected a new pair id, got {pair_id!r} a second time")
        units = []
        for image, truth, size in (("query", query_truth, query_size),
                                   ("reference", reference_truth, reference_size)):
            boxes, scores = _side(changes.objects, image)
            units.append(Unit(boxes, scores,
                              *split_truth(truth, size, min_fraction=self.min_fraction)))
        self.units[pair_id] = (units[0], units[1])
        self.verdicts[pair_id] = (changes.score, has_change, changes.threshold)

    def objects(self) -> ObjectMetrics:
        flat = [u for pair in self.units.values() for u in pair]
        aps = [box_ap(flat, t) for t in IOU_THRESHOLDS]
        ap = None if aps[0] is None else float(np.mean([a for a in aps if a is not None]))
        return ObjectMetrics(aps[0], ap, recall_at(list(self.units.values())))

    def verdict(self) -> VerdictMetrics:
        if not self.verdicts:
            return VerdictMetrics(None, None, None)
        scores, labels, thresholds = (np.array(v) for v in zip(*self.verdicts.values(),
                                                               strict=True))
        correct = (scores >= thresholds) == labels.astype(bool)
        same = bool(np.all(thresholds == thresholds[0]))
        return VerdictMetrics(auroc(scores, labels), float(correct.mean()),
                              float(thresholds[0]) if same else None)
