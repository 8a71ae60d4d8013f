"""The client's side of the experiment's tasks: the one writer of the store and the output
folder (:mod:`objchange.run.tasks` only compute).

It puts every component an image task computed in the store, reads the stored components of a
pair's two images for its pair task, and writes each pair's outputs atomically, the grids last:
a pair counts as done only when all its outputs exist, so an interrupted run resumes where it
stopped and recomputes nothing. Metrics are computed from the written grids
(:mod:`objchange.eval.scoring`), so serial, worker and Dask runs score identically.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping

from objchange.io import atomic
from objchange.io.manifest import Manifest, Pair
from objchange.io.store import DamagedEntryError, ReferenceStore, StoreWarning
from objchange.run.spec import PAIR_INFO, ExperimentSpec
from objchange.run.tasks import Arrays, ImageBatch, ImageWork, PairInputs, PairOutputs
from objchange.run.timings import with_total


class ExperimentWriter:
    """Writes what the tasks of ``spec`` return into ``store`` and ``spec.out``."""

    def __init__(self, spec: ExperimentSpec, store: ReferenceStore) -> None:
        self.spec, self.store = spec, store
        self._keys: dict[str, str] = {}  # image location -> content key
        self._digests: dict[str, str] = {}  # component name -> fingerprint digest

    def image_work(self) -> ImageWork:
        """What every image task gets: the spec and the entries the store holds."""
        return ImageWork(self.spec.task, frozenset(self.store.keys()))

    def images_done(self, batch: ImageBatch) -> Mapping[str, float]:
        """Put ``batch``'s components in the store; returns its stage seconds."""
        self._digests.update(batch.digests)
        for image in batch.images:
            self._keys[image.location] = image.key
            for digest, arrays in image.computed.items():
                self.store.put(image.key, digest, arrays)
        return batch.stages

    def _stored(self, location: object, where: str) -> dict[str, tuple[Arrays, float]]:
        key = self._keys.get(str(location))
        out: dict[str, tuple[Arrays, float]] = {}
        if key is None:
            return out
        for name, digest in self._digests.items():
            start = time.perf_counter()
            try:
                arrays = self.store.get(key, digest)
            except DamagedEntryError as exc:
                warnings.warn(f"{exc} ({name} of the {where}); the pair task recomputes it",
                              StoreWarning, stacklevel=2)
                continue
            if arrays is not None:
                out[digest] = (arrays, time.perf_counter() - start)
        return out

    def pair_inputs(self, pair: Pair) -> PairInputs:
        """``pair`` with the stored components of its images (after the image tasks)."""
        return PairInputs(pair, self._stored(pair.reference, f"pair {pair.id!r} reference"),
                          self._stored(pair.query, f"pair {pair.id!r} query"))

    def pair_done(self, outputs: PairOutputs) -> dict[str, float]:
        """Write a pair's outputs atomically, its grids last; returns its stage seconds
        (``write`` includes the writing)."""
        start = time.perf_counter()
        spec, pair = self.spec, outputs.pair
        for name, data in outputs.pictures.items():
            atomic.write_bytes(spec.picture_path(pair, name), data)
        atomic.write_json(spec.picture_path(pair, PAIR_INFO), dict(outputs.info))
        for method, grid in outputs.grids.items():
            atomic.write_npy(spec.prediction_path(method, pair), grid)
        stages = dict(outputs.stages)
        stages["write"] = stages.get("write", 0.0) + time.perf_counter() - start
        return with_total(stages)


def pending_pairs(spec: ExperimentSpec, manifest: Manifest) -> list[Pair]:
    """The pairs whose outputs are not all written yet."""
    return [p for p in manifest.pairs if not all(o.is_file() for o in spec.pair_outputs(p))]


