"""``evaluate``'s two workflows into an output folder: score LOC grids another method computed
(:func:`score_folder`), or run methods on every pair of a manifest and score them
(:func:`evaluate_methods`: the experiment of :mod:`objchange.run.experiment`, then
``metrics.json``, ``timings.json``, ``pr_curves.png`` and ``report.html``). ``metrics.json``
keeps the methods recorded there before (:func:`write_metrics`); every file is written
atomically."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from objchange.core.errors import InputError
from objchange.eval.metrics import Metrics
from objchange.eval.scoring import score_predictions
from objchange.io import atomic
from objchange.io.jsonfile import read_json
from objchange.io.manifest import Manifest
from objchange.run.experiment import TaskTimes, method_metrics, run_tasks
from objchange.run.report import write_report
from objchange.run.spec import ExperimentSpec


def recorded_metrics(out: Path, *, name: str = "out") -> dict[str, Any]:
    """The methods already recorded in ``out/metrics.json`` ({} when there is none); a file that
    is not a metrics file is an error naming ``name`` (check it before any work: it is never
    written over)."""
    path = out / "metrics.json"
    if not path.exists():
        return {}
    try:
        raw = read_json(path, name=name)
    except FileNotFoundError as exc:
        raise InputError(name, f"{path} exists and is not a metrics file ({exc})") from exc
    except ValueError as exc:
        raise InputError(name, f"{path} exists and is not a metrics file ({exc}); move it away "
                         "or write elsewhere") from exc
    methods = raw.get("methods") if isinstance(raw, dict) else None
    if not isinstance(methods, dict):
        raise InputError(name, f"{path} exists and is not a metrics file (expected "
                         '{"methods": {name: ...}}); move it away or write elsewhere')
    try:
        json.dumps(methods, allow_nan=False)
    except ValueError:
        raise InputError(name, f"{path} exists and is not a metrics file (it holds NaN or an "
                         "infinite number); move it away or write elsewhere") from None
    return methods


def write_metrics(out: Path, methods: Mapping[str, Metrics]) -> Path:
    """Write ``out/metrics.json`` atomically, keeping other methods already recorded there."""
    recorded = recorded_metrics(out)
    recorded.update({name: m.to_json() for name, m in methods.items()})
    return atomic.write_json(out / "metrics.json", {"methods": recorded})


def score_folder(manifest: Manifest, predictions: Path, out: Path, *, name: str,
                 min_fraction: float = 0.0) -> tuple[Metrics, Path]:
    """Score the LOC grids of ``predictions`` (:func:`objchange.eval.scoring.score_predictions`)
    as method ``name`` into ``out/metrics.json``; returns (the metrics, that file)."""
    metrics = score_predictions(manifest, predictions, min_fraction=min_fraction)
    return metrics, write_metrics(out, {name: metrics})


@dataclass(frozen=True)
class Evaluation:
    """What :func:`evaluate_methods` did.

    Attributes:
        metrics: each method's metrics over the whole manifest.
        times: the tasks this run computed and their stage seconds.
        wall_s: the run's wall time.
        files: the files written, by name (``metrics.json``, ``timings.json``,
            ``pr_curves.png``, ``report.html``).
    """

    metrics: dict[str, Metrics]
    times: TaskTimes
    wall_s: float
    files: dict[str, Path]


def evaluate_methods(spec: ExperimentSpec, manifest: Manifest, *, workers: int = 0,
                     dask_address: str | None = None, progress: bool = True) -> Evaluation:
    """Run ``spec``'s methods on every pair of ``manifest`` not done yet
    (:func:`objchange.run.experiment.run_tasks`), score every method from the written grids and
    write the metrics, the timings and the report into ``spec.out``."""
    start = time.monotonic()
    times = run_tasks(spec, manifest, workers=workers, dask_address=dask_address,
                      progress=progress)
    metrics = method_metrics(spec, manifest)
    files = {"metrics.json": write_metrics(spec.out, metrics),
             **write_report(spec, manifest, metrics)}
    wall = time.monotonic() - start
    files["timings.json"] = atomic.write_json(spec.out / "timings.json",
                                              {**times.to_json(), "wall_s": wall})
    return Evaluation(metrics, times, wall, files)
