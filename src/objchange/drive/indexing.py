"""Indexing reference images: their components into the store, and their path, descriptor (from
the LCF) and optional position into the store's reference map (:func:`index_references`, what
``objchange index`` and :meth:`objchange.drive.Drive.add_reference` run)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import Component, ComponentSet
from objchange.components.cache import ComponentCache, component_fingerprint
from objchange.components.config import ComponentConfig
from objchange.core.errors import InputError
from objchange.core.image import check_image_file
from objchange.core.integral import FeatureMap
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.drive.descriptor import descriptor_fingerprint, global_descriptor
from objchange.drive.positions import Position
from objchange.drive.refmap import ReferenceMap
from objchange.io.image_keys import ImageKeys
from objchange.io.progress import ProgressCallback
from objchange.io.store import ReferenceStore
from objchange.methods.registry import components_of, default_method

#: Images that go through the CNNs together unless told otherwise.
DEFAULT_BATCH = 4


def descriptor_digest(cache: ComponentCache, lcf: Component[Any]) -> str:
    """The fingerprint under which descriptors of ``lcf``'s maps at the cache's working size
    are stored (loads the LCF model: its weights' hash is part of it)."""
    return descriptor_fingerprint(component_fingerprint(lcf, long_side=cache.long_side))


def describe(cache: ComponentCache, lcf: Component[Any], image: PreparedImage, *,
             persist: bool) -> NDArray[np.float32]:
    """The (D,) unit descriptor of ``image`` from its LCF map (from the cache; a computed map is
    stored only when ``persist``)."""
    value: FeatureMap = cache.get(image, lcf, persist=persist)
    return global_descriptor(value)


def index_reference(refmap: ReferenceMap, cache: ComponentCache, lcf: Component[Any],
                    image: PreparedImage, *, path: str, position: Position | None = None,
                    digest: str | None = None) -> bool:
    """Add ``image`` (read from the file ``path``, as given) to the map with its descriptor and
    optional position; its LCF map goes into the store too. Returns whether the image had no
    descriptor of this fingerprint before. ``digest``: :func:`descriptor_digest`, when known."""
    fp = descriptor_digest(cache, lcf) if digest is None else digest
    new = not refmap.has_descriptor(image.key, fp)
    refmap.add(image.key, path=path, file=Path(path).resolve(), descriptor_fp=fp,
               descriptor=describe(cache, lcf, image, persist=True), position=position)
    return new


@dataclass(frozen=True)
class IndexSummary:
    """What :func:`index_references` did.

    Attributes:
        images: reference images given (an image given twice counts twice).
        added: store entries this call added (not those another process added meanwhile).
        entries: entries in the store afterwards.
        mapped: images new to the reference map (for these models).
        reference_map: images in the reference map afterwards.
    """

    images: int
    added: int
    entries: int
    mapped: int
    reference_map: int


def index_images(refmap: ReferenceMap, cache: ComponentCache, components: ComponentSet,
                 names: Sequence[str], paths: Sequence[str | Path], *,
                 positions: Sequence[Position | None] | None = None,
                 batch_size: int = DEFAULT_BATCH, digest: str | None = None,
                 name: str = "reference", progress: ProgressCallback | None = None
                 ) -> tuple[int, int]:
    """Index the image files ``paths`` with the loaded ``components`` and ``cache`` (whose store
    is ``refmap``'s): the components ``names`` and the LCF of each image computed in batches of
    ``batch_size`` and stored, then each image put into the map with its position (``positions``,
    one per path, or None). Returns (store entries added, images new to the map). ``name``
    prefixes an image's errors; ``progress`` gets (images done, images)."""
    where = [None] * len(paths) if positions is None else list(positions)
    if len(where) != len(paths):
        raise InputError("positions", f"expected one per image ({len(paths)}), got "
                         f"{len(where)}")
    keys = None if cache.store is None else ImageKeys(cache.store)
    needed = [components[n] for n in dict.fromkeys((*names, "lcf"))]  # lcf: descriptors
    lcf = components["lcf"]
    fp = descriptor_digest(cache, lcf) if digest is None else digest
    added = mapped = 0
    if progress is not None:
        progress(0, len(paths))
    for start in range(0, len(paths), batch_size):
        batch = [str(p) for p in paths[start:start + batch_size]]
        images = [prepare_image(p, long_side=cache.long_side, name=f"{name} {p}", keys=keys)
                  for p in batch]
        added += cache.ensure_many(images, needed)
        for path, image, position in zip(batch, images, where[start:start + batch_size],
                                         strict=True):
            mapped += index_reference(refmap, cache, lcf, image, path=path, position=position,
                                      digest=fp)
            cache.forget(image)
        if progress is not None:
            progress(start + len(batch), len(paths))
    return added, mapped


def index_references(store: ReferenceStore, references: Sequence[str | Path], *,
                     methods: Sequence[str] | None = None, config: ComponentConfig | None = None,
                     positions: Sequence[Position] | None = None,
                     batch_size: int = DEFAULT_BATCH,
                     progress: ProgressCallback | None = None) -> IndexSummary:
    """Compute and store the components of ``methods`` (None: the default method) and the LCF of
    each reference image file, and put each image into the store's reference map with its
    descriptor and its position (``positions``: one per reference, all of one coordinate kind,
    e.g. from :func:`objchange.drive.positions.read_positions`). Entries already stored are not
    computed again. ``progress`` gets (images done, images).

    Errors, all before any model loads: a missing or unreadable reference file (naming
    ``references``); :class:`InputError` naming ``positions``, ``batch_size`` or ``store`` (a
    read-only one).
    """
    if batch_size < 1:
        raise InputError("batch_size", f"expected 1 or more, got {batch_size}")
    for path in references:
        check_image_file(path, name="references")
    if store.read_only:
        raise InputError("store", f"expected a store that can be written, got the read-only "
                         f"{store.path} (indexing stores into it)")
    refmap = ReferenceMap(store)
    if positions:
        refmap.check_kind(positions[0].kind)
    names = components_of(list(methods) if methods else [default_method().name])
    components = ComponentSet(config)
    cache = ComponentCache(components, store)
    added, mapped = index_images(refmap, cache, components, names, references,
                                 positions=positions, batch_size=batch_size, progress=progress)
    return IndexSummary(images=len(references), added=added, entries=len(store), mapped=mapped,
                        reference_map=len(refmap))
