"""Per-image analysis: the proposals, LCF maps and keypoints of one image, computed once.

Every component of an image (LCF map, YOLO boxes, BING boxes, dense keypoints of one kind) is
keyed by the image's content (a hash of its decoded RGB pixels) and the fingerprint of the models
and options that make it. :class:`Analyzer` looks each one up in memory, then in the optional
:class:`objchange.io.store.ReferenceStore`, and computes (and stores) it only when both miss.
Everything here is in working-image pixels (:func:`objchange.core.resize.working_size`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from objchange.components.keypoints import (
    DEFAULT_PATCH_SIZE,
    DEFAULT_STEP,
    KeypointMethod,
    Keypoints,
    dense_keypoints,
)
from objchange.core.boxes import Boxes
from objchange.core.image import ImageInput, read_image
from objchange.core.integral import FeatureMap
from objchange.core.resize import DEFAULT_LONG_SIDE, resize_rgb, working_size
from objchange.io.store import ReferenceStore, array_hash, fingerprint
from objchange.io.weights import sha256_of

#: The smallest input side we accept: one 32-pixel LOC cell.
MIN_SIDE = 32

Component = Literal["lcf", "yolo", "bing", "sift", "opponentsift", "huesift"]
COMPONENTS: tuple[Component, ...] = get_args(Component)


@dataclass(frozen=True, eq=False)
class PreparedImage:
    """An input image decoded and resized to the working size.

    Attributes:
        rgb: (H, W, 3) uint8, the image as given.
        working: (h, w, 3) uint8, resized to ``working_size``.
        key: content hash of ``rgb``.
    """

    rgb: NDArray[np.uint8]
    working: NDArray[np.uint8]
    key: str

    @property
    def image_size(self) -> tuple[int, int]:
        return int(self.rgb.shape[1]), int(self.rgb.shape[0])

    @property
    def working_size(self) -> tuple[int, int]:
        return int(self.working.shape[1]), int(self.working.shape[0])


def prepare_image(
    image: ImageInput, *, long_side: int = DEFAULT_LONG_SIDE, name: str = "image"
) -> PreparedImage:
    """Decode (path or array; gray / RGBA / 16-bit handled) and resize to the working size.

    Images smaller than 32 x 32 px are a ValueError: they do not hold one LOC cell.
    """
    rgb = read_image(image, name=name)
    h, w = rgb.shape[:2]
    if w < MIN_SIDE or h < MIN_SIDE:
        raise ValueError(
            f"{name}: expected an image of at least {MIN_SIDE} x {MIN_SIDE} px, got {w} x {h}"
        )
    size = working_size(w, h, long_side=long_side)
    return PreparedImage(rgb, resize_rgb(rgb, size), array_hash(rgb))


@dataclass(frozen=True)
class AnalysisConfig:
    """Models and options of every component (the paper's choices are the defaults).

    LCF: ``backbone``, ``layer`` (None: pool5 / the backbone's default), ``lcf_weights``,
    ``device``, ``precision``. YOLO: ``yolo_cfg``, ``yolo_weights`` (None: packaged
    YOLOv3-tiny), ``yolo_confidence``, ``yolo_nms``. BING: ``bing_model`` (None: the packaged
    model), ``bing_color``, ``bing_top`` (proposals kept, best first; the paper's 2,500).
    Keypoints: ``keypoint_step``, ``keypoint_patch``. ``long_side``: the working size.
    """

    long_side: int = DEFAULT_LONG_SIDE
    backbone: Literal["vgg16", "efficientnet-lite0"] = "vgg16"
    layer: str | None = None
    lcf_weights: Path | None = None
    device: Literal["auto", "cpu", "cuda"] = "auto"
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    yolo_cfg: Path | None = None
    yolo_weights: Path | None = None
    yolo_confidence: float = 0.25
    yolo_nms: float = 0.45
    bing_model: Path | None = None
    bing_color: Literal["maxbgr", "hsv", "i", "all"] = "maxbgr"
    bing_top: int = 2500
    keypoint_step: float = DEFAULT_STEP
    keypoint_patch: float = DEFAULT_PATCH_SIZE


def _boxes_arrays(boxes: Boxes) -> dict[str, NDArray[Any]]:
    return {"xyxy": boxes.xyxy, "scores": boxes.scores, "labels": boxes.labels,
            "sources": boxes.sources, "class_names": np.array(boxes.class_names, dtype=str)}


def _boxes_from(arrays: dict[str, NDArray[Any]]) -> Boxes:
    return Boxes(arrays["xyxy"].astype(np.float32), arrays["scores"].astype(np.float32),
                 arrays["labels"].astype(np.int64), arrays["sources"].astype(np.int8),
                 tuple(str(s) for s in arrays["class_names"]))


@dataclass
class Analyzer:
    """Computes (or fetches) the components of prepared images; models load on first use."""

    config: AnalysisConfig = field(default_factory=AnalysisConfig)
    store: ReferenceStore | None = None
    _models: dict[str, Any] = field(default_factory=dict, repr=False)
    _memory: dict[tuple[str, str], Any] = field(default_factory=dict, repr=False)
    _fingerprints: dict[str, str] = field(default_factory=dict, repr=False)

    # Models ------------------------------------------------------------------------------
    def _model(self, name: str) -> Any:
        if name not in self._models:
            c = self.config
            if name == "lcf":
                from objchange.components.lcf import LCFExtractor

                self._models[name] = LCFExtractor(
                    backbone=c.backbone, layer=c.layer, weights=c.lcf_weights,
                    device=c.device, precision=c.precision, long_side=c.long_side)
            elif name == "yolo":
                from objchange.components.yolo import YoloDetector

                self._models[name] = YoloDetector(
                    cfg=c.yolo_cfg, weights=c.yolo_weights, confidence=c.yolo_confidence,
                    nms_iou=c.yolo_nms)
            else:
                from objchange.components.bing.detect import load_bing

                self._models[name] = load_bing(c.bing_model, color=c.bing_color)
        return self._models[name]

    def fingerprint(self, component: Component) -> str:
        """The fingerprint of everything that determines ``component``'s values."""
        if component not in self._fingerprints:
            c = self.config
            opts: dict[str, Any] = {"component": component, "long_side": c.long_side,
                                    "version": 2}
            if component == "lcf":
                lcf = self._model("lcf")
                opts |= {"backbone": c.backbone, "layer": lcf.layer,
                         "weights": sha256_of(lcf.weights.path), "precision": lcf.precision}
            elif component == "yolo":
                yolo = self._model("yolo")
                opts |= {"cfg": sha256_of(yolo.cfg.path), "weights": sha256_of(yolo.weights.path),
                         "names": list(yolo.class_names), "input": yolo.input_long_side,
                         "confidence": yolo.confidence, "nms": yolo.nms_iou}
            elif component == "bing":
                bing = self._model("bing")
                opts |= {"models": [[m.color, array_hash(m.filter), array_hash(m.size_indices),
                                     array_hash(m.calibration)] for m in bing.models],
                         "per_size": bing.per_size, "top": c.bing_top}
            else:
                opts |= {"step": c.keypoint_step, "patch": c.keypoint_patch}
            self._fingerprints[component] = fingerprint(opts)
        return self._fingerprints[component]

    def _cached(self, image: PreparedImage, component: Component,
                compute: Callable[[], dict[str, NDArray[Any]]]) -> dict[str, NDArray[Any]]:
        key = (image.key, self.fingerprint(component))
        if key in self._memory:
            return self._memory[key]  # type: ignore[no-any-return]
        arrays = self.store.get(*key) if self.store is not None else None
        if arrays is None:
            arrays = compute()
            if self.store is not None:
                self.store.put(*key, arrays)
        self._memory[key] = arrays
        return arrays

    # Components --------------------------------------------------------------------------
    def lcf(self, image: PreparedImage) -> FeatureMap:
        """The L2-normalised LCF map of the working image."""
        def compute() -> dict[str, NDArray[Any]]:
            maps = self._model("lcf").run_batch(image.working[None])
            return {"data": maps[0], "stride": np.array(self._model("lcf").stride)}

        arrays = self._cached(image, "lcf", compute)
        return FeatureMap(arrays["data"].astype(np.float32), float(arrays["stride"]))

    def yolo(self, image: PreparedImage) -> Boxes:
        """YOLO boxes (source supervised) in working-image pixels, best first."""
        def compute() -> dict[str, NDArray[Any]]:
            # YOLO sees the larger of the original and the working image (its input keeps the
            # aspect ratio and is never enlarged, so more pixels find smaller objects).
            if image.rgb.shape[1] > image.working.shape[1]:
                sx = image.working_size[0] / image.image_size[0]
                sy = image.working_size[1] / image.image_size[1]
                boxes = self._model("yolo")(image.rgb).scaled(sx, sy)
            else:
                boxes = self._model("yolo")(image.working)
            return _boxes_arrays(boxes[boxes.areas > 0])

        return _boxes_from(self._cached(image, "yolo", compute))

    def bing(self, image: PreparedImage) -> Boxes:
        """The ``bing_top`` best BING boxes (source unsupervised) on the working image."""
        top = self.config.bing_top
        return _boxes_from(self._cached(
            image, "bing",
            lambda: _boxes_arrays(self._model("bing")(image.working)[:top])))

    def keypoints(self, image: PreparedImage, method: KeypointMethod) -> Keypoints:
        """Dense keypoints with ``method`` descriptors on the working image."""
        c = self.config

        def compute() -> dict[str, NDArray[Any]]:
            kp = dense_keypoints(image.working, method=method, step=c.keypoint_step,
                                 patch_size=c.keypoint_patch)
            return {"points": kp.points, "descriptors": kp.descriptors,
                    "patch_size": np.array(kp.patch_size)}

        arrays = self._cached(image, method, compute)
        return Keypoints(arrays["points"].astype(np.float32),
                         arrays["descriptors"].astype(np.float32),
                         float(arrays["patch_size"]), method)

    def component(self, image: PreparedImage, comp: Component) -> FeatureMap | Boxes | Keypoints:
        """One component of ``image`` (from memory, the store, or computed)."""
        if comp == "lcf":
            return self.lcf(image)
        if comp == "yolo":
            return self.yolo(image)
        if comp == "bing":
            return self.bing(image)
        return self.keypoints(image, comp)

    def analyse(self, image: PreparedImage, components: tuple[Component, ...]) -> None:
        """Make sure every one of ``components`` of ``image`` is computed (and stored); those
        already in memory or in the store are not loaded."""
        for comp in components:
            key = (image.key, self.fingerprint(comp))
            if key not in self._memory and (self.store is None or key not in self.store):
                self.component(image, comp)

    def forget(self, image: PreparedImage) -> None:
        """Drop ``image``'s components from memory (they stay in the store)."""
        for key in [k for k in self._memory if k[0] == image.key]:
            del self._memory[key]
