"""Typed metrics of one method over a set of pairs, and their accumulator (torchmetrics-style).

:class:`MeanAP` collects :class:`objchange.eval.protocol.PairScores` pair by pair (``update``),
merges with another accumulator (``merge``, e.g. from another worker) and computes
:class:`Metrics`: mAP and mAP@X%recall over the pairs that have an AP, and each pair's AP.
:class:`Metrics` also carries the pixel-level metrics (:class:`objchange.eval.pixel.PixelMetrics`),
computed by :class:`objchange.eval.pixel.PixelF1`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

from numpy.typing import ArrayLike

from objchange.eval.objects import (
    ObjectMetrics,
    VerdictMetrics,
    objects_from_json,
    verdict_from_json,
)
from objchange.eval.pixel import PixelMetrics
from objchange.eval.protocol import RECALL_LEVELS, PairScores, mean_or_none, pair_scores

#: Column names of the metrics (metrics.json keys and table headers), in order.
METRIC_NAMES: tuple[str, ...] = ("mAP", *(f"mAP@{x}" for x in RECALL_LEVELS))
#: Table columns: :data:`METRIC_NAMES`, then the pixel-level F1 (set level, at its best
#: threshold) and the mean per-image best F1, then the change objects' box AP at IoU 0.5, COCO
#: AP [.5:.95] and recall at 10, and the verdict's AUROC and accuracy.
TABLE_COLUMNS: tuple[str, ...] = (*METRIC_NAMES, "F1", "F1/img", "AP50", "AP", "R@10",
                                  "AUROC", "acc")


@dataclass(frozen=True)
class Metrics:
    """mAP, mAP@X%recall (X in :data:`RECALL_LEVELS`) and per-pair AP (fractions; None where
    undefined: no pair with a change cell), the pixel-level metrics, and the change objects' and
    the verdict's metrics (None where the predictions hold no change objects)."""

    mean_ap: float | None
    mean_ap_at: Mapping[int, float | None]
    per_pair: Mapping[str, float | None]
    pixel: PixelMetrics = field(default_factory=PixelMetrics)
    objects: ObjectMetrics | None = None
    verdict: VerdictMetrics | None = None

    def __post_init__(self) -> None:
        if set(self.mean_ap_at) != set(RECALL_LEVELS):
            raise ValueError(f"mean_ap_at: expected the levels {list(RECALL_LEVELS)}, got "
                             f"{sorted(self.mean_ap_at)}")
        object.__setattr__(self, "mean_ap_at", MappingProxyType(dict(self.mean_ap_at)))
        object.__setattr__(self, "per_pair", MappingProxyType(dict(self.per_pair)))

    def __reduce__(self) -> tuple[type[Metrics], tuple[Any, ...]]:
        # A mappingproxy does not pickle; worker processes get plain mappings.
        return Metrics, (self.mean_ap, dict(self.mean_ap_at), dict(self.per_pair), self.pixel,
                         self.objects, self.verdict)

    def columns(self) -> dict[str, float | None]:
        """``{"mAP": ..., "mAP@10": ..., ...}`` in :data:`METRIC_NAMES` order."""
        return {"mAP": self.mean_ap, **{f"mAP@{x}": self.mean_ap_at[x] for x in RECALL_LEVELS}}

    def table_row(self) -> dict[str, float | None]:
        """:meth:`columns` plus ``"F1"`` and ``"F1/img"`` (:data:`TABLE_COLUMNS` order)."""
        best = self.pixel.best
        o, v = self.objects, self.verdict
        return {**self.columns(), "F1": None if best is None else best.F1,
                "F1/img": self.pixel.f1_per_image, "AP50": None if o is None else o.AP50,
                "AP": None if o is None else o.AP, "R@10": None if o is None else o.recall_at_10,
                "AUROC": None if v is None else v.AUROC,
                "acc": None if v is None else v.accuracy}

    def with_pixel(self, pixel: PixelMetrics) -> Metrics:
        """These metrics with the pixel-level ones replaced."""
        return replace(self, pixel=pixel)

    def with_objects(self, objects: ObjectMetrics | None, verdict: VerdictMetrics | None
                     ) -> Metrics:
        """These metrics with the change objects' and the verdict's replaced."""
        return replace(self, objects=objects, verdict=verdict)

    def to_json(self) -> dict[str, Any]:
        """The metrics.json entry: the columns, ``"per_pair": {id: AP or null}``, the pixel
        metrics' ``"pixel"`` and ``"F1_per_image"``, and where known ``"objects": {"AP50", "AP",
        "recall_at_10"}`` and ``"verdict": {"AUROC", "accuracy", "threshold"}``."""
        out = {**self.columns(), "per_pair": dict(self.per_pair), **self.pixel.to_json()}
        if self.objects is not None:
            out["objects"] = self.objects.to_json()
        if self.verdict is not None:
            out["verdict"] = self.verdict.to_json()
        return out

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], *, name: str = "metrics") -> Metrics:
        """The inverse of :meth:`to_json`; ValueError naming ``name`` for a malformed entry."""
        def number(key: str) -> float | None:
            v = obj.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise ValueError(f"{name}[{key!r}]: expected a number or null, got {v!r}")
            return None if v is None else float(v)

        if not isinstance(obj, Mapping) or not isinstance(obj.get("per_pair"), Mapping):
            raise ValueError(f"{name}: expected an object with the metrics and 'per_pair'")
        per_pair = {str(k): (None if v is None else float(v)) for k, v in obj["per_pair"].items()}
        objects = obj.get("objects")
        verdict = obj.get("verdict")
        return cls(number("mAP"), {x: number(f"mAP@{x}") for x in RECALL_LEVELS}, per_pair,
                   PixelMetrics.from_json(obj, name=name),
                   None if objects is None else objects_from_json(objects,
                                                                  name=f"{name}['objects']"),
                   None if verdict is None else verdict_from_json(verdict,
                                                                  name=f"{name}['verdict']"))


def summarize(per_pair: Mapping[str, PairScores]) -> Metrics:
    """Metrics of one method from its per-pair scores."""
    scores = list(per_pair.values())
    return Metrics(mean_or_none(s.ap for s in scores),
                   {x: mean_or_none(s.ap_at[x] for s in scores) for x in RECALL_LEVELS},
                   {pid: s.ap for pid, s in per_pair.items()})


@dataclass
class MeanAP:
    """Accumulates per-pair scores: ``update`` per pair, ``merge`` another accumulator,
    ``compute`` the metrics, ``reset``."""

    per_pair: dict[str, PairScores] = field(default_factory=dict)

    def update(self, pair_id: str, loc: ArrayLike, truth: ArrayLike,
               valid: ArrayLike | None = None) -> PairScores:
        """Score one pair over its ``valid`` cells (default all; a pair id may be scored once)
        and return its scores."""
        if pair_id in self.per_pair:
            raise ValueError(f"pair_id: expected a new pair id, got {pair_id!r} a second time")
        scores = pair_scores(loc, truth, valid)
        self.per_pair[pair_id] = scores
        return scores

    def merge(self, other: MeanAP) -> None:
        """Add ``other``'s pairs (ids must not repeat)."""
        repeated = sorted(set(self.per_pair) & set(other.per_pair))
        if repeated:
            raise ValueError(f"other: expected new pair ids, got {repeated[:3]} again")
        self.per_pair.update(other.per_pair)

    def compute(self) -> Metrics:
        return summarize(self.per_pair)

    def reset(self) -> None:
        self.per_pair.clear()
