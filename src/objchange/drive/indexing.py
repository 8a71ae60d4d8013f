"""Adding reference images to the reference map: descriptor from the LCF, path, position."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import Component
from objchange.components.cache import ComponentCache, component_fingerprint
from objchange.core.integral import FeatureMap
from objchange.core.prepare import PreparedImage
from objchange.drive.descriptor import descriptor_fingerprint, global_descriptor
from objchange.drive.positions import Position
from objchange.drive.refmap import ReferenceMap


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
