"""The paper's experiment: every pair of a manifest through every method, scored.

First one image task per batch of distinct images (the components the store lacks, the CNNs
running on the batch together), then one pair task per pair (:mod:`objchange.run.tasks`),
serially, in local worker processes or on a Dask distributed cluster
(:mod:`objchange.run.executors`). Tasks only compute; this process is the one writer of the store
and the output folder (:mod:`objchange.run.writer`); metrics come from the written grids.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from objchange.core.errors import InputError
from objchange.core.timings import add_up
from objchange.eval.metrics import Metrics
from objchange.eval.scoring import score_prediction_sets
from objchange.io.atomic import remove_leftovers
from objchange.io.manifest import Manifest
from objchange.io.store import ReferenceStore
from objchange.run.executors import (
    DaskRunner,
    ExecutorRunner,
    Runner,
    SerialRunner,
    local_pool,
)
from objchange.run.scheduler import check_scheduler
from objchange.run.spec import ExperimentSpec
from objchange.run.tasks import distinct_images, image_batches, image_task, pair_task
from objchange.run.writer import ExperimentWriter, pending_pairs


@dataclass(frozen=True)
class TaskTimes:
    """What :func:`run_tasks` ran: how many image and pair tasks, and their stage seconds added
    up (:mod:`objchange.core.timings`; summed over workers, so more than the wall time when they
    run in parallel)."""

    images: int = 0
    pairs: int = 0
    image_stages: dict[str, float] = field(default_factory=dict)
    pair_stages: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"images": self.images, "pairs": self.pairs,
                "image_stages_s": self.image_stages, "pair_stages_s": self.pair_stages}


@contextmanager
def runner(*, workers: int = 0, dask_address: str | None = None) -> Iterator[Runner]:
    """The runner of a run: on the Dask scheduler at ``dask_address``, in ``workers`` local
    processes (more than 1), else serial."""
    if dask_address is not None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise InputError("dask_address", "needs the 'distributed' package (objchange's "
                             "extra 'dask')") from exc
        check_scheduler(dask_address)
        with Client(dask_address) as client:
            yield DaskRunner(client)
    elif workers > 1:
        with local_pool(workers) as ex:
            yield ExecutorRunner(ex, window=2 * workers)
    else:
        yield SerialRunner()


def run_tasks(spec: ExperimentSpec, manifest: Manifest, *, workers: int = 0,
              dask_address: str | None = None, progress: bool = True) -> TaskTimes:
    """Run every pending image and pair task; returns what ran and its stage seconds.
    Temporary files that an interrupted earlier run left in ``spec.out`` are removed first."""
    remove_leftovers(spec.out)
    pairs = pending_pairs(spec, manifest)
    if not pairs:
        return TaskTimes()
    with (runner(workers=workers, dask_address=dask_address) as run,
          ReferenceStore(spec.store) as store):
        writer = ExperimentWriter(spec, store)
        paths = writer.need_tasks(distinct_images(pairs))
        batches = image_batches(paths, spec.batch_size)
        image_out = run.map(image_task, batches, shared=writer.image_work(),
                            finish=writer.images_done, total=len(batches), label="images",
                            progress=progress)
        pair_out = run.map(pair_task, (writer.pair_inputs(p) for p in pairs), shared=spec.task,
                           finish=writer.pair_done, total=len(pairs), label="pairs",
                           progress=progress)
    return TaskTimes(len(paths), len(pairs), add_up(image_out), add_up(pair_out))


def method_metrics(spec: ExperimentSpec, manifest: Manifest) -> dict[str, Metrics]:
    """Metrics of every method from the written grids (pixel-level ones from the written
    pixel-level maps)."""
    return score_prediction_sets(manifest, {m: spec.out / "predictions" / m
                                            for m in spec.methods},
                                 min_fraction=spec.min_fraction,
                                 pixel_folders={m: spec.out / "pixels" / m
                                                for m in spec.methods})
