"""The shipped calibration of change-object and pair scores, per method.

A candidate change object's score is ``sigmoid(w . f)`` of its feature vector ``f``
(:data:`objchange.core.change_objects.FEATURES`); the pair's score is
``sigmoid(v . (1, best object logit, best difference logit, absolute grid maximum))``
(:data:`PAIR_FEATURES`); the pair changed when its score is at least ``threshold``. The
weights were fitted on the development data by ``benchmarks/fit_calibration.py`` (logistic
regression), which writes ``data/calibration.json``; a method that file does not name uses its
``default`` entry (fitted on all methods pooled).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.change_objects import FEATURES

#: Pair-level features, in order: the best logit of the candidates other than the pixel
#: difference's regions, the best of those regions, the absolute grid's maximum.
PAIR_FEATURES: tuple[str, ...] = ("bias", "best_object_logit", "best_difference_logit",
                                  "absolute_max")
#: The best logit of a pair without candidates (of either kind).
NO_OBJECT_LOGIT = -10.0
#: The verdict's default threshold on the pair score.
DEFAULT_THRESHOLD = 0.5


def sigmoid(x: ArrayLike) -> NDArray[np.float64]:
    """Elementwise ``1 / (1 + exp(-x))`` (float64, overflow-safe)."""
    v = np.clip(np.asarray(x, dtype=np.float64), -60.0, 60.0)
    out: NDArray[np.float64] = 1.0 / (1.0 + np.exp(-v))
    return out


@dataclass(frozen=True)
class Calibration:
    """Logistic weights of one method.

    Attributes:
        objects: one weight per entry of :data:`FEATURES`.
        pair: one weight per entry of :data:`PAIR_FEATURES`.
        threshold: the verdict's threshold on the pair score, in [0, 1].
    """

    objects: tuple[float, ...]
    pair: tuple[float, ...]
    threshold: float = DEFAULT_THRESHOLD

    def __post_init__(self) -> None:
        if len(self.objects) != len(FEATURES):
            raise ValueError(f"objects: expected {len(FEATURES)} weights ({list(FEATURES)}), "
                             f"got {len(self.objects)}")
        if len(self.pair) != len(PAIR_FEATURES):
            raise ValueError(f"pair: expected {len(PAIR_FEATURES)} weights "
                             f"({list(PAIR_FEATURES)}), got {len(self.pair)}")
        if not all(np.isfinite(self.objects)) or not all(np.isfinite(self.pair)):
            raise ValueError("objects, pair: expected finite weights")
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError(f"threshold: expected a value in [0, 1], got {self.threshold}")

    def object_logits(self, features: ArrayLike) -> NDArray[np.float64]:
        """(N,) logits of the (N, len(FEATURES)) candidate features."""
        f = np.asarray(features, dtype=np.float64).reshape(-1, len(FEATURES))
        out: NDArray[np.float64] = f @ np.asarray(self.objects)
        return out

    def pair_score(self, best_object_logit: float, best_difference_logit: float,
                   absolute_max: float) -> float:
        """The pair's calibrated score in [0, 1] (:data:`PAIR_FEATURES`)."""
        x = np.array([1.0, best_object_logit, best_difference_logit, absolute_max])
        return float(sigmoid(x @ np.asarray(self.pair)))

    def to_json(self) -> dict[str, Any]:
        return {"objects": dict(zip(FEATURES, self.objects, strict=True)),
                "pair": dict(zip(PAIR_FEATURES, self.pair, strict=True)),
                "threshold": self.threshold}

    @classmethod
    def from_json(cls, obj: Any, *, name: str) -> Calibration:
        """The inverse of :meth:`to_json`; ValueError naming ``name`` for a malformed entry."""
        try:
            return cls(tuple(float(obj["objects"][k]) for k in FEATURES),
                       tuple(float(obj["pair"][k]) for k in PAIR_FEATURES),
                       float(obj.get("threshold", DEFAULT_THRESHOLD)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected objects {list(FEATURES)} and pair "
                             f"{list(PAIR_FEATURES)} weights ({exc})") from exc


@cache
def _shipped() -> dict[str, Calibration]:
    text = resources.files("objchange").joinpath("data", "calibration.json").read_text("utf-8")
    raw = json.loads(text)
    return {name: Calibration.from_json(entry, name=f"calibration.json[{name!r}]")
            for name, entry in raw["methods"].items()}


def calibration_for(method: str) -> Calibration:
    """The shipped calibration of ``method`` (its ``default`` entry when it has none)."""
    shipped = _shipped()
    return shipped.get(method, shipped["default"])
