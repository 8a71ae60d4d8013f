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
from collections.abc import Mapping, Sequence

from objchange.components.cache import component_fingerprint
from objchange.core.locations import location
from objchange.core.timings import with_total
from objchange.io import atomic
from objchange.io.image_keys import ImageKeys
from objchange.io.manifest import Manifest, Pair
from objchange.io.store import DamagedEntryError, ReferenceStore, StoreWarning
from objchange.run.spec import PAIR_INFO, ExperimentSpec
from objchange.run.tasks import (
    Arrays,
    ImageBatch,
    ImageWork,
    KnownKey,
    PairInputs,
    PairOutputs,
    models,
)


def client_digests(spec: ExperimentSpec) -> dict[str, str]:
    """``{component name: fingerprint digest}`` of the spec's components, made here without
    loading a model; {} where this process cannot make them (e.g. a model file only the
    workers have: the image tasks then tell them). The components are this process's
    (:func:`objchange.run.tasks.models`), shared with the tasks a serial run does here."""
    components = models(spec.config)
    try:
        return {name: component_fingerprint(components[name], long_side=spec.config.long_side)
                for name in spec.task.components}
    except (FileNotFoundError, ValueError):
        return {}


class ExperimentWriter:
    """Writes what the tasks of ``spec`` return into ``store`` and ``spec.out``.

    It also remembers each local image's content key in the store
    (:class:`objchange.io.image_keys.ImageKeys`): an image whose key it recalls and whose
    components are all stored needs no image task, and its pair tasks get the key, so that they
    decode it only for its pixels (pictures, or a method that reads them)."""

    def __init__(self, spec: ExperimentSpec, store: ReferenceStore) -> None:
        self.spec, self.store = spec, store
        self._memo = ImageKeys(store)
        self._held = frozenset(store.keys())
        self._known: dict[str, KnownKey] = {}  # image location -> content key and size
        self._digests = client_digests(spec)  # component name -> fingerprint digest
        # the last pair's reference location and its stored components (read once: later
        # pairs of the same reference get them with a read time of 0)
        self._reference: tuple[str, dict[str, tuple[Arrays, float]]] | None = None

    def image_work(self) -> ImageWork:
        """What every image task gets: the spec and the entries the store holds."""
        return ImageWork(self.spec.task, self._held)

    def need_tasks(self, locations: Sequence[str]) -> list[str]:
        """The image locations that need an image task: those whose key this store does not
        recall or one of whose components it lacks."""
        if len(self._digests) < len(self.spec.task.components):
            return list(locations)
        todo = []
        for loc in locations:
            known = self._memo.recall(location(loc), self.spec.config.long_side)
            if known is not None and all((known[0], d) in self._held
                                         for d in self._digests.values()):
                self._known[loc] = KnownKey(*known)
            else:
                todo.append(loc)
        return todo

    def images_done(self, batch: ImageBatch) -> Mapping[str, float]:
        """Put ``batch``'s components in the store and remember its images' keys; returns its
        stage seconds."""
        self._digests.update(batch.digests)
        for image in batch.images:
            self._known[image.location] = KnownKey(image.key, image.size)
            for digest, arrays in image.computed.items():
                self.store.put(image.key, digest, arrays)
            self._memo.remember(location(image.location), self.spec.config.long_side,
                                image.key, image.size)
        return batch.stages

    def _stored(self, loc: object, where: str) -> dict[str, tuple[Arrays, float]]:
        known = self._known.get(str(loc))
        out: dict[str, tuple[Arrays, float]] = {}
        if known is None:
            return out
        key = known.key
        for name, digest in self._digests.items():
            start = time.perf_counter()
            try:
                arrays = self.store.get(key, digest)
            except DamagedEntryError as exc:
                warnings.warn(f"{exc} ({name} of the {where}); the pair task recomputes it "
                              "and it is replaced", StoreWarning, stacklevel=2)
                continue
            if arrays is not None:
                out[digest] = (arrays, time.perf_counter() - start)
        return out

    def pair_inputs(self, pair: Pair) -> PairInputs:
        """``pair`` with the stored components of its images (after the image tasks); the
        reference's are read once for consecutive pairs that share it (a CDnet sequence's
        pairs all do)."""
        ref = str(pair.reference)
        if self._reference is not None and self._reference[0] == ref:
            given = {d: (arrays, 0.0) for d, (arrays, _) in self._reference[1].items()}
        else:
            given = self._stored(pair.reference, f"pair {pair.id!r} reference")
            self._reference = ref, given
        return PairInputs(pair, given,
                          self._stored(pair.query, f"pair {pair.id!r} query"),
                          self._known.get(str(pair.reference)), self._known.get(str(pair.query)))

    def pair_done(self, outputs: PairOutputs) -> dict[str, float]:
        """Write a pair's outputs atomically, its grids last; returns its stage seconds
        (``write`` includes the writing)."""
        start = time.perf_counter()
        spec, pair = self.spec, outputs.pair
        for key, entries in outputs.computed.items():
            for digest, arrays in entries.items():
                self.store.put(key, digest, arrays, replace=True)
        if outputs.computed:
            self._reference = None  # read again: an entry of it may have been replaced
        for name, data in outputs.pictures.items():
            atomic.write_bytes(spec.picture_path(pair, name), data)
        atomic.write_json(spec.picture_path(pair, PAIR_INFO), dict(outputs.info))
        for method, values in outputs.pixel_maps.items():
            atomic.write_npy(spec.pixel_map_path(method, pair), values)
        for method, changes in outputs.changes.items():
            atomic.write_json(spec.changes_path(method, pair), {"changes": changes})
        for method, grid in outputs.grids.items():
            atomic.write_npy(spec.prediction_path(method, pair), grid)
        stages = dict(outputs.stages)
        stages["write"] = stages.get("write", 0.0) + time.perf_counter() - start
        return with_total(stages)


def pending_pairs(spec: ExperimentSpec, manifest: Manifest) -> list[Pair]:
    """The pairs whose outputs are not all written yet."""
    return [p for p in manifest.pairs if not all(o.is_file() for o in spec.pair_outputs(p))]


