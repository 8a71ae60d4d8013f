"""Change detection between a reference and a query image with one registered method.

``ChangeDetector(method)`` runs a method of the registry (:mod:`objchange.methods.registry`;
``objchange methods`` lists them) on pairs of images of any size: each image goes to its working
size (:func:`objchange.core.prepare.prepare_image`), its components come from the component cache
(memory, then the optional reference store, then computed), and the method's output becomes a
:class:`objchange.result.ChangeResult` in query pixels, with its LOC grid refined to a
pixel-level map along the query's edges (:func:`query_pixel_map`),
and with its change objects and verdict (:mod:`objchange.change_stage`).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from objchange.change_stage import Detector, detect_changes
from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.components.config import ComponentConfig
from objchange.core.image import ImageInput
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.core.refine import RefineOptions, refine_loc
from objchange.core.resize import resize_rgb
from objchange.core.timings import TimingLog, with_total
from objchange.io.image_keys import ImageKeys
from objchange.io.store import ReferenceStore
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, default_method, get_method
from objchange.result import ChangeResult

#: The refinement of every detection unless told otherwise.
DEFAULT_REFINE = RefineOptions()


class ChangeDetector:
    """Detects object-level changes of a query image against a reference image.

    Args:
        method: a registered method's name; None: the default method.
        config: the models and their options (what the store's entries depend on).
        options: the LOC stage's options (object methods).
        store: a reference store; components found there are not recomputed, computed ones are
            added.
        components: the loaded models of another detector, instead of ``config``.
        cache: the cached values (and their components and store) of another detector
            (:meth:`for_method`), instead of ``config`` / ``store``.
        refine: the refinement of the LOC grid to the result's ``loc_pixels``; None: none.

    Raises:
        ValueError: an unknown method; :meth:`detect` raises the image errors of
            :mod:`objchange.core.image` for an input that cannot be read.
        TypeError: ``config`` with ``components``, or ``store`` with ``cache``.

    Example::

        result = ChangeDetector().detect("reference.png", "query.png")
        result.changes.changed, [(o.kind, o.label, o.score) for o in result.changes.objects]
    """

    def __init__(self, method: str | None = None, *, config: ComponentConfig | None = None,
                 options: LocOptions | None = None, store: ReferenceStore | None = None,
                 components: ComponentSet | None = None,
                 cache: ComponentCache | None = None,
                 refine: RefineOptions | None = DEFAULT_REFINE) -> None:
        self.method: Method = default_method() if method is None else get_method(method)
        self.refine = refine
        if components is not None and config is not None:
            raise TypeError("config, components: expected one of them, got both")
        if cache is not None and (store is not None or config is not None):
            raise TypeError("cache: expected it without config or store (it holds its "
                            "components and store), got them together")
        if cache is not None and components not in (None, cache.components):
            raise TypeError("components: expected the cache's (a cache keeps the values of one "
                            "component set), got another set")
        self.options = LocOptions() if options is None else options
        # A cache of its own is this detector's alone: it forgets each query once detected, so
        # a long-lived detector (a live drive) does not accumulate them.
        self._owns_cache = cache is None
        if cache is None:
            cache = ComponentCache(ComponentSet(config) if components is None else components,
                                   store)
        self.cache = cache
        self.components = cache.components

    @property
    def config(self) -> ComponentConfig:
        return self.components.config

    def for_method(self, method: str | None) -> ChangeDetector:
        """A detector for another method sharing this one's models, cache and options."""
        return ChangeDetector(method, options=self.options, cache=self.cache,
                              refine=self.refine)

    def prepare(self, image: ImageInput, *, name: str = "image") -> PreparedImage:
        """``image`` decoded and resized to this detector's working size (a file whose key the
        store remembers is decoded only when its pixels are needed)."""
        keys = None if self.cache.store is None else ImageKeys(self.cache.store)
        return prepare_image(image, long_side=self.config.long_side, name=name, keys=keys)

    def analyse(self, image: PreparedImage) -> int:
        """Compute (and store) the components this detector's method needs of ``image`` that are
        neither in memory nor intact in the store; returns how many entries this call stored
        (how many it computed without a store)."""
        return self.cache.ensure(image, [self.components[c] for c in self.method.components])

    def _label_detector(self) -> Detector | None:
        """The YOLO network that labels change objects by crops, when the method uses YOLO."""
        if "yolo" not in self.method.components:
            return None
        network: Detector = self.components["yolo"].detector  # type: ignore[attr-defined]
        return network

    def detect(self, reference: ImageInput | PreparedImage,
               query: ImageInput | PreparedImage) -> ChangeResult:
        """The change result of ``query`` against ``reference`` (paths or RGB uint8 arrays, of
        any sizes: each goes to its working size)."""
        ref = reference if isinstance(reference, PreparedImage) else self.prepare(
            reference, name="reference")
        qry = query if isinstance(query, PreparedImage) else self.prepare(query, name="query")
        inputs = MethodInputs(self.method, self.components, self.cache, ref, qry)
        with self.cache.timed() as log:
            start = time.perf_counter()
            output = self.method.run(inputs, self.options)
            loc_pixels = None if self.refine is None else query_pixel_map(output.loc, qry,
                                                                          self.refine)
            changes = detect_changes(inputs, output, detector=self._label_detector())
            run_s = time.perf_counter() - start
        timings = detection_timings(log, query=qry, reference=ref, run_s=run_s)
        if self._owns_cache and qry.key != ref.key:
            # Its own cache keeps the reference's values for the next query, not the query's.
            self.cache.forget(qry)
        return ChangeResult.from_output(self.method.name, output, query=qry, reference=ref,
                                        timings=timings, loc_pixels=loc_pixels,
                                        changes=changes)


def query_pixel_map(loc: NDArray[np.float32], query: PreparedImage,
                    options: RefineOptions) -> NDArray[np.float32]:
    """(H, W) float32 pixel-level map in the query's pixels (``query.image_size``) of its (h, w)
    LOC grid: refined (:func:`objchange.core.refine.refine_loc`) at the query as given when it
    is no larger than its working image (its pixels, not their enlargement), else at the working
    image, then resized bilinearly to the query's size."""
    import cv2

    width, height = query.image_size
    working_w, working_h = query.working_size
    if width * height <= working_w * working_h:
        image = resize_rgb(query.rgb, (width, height))
    else:
        image = query.working
    refined = refine_loc(loc, image, options)
    if refined.shape == (height, width):
        return refined
    return np.asarray(cv2.resize(refined, (width, height), interpolation=cv2.INTER_LINEAR),
                      dtype=np.float32).reshape(height, width)


def detection_timings(log: TimingLog, *, query: PreparedImage, reference: PreparedImage,
                      run_s: float) -> dict[str, float]:
    """Stage seconds of one detection (:mod:`objchange.core.timings`) from the cache's timing
    log of the method's run and the run's wall time ``run_s``: the query's prepare and
    components, the reference's prepare and components as ``reference``, the rest of the run as
    ``loc``, the object stage included (``write`` 0: the writer adds it)."""
    stages = log.stages(query=query.key,
                        start={"prepare": query.seconds, "reference": reference.seconds})
    stages["loc"] = max(0.0, run_s - log.seconds())
    return with_total(stages)
