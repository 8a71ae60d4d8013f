"""What an experiment runs: methods, models, LOC options (what its tasks get), the store and the
output folder (what only the client, the one writer, knows)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from objchange.components.config import ComponentConfig
from objchange.io.manifest import Pair
from objchange.methods.options import LocOptions
from objchange.methods.registry import components_of

#: Pictures of every pair besides one overlay per method.
PAIR_PICTURES = ("truth.jpg", "panel.jpg")
#: Every pair's ``{method: result info}`` (what each method did, e.g. its alignment; its change
#: objects under ``"changes"``, :func:`objchange.run.tasks.result_info`).
PAIR_INFO = "info.json"


@dataclass(frozen=True)
class TaskSpec:
    """What a task needs (:mod:`objchange.run.tasks`): the methods (registered names), the models,
    the LOC options, the ground-truth cell rule (``min_fraction``, for the truth picture) and
    whether to draw the pictures. It names no path of the client's: tasks never open the store
    or the output folder."""

    methods: tuple[str, ...]
    config: ComponentConfig
    options: LocOptions
    min_fraction: float = 0.0
    pictures: bool = True

    @property
    def components(self) -> tuple[str, ...]:
        """Every component the methods need, in order, and the pictures' thumbnails."""
        return components_of(self.methods) + (("thumbnail",) if self.pictures else ())


@dataclass(frozen=True)
class ExperimentSpec:
    """The methods (registered names), the models, the LOC options, the store file and the
    output folder; ``min_fraction`` is the ground-truth cell rule (see :mod:`objchange.eval`);
    ``batch_size`` images go through the CNNs together in one image task; without ``pictures``
    a pair's outputs are its grids and its info file only."""

    methods: tuple[str, ...]
    config: ComponentConfig
    options: LocOptions
    store: Path
    out: Path
    min_fraction: float = 0.0
    batch_size: int = 4
    pictures: bool = True

    def __post_init__(self) -> None:
        if int(self.batch_size) != self.batch_size or self.batch_size < 1:
            raise ValueError(f"batch_size: expected a positive integer, got {self.batch_size!r}")

    @property
    def task(self) -> TaskSpec:
        """What the tasks get (no store, no output folder)."""
        return TaskSpec(self.methods, self.config, self.options, self.min_fraction,
                        self.pictures)

    def prediction_path(self, method: str, pair: Pair) -> Path:
        """``OUT/predictions/<method>/<pair file name>.npy`` (:attr:`Pair.file_name`: the id
        made a safe file name)."""
        return self.out / "predictions" / method / f"{pair.file_name}.npy"

    def pixel_map_path(self, method: str, pair: Pair) -> Path:
        """``OUT/pixels/<method>/<pair file name>.npy``: the pair's pixel-level map (float16,
        query pixels)."""
        return self.out / "pixels" / method / f"{pair.file_name}.npy"

    def changes_path(self, method: str, pair: Pair) -> Path:
        """``OUT/predictions/<method>/<pair file name>.json``: ``{"changes": ...}``, the pair's
        change objects and verdict as result.json holds them."""
        return self.prediction_path(method, pair).with_suffix(".json")

    def picture_path(self, pair: Pair, name: str) -> Path:
        """``OUT/pairs/<pair file name>/<name>``."""
        return self.out / "pairs" / pair.file_name / name

    def pair_outputs(self, pair: Pair) -> list[Path]:
        paths = [self.prediction_path(m, pair) for m in self.methods]
        paths += [self.pixel_map_path(m, pair) for m in self.methods]
        paths += [self.changes_path(m, pair) for m in self.methods]
        if self.pictures:
            paths += [self.picture_path(pair, f"{m}.jpg") for m in self.methods]
            paths += [self.picture_path(pair, n) for n in PAIR_PICTURES]
        return [*paths, self.picture_path(pair, PAIR_INFO)]
