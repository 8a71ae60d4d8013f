"""The experiment's tasks: one per distinct image (its components into the store) and one per
pair (every method's LOC grid and the pair's pictures), run by :mod:`objchange.run.executors`.

Every output is written atomically and a pair task whose outputs exist is skipped, so an
interrupted run resumes where it stopped and recomputes nothing. Metrics are computed from the
written grids (:mod:`objchange.eval.scoring`), so serial, worker and Dask runs score identically.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import ComponentConfig, ComponentSet
from objchange.components.cache import ComponentCache
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.core.resize import resize_rgb
from objchange.detector import ChangeDetector
from objchange.eval.ground_truth import truth_grid
from objchange.io import atomic
from objchange.io.image_keys import ImageKeys
from objchange.io.manifest import Manifest, Pair
from objchange.io.store import ReferenceStore
from objchange.render.outputs import overlay_picture, panel_picture
from objchange.render.pictures import encode_image, mask_image
from objchange.result import ChangeResult
from objchange.run.spec import PAIR_INFO, ExperimentSpec
from objchange.run.timings import stage_of, with_total

THUMBNAIL_WIDTH = 480
PANEL_WIDTH = 1440

# Per-process state, reused across tasks: the models of a configuration and the cache over a
# store file (one connection per process).
_WORKBENCHES: dict[tuple[ComponentConfig, str], tuple[ComponentSet, ComponentCache]] = {}


def _workbench(spec: ExperimentSpec) -> tuple[ComponentSet, ComponentCache]:
    key = (spec.config, str(spec.store))
    if key not in _WORKBENCHES:
        _WORKBENCHES[key] = (ComponentSet(spec.config),
                             ComponentCache(ReferenceStore(spec.store),
                                            long_side=spec.config.long_side))
    return _WORKBENCHES[key]


def _prepare(cache: ComponentCache, path: str | Path, *, name: str) -> PreparedImage:
    """``path`` prepared at the cache's working size; its key is recalled from the store when
    the file is unchanged (no decoding until its pixels are needed)."""
    keys = None if cache.store is None else ImageKeys(cache.store)
    return prepare_image(path, long_side=cache.long_side, name=name, keys=keys)


def close_workbenches() -> None:
    """Close this process's store connections (tests and long-lived callers)."""
    for _, cache in _WORKBENCHES.values():
        if cache.store is not None:
            cache.store.close()
    _WORKBENCHES.clear()


def image_task(spec: ExperimentSpec, paths: Sequence[str]) -> dict[str, float]:
    """Compute (or find) every component of a batch of images in the store (the CNNs see the
    batch together); returns their stage seconds added up (:mod:`objchange.run.timings`:
    prepare and each component computed)."""
    components, cache = _workbench(spec)
    images = [_prepare(cache, p, name=f"image {p}") for p in paths]
    mark = len(cache.spent)
    # Pair tasks read every entry (and replace a damaged one): existence is enough here.
    cache.ensure_many(images, [components[c] for c in spec.components], check=False)
    stages = {"prepare": sum(im.seconds for im in images)}
    for _, component, seconds in cache.spent[mark:]:
        stages[stage_of(component)] = stages.get(stage_of(component), 0.0) + seconds
    del cache.spent[mark:]
    for image in images:
        cache.forget(image)
    return with_total(stages)


def _shrink(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """``image`` shrunk to :data:`THUMBNAIL_WIDTH` (aspect kept; narrower ones unchanged)."""
    h, w = image.shape[:2]
    if w <= THUMBNAIL_WIDTH:
        return image
    return resize_rgb(image, (THUMBNAIL_WIDTH, max(1, round(h * THUMBNAIL_WIDTH / w))))


def _thumbnail(image: NDArray[np.uint8], *, max_width: int = THUMBNAIL_WIDTH) -> bytes:
    return encode_image(image, image_format="JPEG", max_width=max_width)


def write_pictures(spec: ExperimentSpec, pair: Pair, results: Mapping[str, ChangeResult],
                   query: PreparedImage, reference: PreparedImage) -> None:
    """The pair's pictures (one overlay per method, the ground truth, the panel), written
    atomically. They are drawn on thumbnails: drawing at full size and shrinking cost most of a
    warm run's time."""
    small_query, small_reference = _shrink(query.rgb), _shrink(reference.rgb)
    overlays = {method: overlay_picture(result, small_query)
                for method, result in results.items()}
    for method, overlay in overlays.items():
        atomic.write_bytes(spec.picture_path(pair, f"{method}.jpg"), _thumbnail(overlay))
    truth = truth_grid(pair, results[spec.methods[0]].loc.shape, min_fraction=spec.min_fraction)
    atomic.write_bytes(spec.picture_path(pair, "truth.png"),
                       encode_image(mask_image(truth, small_query.shape[1],
                                               small_query.shape[0])))
    panel = panel_picture(small_reference, small_query, overlays[spec.methods[0]])
    atomic.write_bytes(spec.picture_path(pair, "panel.jpg"),
                       _thumbnail(panel, max_width=PANEL_WIDTH))


def pair_task(spec: ExperimentSpec, pair: Pair) -> dict[str, float]:
    """Every method's LOC grid and the pair's info file (and, with ``spec.pictures``, its
    pictures) for one pair, written atomically; returns its stage
    seconds (:mod:`objchange.run.timings`; ``loc`` summed over the methods, each image prepared
    and each component read once)."""
    components, cache = _workbench(spec)
    reference = _prepare(cache, pair.reference, name=f"pair {pair.id!r} reference")
    query = _prepare(cache, pair.query, name=f"pair {pair.id!r} query")
    results = {}
    mark = len(cache.spent)
    for method in spec.methods:
        detector = ChangeDetector(method, options=spec.options, components=components,
                                  cache=cache)
        results[method] = detector.detect(reference, query)
    stages = {"prepare": query.seconds, "reference": reference.seconds,
              "loc": sum(r.timings["loc"] for r in results.values())}
    for key, component, seconds in cache.spent[mark:]:
        stage = stage_of(component) if key == query.key else "reference"
        stages[stage] = stages.get(stage, 0.0) + seconds
    del cache.spent[mark:]
    start = time.perf_counter()
    if spec.pictures:
        write_pictures(spec, pair, results, query, reference)
    atomic.write_json(spec.picture_path(pair, PAIR_INFO),
                      {method: dict(result.info) for method, result in results.items()})
    # The grids last: a pair counts as done only when all its outputs exist.
    for method, result in results.items():
        atomic.write_npy(spec.prediction_path(method, pair), result.loc)
    cache.forget(reference)
    cache.forget(query)
    stages["write"] = time.perf_counter() - start
    return with_total(stages)


def pending_pairs(spec: ExperimentSpec, manifest: Manifest) -> list[Pair]:
    """The pairs whose outputs are not all written yet."""
    return [p for p in manifest.pairs if not all(o.is_file() for o in spec.pair_outputs(p))]


def distinct_images(pairs: Sequence[Pair]) -> list[str]:
    """Distinct image paths of ``pairs``, references first, in manifest order."""
    seen = dict.fromkeys([str(p.reference) for p in pairs] + [str(p.query) for p in pairs])
    return list(seen)


def image_batches(paths: Sequence[str], size: int) -> list[tuple[str, ...]]:
    """``paths`` in consecutive batches of ``size`` (the last may be shorter)."""
    return [tuple(paths[k:k + size]) for k in range(0, len(paths), size)]
