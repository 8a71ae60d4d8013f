"""The paper's experiment: every pair of a manifest through every method, scored.

First one image task per batch of distinct images (their components computed once into the
store, the CNNs running on the batch together), then one
pair task per pair (:mod:`objchange.run.tasks`), serially, in local worker processes or on a Dask
distributed cluster (:mod:`objchange.run.executors`); metrics come from the written grids.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

from objchange.eval.metrics import Metrics
from objchange.eval.scoring import score_prediction_sets
from objchange.io.atomic import remove_leftovers
from objchange.io.manifest import Manifest
from objchange.run.executors import run_dask, run_executor, run_serial
from objchange.run.spec import ExperimentSpec
from objchange.run.tasks import (
    distinct_images,
    image_batches,
    image_task,
    pair_task,
    pending_pairs,
)
from objchange.run.timings import add_up


@dataclass(frozen=True)
class TaskTimes:
    """What :func:`run_tasks` ran: how many image and pair tasks, and their stage seconds added
    up (:mod:`objchange.run.timings`; summed over workers, so more than the wall time when they
    run in parallel)."""

    images: int = 0
    pairs: int = 0
    image_stages: dict[str, float] = field(default_factory=dict)
    pair_stages: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"images": self.images, "pairs": self.pairs,
                "image_stages_s": self.image_stages, "pair_stages_s": self.pair_stages}


def _times(results: list[object]) -> dict[str, float]:
    return add_up(r for r in results if isinstance(r, dict))


def run_tasks(spec: ExperimentSpec, manifest: Manifest, *, workers: int = 0,
              dask_address: str | None = None, progress: bool = True) -> TaskTimes:
    """Run every pending image and pair task; returns what ran and its stage seconds.
    Temporary files that an interrupted earlier run left in ``spec.out`` are removed first."""
    remove_leftovers(spec.out)
    pairs = pending_pairs(spec, manifest)
    if not pairs:
        return TaskTimes()
    paths = distinct_images(pairs)
    images = image_batches(paths, spec.batch_size)
    image_fn, pair_fn = partial(image_task, spec), partial(pair_task, spec)
    if dask_address is not None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ValueError(
                "--dask: needs the 'distributed' package: .venv/bin/pip install "
                "'objchange[dask]'") from exc
        with Client(dask_address) as client:
            image_out = run_dask(client, image_fn, images, label="images", progress=progress)
            pair_out = run_dask(client, pair_fn, pairs, label="pairs", progress=progress)
    elif workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            image_out = run_executor(ex, image_fn, images, label="images", progress=progress)
            pair_out = run_executor(ex, pair_fn, pairs, label="pairs", progress=progress)
    else:
        image_out = run_serial(image_fn, images, label="images", progress=progress)
        pair_out = run_serial(pair_fn, pairs, label="pairs", progress=progress)
    return TaskTimes(len(paths), len(pairs), _times(image_out), _times(pair_out))


def method_metrics(spec: ExperimentSpec, manifest: Manifest) -> dict[str, Metrics]:
    """Metrics of every method from the written grids."""
    return score_prediction_sets(manifest, {m: spec.out / "predictions" / m
                                            for m in spec.methods},
                                 min_fraction=spec.min_fraction)
