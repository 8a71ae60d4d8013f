"""The experiment's tasks: one per batch of distinct images (their components) and one per pair
(every method's LOC grid and the pair's pictures), run by :mod:`objchange.run.executors`.

Tasks only compute: they never open the store nor write in the output folder, so they run alike
in this process, in local worker processes and on Dask workers of other machines, which need
nothing of the client's but the inputs (paths or URLs they can read,
:mod:`objchange.core.locations`).

- :func:`image_task` prepares a batch of images and computes each component the store does not
  hold yet (it is told the (image key, fingerprint) entries the store holds); it returns their
  arrays (:class:`ImageBatch`).
- :func:`pair_task` gets the stored components of both images (:class:`PairInputs`; one it is not
  given it computes), runs every method (:func:`pair_outputs`) and returns the grids, infos and
  picture bytes (:class:`PairOutputs`).

The client is their one writer (:mod:`objchange.run.writer`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.components.config import ComponentConfig
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.core.timings import TimingLog, with_total
from objchange.detector import ChangeDetector
from objchange.eval.ground_truth import truth_grid
from objchange.io.image_files import encode_image
from objchange.io.jsonfile import box_rows
from objchange.io.manifest import Pair
from objchange.render.outputs import overlay_picture, panel_picture, truth_picture
from objchange.result import ChangeResult
from objchange.run.spec import TaskSpec

#: A component's value as the store keeps it (``Component.to_arrays``).
Arrays = dict[str, NDArray[Any]]

# Per-process models of each configuration, reused across tasks.
_MODELS: dict[ComponentConfig, ComponentSet] = {}


def models(config: ComponentConfig) -> ComponentSet:
    """This process's components of ``config`` (their models load once, on first use)."""
    if config not in _MODELS:
        _MODELS[config] = ComponentSet(config)
    return _MODELS[config]


@dataclass(frozen=True)
class ImageWork:
    """What every image task gets: the task spec and the (image key, fingerprint digest) entries
    the store already holds (those are not computed again)."""

    task: TaskSpec
    held: frozenset[tuple[str, str]] = frozenset()


@dataclass(frozen=True, eq=False)
class ImageComponents:
    """One image of a batch: its location (as given), content key, (width, height) as given and
    the components computed for it (``{fingerprint digest: arrays}``; empty when the store held
    them all)."""

    location: str
    key: str
    size: tuple[int, int]
    computed: Mapping[str, Arrays]


@dataclass(frozen=True, eq=False)
class ImageBatch:
    """What an image task returns: its images, the fingerprint digest of each component
    (``{name: digest}``) and its stage seconds (:mod:`objchange.core.timings`)."""

    images: tuple[ImageComponents, ...]
    digests: Mapping[str, str]
    stages: Mapping[str, float]


def image_task(work: ImageWork, locations: Sequence[str]) -> ImageBatch:
    """Prepare a batch of images and compute each component the store does not hold (the CNNs
    see the batch together); stages: prepare and each component computed."""
    components = models(work.task.config)
    cache = ComponentCache(components)
    images = [prepare_image(p, long_side=cache.long_side, name=f"image {p}") for p in locations]
    distinct = list(dict((im.key, im) for im in images).values())
    computed: dict[str, dict[str, Arrays]] = {im.key: {} for im in distinct}
    digests = {}
    with cache.timed() as log:
        for name in work.task.components:
            component = components[name]
            digests[name] = cache.digest(component)
            todo = [im for im in distinct if cache.key(im, component) not in work.held]
            cache.ensure_many(todo, [component])
            for image in todo:
                computed[image.key][digests[name]] = component.to_arrays(
                    cache.get(image, component))
    stages = log.stages(start={"prepare": sum(im.seconds for im in images)})
    return ImageBatch(tuple(ImageComponents(str(p), im.key, im.size, computed[im.key])
                            for p, im in zip(locations, images, strict=True)),
                      digests, with_total(stages))


@dataclass(frozen=True)
class KnownKey:
    """The content key and size (as given) the client knows of one image (a
    :class:`objchange.core.prepare.KeyMemo` for that image: it is then decoded only if its
    pixels are needed, and checked against the key)."""

    key: str
    size: tuple[int, int]

    def recall(self, path: Path | str, long_side: int) -> tuple[str, tuple[int, int]]:
        return self.key, self.size

    def remember(self, path: Path | str, long_side: int, key: str, size: tuple[int, int]
                 ) -> None:
        """Nothing: the client remembers keys, in its store."""


@dataclass(frozen=True, eq=False)
class PairInputs:
    """A pair and the stored components of its images: ``{fingerprint digest: (arrays, seconds
    the client took to read them)}`` for the reference and for the query, and each image's key
    when the client knows it (None: the task decodes the image to find it)."""

    pair: Pair
    reference: Mapping[str, tuple[Arrays, float]]
    query: Mapping[str, tuple[Arrays, float]]
    reference_key: KnownKey | None = None
    query_key: KnownKey | None = None


@dataclass(frozen=True, eq=False)
class PairOutputs:
    """Everything a pair writes: each method's (h, w) float32 LOC grid and (H, W) float16
    pixel-level map (query pixels), ``{method: result info}``
    (:func:`result_info`), the pictures' encoded bytes by
    file name (``<method>.jpg``, ``truth.jpg``, ``panel.jpg``; none without
    ``TaskSpec.pictures``), the stage seconds so far (``write``: drawing and encoding) and
    the components the task computed because it was not given them (``{image key:
    {fingerprint digest: arrays}}``, e.g. for a damaged store entry: the client stores them in
    its place) and each method's change objects and verdict (``{method:
    Changes.to_json()}``).
    """

    pair: Pair
    grids: Mapping[str, NDArray[np.float32]]
    pixel_maps: Mapping[str, NDArray[np.float16]]
    info: Mapping[str, dict[str, Any]]
    pictures: Mapping[str, bytes]
    stages: Mapping[str, float]
    computed: Mapping[str, Mapping[str, Arrays]] = field(default_factory=dict)
    changes: Mapping[str, dict[str, Any]] = field(default_factory=dict)


def pair_task(task: TaskSpec, inputs: PairInputs) -> PairOutputs:
    """Prepare the pair's two images, take the components it was given (a store-less cache
    computes any other one) and compute its outputs (:func:`pair_outputs`)."""
    components = models(task.config)
    cache = ComponentCache(components)
    pair = inputs.pair
    reference = prepare_image(pair.reference, long_side=cache.long_side,
                              name=f"pair {pair.id!r} reference", keys=inputs.reference_key)
    query = prepare_image(pair.query, long_side=cache.long_side, name=f"pair {pair.id!r} query",
                          keys=inputs.query_key)
    missing: list[tuple[PreparedImage, str]] = []
    with cache.timed() as log:
        for image, given in ((reference, inputs.reference), (query, inputs.query)):
            for name in task.components:
                entry = given.get(cache.digest(components[name]))
                if entry is None:
                    missing.append((image, name))
                else:
                    cache.add(image, components[name], entry[0], seconds=entry[1])
        outputs = pair_outputs(task, pair, reference, query, components=components,
                               cache=cache, log=log)
    computed: dict[str, dict[str, Arrays]] = {}
    for image, name in missing:
        component = components[name]
        computed.setdefault(image.key, {})[cache.digest(component)] = component.to_arrays(
            cache.get(image, component))
    return replace(outputs, computed=computed)


def _jpeg(image: NDArray[np.uint8]) -> bytes:
    return encode_image(image, image_format="JPEG")


def disappeared_boxes(pair: Pair) -> NDArray[np.float64]:
    """(M, 4) ground-truth boxes of objects gone from the query, in reference pixels: the
    manifest's ``"disappeared"`` key where it holds ``[[x1, y1, x2, y2], ...]``, else none."""
    value = getattr(pair, "disappeared", None)
    rows = box_rows(pair.extra.get("disappeared") if value is None else np.asarray(
        value, np.float64).tolist())
    return np.asarray(rows or [], np.float64).reshape(-1, 4)


def pair_pictures(task: TaskSpec, pair: Pair, results: Mapping[str, ChangeResult],
                  small_query: NDArray[np.uint8], small_reference: NDArray[np.uint8]
                  ) -> dict[str, bytes]:
    """The encoded pictures of a pair by file name: one overlay per method (its change objects
    where it made them), the ground truth (its boxes over the query, disappeared ones over the
    reference), the panel, drawn on the two images' thumbnails
    (:mod:`objchange.components.thumbnail`: drawing at full size and shrinking cost most of a
    warm run's time)."""
    overlays = {method: overlay_picture(result, small_query, changes=result.changes)
                for method, result in results.items()}
    pictures = {f"{method}.jpg": _jpeg(overlay) for method, overlay in overlays.items()}
    first = results[task.methods[0]]
    truth = truth_grid(pair, first.loc.shape, min_fraction=task.min_fraction)
    pictures["truth.jpg"] = _jpeg(truth_picture(
        small_query, truth, pair.changes, first.image_size, reference=small_reference,
        disappeared=disappeared_boxes(pair), reference_size=first.reference_size))
    panel = panel_picture(small_reference, small_query, overlays[task.methods[0]],
                          changes=first.changes, reference_size=first.reference_size)
    # Three thumbnails side by side (1,472 px): written as they are, not shrunk.
    pictures["panel.jpg"] = _jpeg(panel)
    return pictures


def result_info(result: ChangeResult) -> dict[str, Any]:
    """What a pair's info file keeps of a result: its ``info``, and its change objects and
    verdict under ``"changes"`` (:meth:`objchange.changes.Changes.to_json`) where it has them."""
    info = dict(result.info)
    if result.changes is not None:
        info["changes"] = result.changes.to_json()
    return info


def pair_outputs(task: TaskSpec, pair: Pair, reference: PreparedImage, query: PreparedImage, *,
                 components: ComponentSet, cache: ComponentCache, log: TimingLog) -> PairOutputs:
    """Every method's result for one pair and its pictures; stages (:mod:`objchange.core.timings`):
    ``loc`` summed over the methods, each image prepared and each component read once (``log``:
    an open timing log of ``cache`` that has seen the pair's components given so far),
    ``write`` the pictures' drawing."""
    results = {method: ChangeDetector(method, options=task.options, cache=cache)
               .detect(reference, query) for method in task.methods}
    stages = log.stages(query=query.key, start={
        "prepare": query.seconds, "reference": reference.seconds,
        "loc": sum(r.timings["loc"] for r in results.values())})
    start = time.perf_counter()
    pictures: dict[str, bytes] = {}
    if task.pictures:
        thumbnail = components["thumbnail"]
        pictures = pair_pictures(task, pair, results, cache.get(query, thumbnail, persist=False),
                                 cache.get(reference, thumbnail, persist=False))
    stages["write"] = time.perf_counter() - start
    return PairOutputs(pair, {m: r.loc for m, r in results.items()},
                       {m: _pixel_map(r) for m, r in results.items()},
                       {m: result_info(r) for m, r in results.items()}, pictures, stages,
                       changes={m: r.changes.to_json() for m, r in results.items()
                                if r.changes is not None})


def _pixel_map(result: ChangeResult) -> NDArray[np.float16]:
    if result.loc_pixels is None:
        raise ValueError(f"method {result.method!r}: expected a result with a pixel-level map")
    return result.loc_pixels.astype(np.float16)


def distinct_images(pairs: Sequence[Pair]) -> list[str]:
    """Distinct image locations of ``pairs`` (as strings), references first, in manifest
    order."""
    seen = dict.fromkeys([str(p.reference) for p in pairs] + [str(p.query) for p in pairs])
    return list(seen)


def image_batches(paths: Sequence[str], size: int) -> list[tuple[str, ...]]:
    """``paths`` in consecutive batches of ``size`` (the last may be shorter)."""
    return [tuple(paths[k:k + size]) for k in range(0, len(paths), size)]
