"""What an experiment runs: methods, models, LOC options, the store and the output folder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from objchange.components.base import ComponentConfig
from objchange.methods.options import LocOptions
from objchange.methods.registry import components_of

#: Pictures of every pair besides one overlay per method.
PAIR_PICTURES = ("truth.png", "panel.jpg")


@dataclass(frozen=True)
class ExperimentSpec:
    """The methods (registered names), the models, the LOC options, the store file and the
    output folder; ``min_fraction`` is the ground-truth cell rule (see :mod:`objchange.eval`)."""

    methods: tuple[str, ...]
    config: ComponentConfig
    options: LocOptions
    store: Path
    out: Path
    min_fraction: float = 0.0

    @property
    def components(self) -> tuple[str, ...]:
        """Every component the methods need, in order."""
        return components_of(self.methods)

    def prediction_path(self, method: str, pair_id: str) -> Path:
        return self.out / "predictions" / method / f"{pair_id}.npy"

    def picture_path(self, pair_id: str, name: str) -> Path:
        return self.out / "pairs" / pair_id / name

    def pair_outputs(self, pair_id: str) -> list[Path]:
        paths = [self.prediction_path(m, pair_id) for m in self.methods]
        paths += [self.picture_path(pair_id, f"{m}.jpg") for m in self.methods]
        paths += [self.picture_path(pair_id, n) for n in PAIR_PICTURES]
        return paths
