"""The paper's experiment: every pair of a manifest through every method, scored.

First one image task per distinct image (its components computed once into the store), then one
pair task per pair (:mod:`objchange.run.tasks`), serially, in local worker processes or on a Dask
distributed cluster (:mod:`objchange.run.executors`); metrics come from the written grids.
"""

from __future__ import annotations

from functools import partial

from objchange.eval.metrics import Metrics
from objchange.eval.scoring import score_predictions
from objchange.io.atomic import remove_leftovers
from objchange.io.manifest import Manifest
from objchange.run.executors import run_dask, run_executor, run_serial
from objchange.run.spec import ExperimentSpec
from objchange.run.tasks import distinct_images, image_task, pair_task, pending_pairs


def run_tasks(spec: ExperimentSpec, manifest: Manifest, *, workers: int = 0,
              dask_address: str | None = None, progress: bool = True) -> int:
    """Run every pending image and pair task; returns the number of pairs computed. Temporary
    files that an interrupted earlier run left in ``spec.out`` are removed first."""
    remove_leftovers(spec.out)
    pairs = pending_pairs(spec, manifest)
    if not pairs:
        return 0
    images = distinct_images(pairs)
    image_fn, pair_fn = partial(image_task, spec), partial(pair_task, spec)
    if dask_address is not None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ValueError(
                "--dask: needs the 'distributed' package: .venv/bin/pip install "
                "'objchange[dask]'") from exc
        with Client(dask_address) as client:
            run_dask(client, image_fn, images, label="images", progress=progress)
            run_dask(client, pair_fn, pairs, label="pairs", progress=progress)
    elif workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            run_executor(ex, image_fn, images, label="images", progress=progress)
            run_executor(ex, pair_fn, pairs, label="pairs", progress=progress)
    else:
        run_serial(image_fn, images, label="images", progress=progress)
        run_serial(pair_fn, pairs, label="pairs", progress=progress)
    return len(pairs)


def method_metrics(spec: ExperimentSpec, manifest: Manifest) -> dict[str, Metrics]:
    """Metrics of every method from the written grids."""
    return {m: score_predictions(manifest, spec.out / "predictions" / m,
                                 min_fraction=spec.min_fraction)
            for m in spec.methods}
