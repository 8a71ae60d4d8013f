"""A drive against an open reference store, one query frame at a time (also a live stream).

:class:`Drive` loads the store's reference map once (paths, positions, descriptors made with
this detector's models), then for each query frame computes its LCF and descriptor, chooses its
reference (:mod:`objchange.drive.matching`) and runs change detection against it, the
reference's components coming from the store. The query's components are never stored: a long
drive does not grow the reference store (references' missing components are computed and
stored, as ``detect`` does).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from objchange.components.config import ComponentConfig
from objchange.core.errors import InputError
from objchange.core.image import ImageInput
from objchange.core.prepare import PreparedImage
from objchange.detector import ChangeDetector
from objchange.drive.indexing import describe, descriptor_digest, index_images
from objchange.drive.matching import (
    Match,
    MatchOptions,
    check_positions,
    choose_among,
    find_candidates,
)
from objchange.drive.positions import Position
from objchange.drive.refmap import ReferenceMap, References
from objchange.io.store import ReferenceStore
from objchange.methods.options import LocOptions
from objchange.result import ChangeResult, objects_json

#: Change objects listed per frame.
TOP_OBJECTS = 5


def check_reference_map(refmap: ReferenceMap) -> None:
    """InputError naming ``store`` unless the store holds reference images (cheap: no model is
    loaded)."""
    if len(refmap) == 0:
        raise InputError("store", f"expected a store of reference images, but "
                         f"{refmap.store.path} holds none; index them first")


@dataclass(frozen=True, eq=False)
class DriveFrame:
    """One processed query frame.

    Attributes:
        match: the chosen reference (or why there is none).
        query: the query image, prepared.
        reference: the reference image, prepared; None when skipped.
        result: the change result; None when skipped.
    """

    match: Match
    query: PreparedImage
    reference: PreparedImage | None
    result: ChangeResult | None

    @property
    def max_loc(self) -> float | None:
        """The highest LOC of the frame's grid; None when skipped."""
        return None if self.result is None else float(self.result.loc.max())

    def record(self, query: str) -> dict[str, Any]:
        """The frame's JSON-ready record (``query``: its path as given)."""
        m = self.match
        objects = ([] if self.result is None
                   else objects_json(self.result.top_objects(TOP_OBJECTS)))
        return {"query": query, "reference": m.reference,
                "distance_m": None if m.distance_m is None else round(m.distance_m, 3),
                "similarity": None if m.similarity is None else round(m.similarity, 6),
                "candidates": m.candidates,
                "max_loc": None if self.max_loc is None else round(self.max_loc, 6),
                "objects": objects, "skipped": m.skipped,
                "changes": None if self.result is None or self.result.changes is None
                else self.result.changes.to_json()}


class Drive:
    """Matches query frames to the references of an open store and detects their changes.

    Args:
        store: the reference store (indexed with ``objchange index``, or :meth:`add_reference`).
        method: a registered method; None: the default method.
        config, options: the models (they must be the ones the references were indexed with)
            and the LOC stage's options.
        matching: radius and heading tolerance.
        detector: a detector to share (its models and cache; its store must be ``store``),
            instead of ``method`` / ``config`` / ``options``.

    Raises ValueError when the store holds no reference image, or none indexed with these
    models.
    """

    def __init__(self, store: ReferenceStore, *, method: str | None = None,
                 config: ComponentConfig | None = None, options: LocOptions | None = None,
                 matching: MatchOptions | None = None,
                 detector: ChangeDetector | None = None) -> None:
        self.store = store
        self.refmap = ReferenceMap(store)
        check_reference_map(self.refmap)
        if detector is None:
            detector = ChangeDetector(method, config=config, options=options, store=store)
        elif detector.cache.store is not store:
            raise ValueError("detector: expected one whose cache reads this drive's store")
        self.detector = detector
        self.matching = MatchOptions() if matching is None else matching
        self._lcf = detector.components["lcf"]
        self.descriptor_fp = descriptor_digest(detector.cache, self._lcf)
        self.references: References = self.refmap.load(self.descriptor_fp)
        if len(self.references) == 0:
            c = detector.config
            raise InputError(
                "store", f"{store.path} holds {len(self.refmap)} reference images, none indexed "
                f"with these models (backbone {c.lcf.backbone}, layer {c.lcf.layer or 'default'}, "
                f"long_side {c.long_side}); index them with the same model options")
        self._reference: PreparedImage | None = None

    def prepare(self, image: ImageInput | PreparedImage, *, name: str = "query"
                ) -> PreparedImage:
        """``image`` at the detector's working size."""
        return image if isinstance(image, PreparedImage) else self.detector.prepare(
            image, name=name)

    def add_reference(self, path: str | Path, position: Position | None = None) -> bool:
        """Index the reference image file ``path`` as ``objchange index`` does
        (:func:`objchange.drive.indexing.index_images`: this drive's method components and
        descriptor into the store, path and position into the map) and match against it from
        now on. Returns whether it was new to the map."""
        detector = self.detector
        _, new = index_images(self.refmap, detector.cache, detector.components,
                              detector.method.components, [path], positions=[position],
                              digest=self.descriptor_fp)
        self.references = self.refmap.load(self.descriptor_fp)
        return new == 1

    def match(self, query: ImageInput | PreparedImage, position: Position | None = None
              ) -> Match:
        """The reference chosen for ``query`` (see :mod:`objchange.drive.matching`)."""
        check_positions(self.references.kind, position, store=str(self.store.path))
        prepared = self.prepare(query)
        try:
            return self._match(prepared, position)
        finally:
            self.detector.cache.forget(prepared)

    def _match(self, query: PreparedImage, position: Position | None) -> Match:
        found = find_candidates(self.references, position, self.matching)
        if isinstance(found, Match):
            return found
        descriptor = describe(self.detector.cache, self._lcf, query, persist=False)
        return choose_among(self.references, found, descriptor)

    def _reference_image(self, index: int) -> PreparedImage:
        key = self.references.keys[index]
        if self._reference is not None and self._reference.key == key:
            return self._reference
        if self._reference is not None:
            self.detector.cache.forget(self._reference)
        path = self.references.paths[index]
        image = self.detector.prepare(self.references.files[index],
                                      name=f"reference {path}")
        if image.key != key:
            raise ValueError(f"reference {path}: the image changed since it was indexed "
                             f"({self.references.files[index]}); index it again")
        self._reference = image
        return image

    def process(self, query: ImageInput | PreparedImage, position: Position | None = None
                ) -> DriveFrame:
        """Match ``query`` and detect its changes against the chosen reference (a skipped
        frame has no result)."""
        check_positions(self.references.kind, position, store=str(self.store.path))
        prepared = self.prepare(query)
        try:
            match = self._match(prepared, position)
            if match.index is None:
                return DriveFrame(match, prepared, None, None)
            reference = self._reference_image(match.index)
            for name in self.detector.method.components:
                self.detector.cache.get(prepared, self.detector.components[name], persist=False)
            result = self.detector.detect(reference, prepared)
        finally:
            self.detector.cache.forget(prepared)
        return DriveFrame(match, prepared, reference, result)
