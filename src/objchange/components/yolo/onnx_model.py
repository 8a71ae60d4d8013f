"""Supervised proposals from an ultralytics YOLO ONNX export (YOLOv5 / v8 / v11) through OpenCV DNN.

The file is what ``yolo export model=yolov8n.pt format=onnx`` writes: one input ``[1, 3, H, W]``
(RGB / 255, letterboxed) and a first output ``[1, 4 + K, N]`` (v8 / v11: ``cx, cy, w, h``, then K
class scores) or ``[1, N, 5 + K]`` (v5: then objectness, then K class probabilities). Class names
come from the file's ``names`` metadata or are given; the input size is the model's static one,
else its ``imgsz`` metadata, else 640 x 640. The image is letterboxed as ultralytics does, and
boxes are mapped back exactly, clipped, filtered by ``confidence`` and per-class NMS
(``nms_iou``): float xyxy image pixels (half-open), best score first, source "supervised".
"""

from __future__ import annotations

import ast
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from objchange.components.yolo.detector import YoloDetector
from objchange.components.yolo.names import read_names
from objchange.components.yolo.options import (
    DEFAULT_CONFIDENCE,
    DEFAULT_INPUT_LONG_SIDE,
    DEFAULT_NMS_IOU,
    YoloBackend,
    YoloPrecision,
)
from objchange.core.boxes import Boxes, batched_nms
from objchange.core.errors import InputError, InputFileMissing, ModelError
from objchange.core.image import ImageInput, read_image

ONNX_ENV = "OBJCHANGE_YOLO_ONNX"
DEFAULT_INPUT_SIZE = (640, 640)
LETTERBOX_FILL = 114
Layout = Literal["v8", "v5"]


@dataclass(frozen=True)
class Letterbox:
    """Where an image sits in the network input.

    Attributes:
        image_size: (W, H) of the image.
        input_size: (W, H) of the network input.
        resized: (W, H) the image is resized to.
        left, top: its offset in the network input, in pixels.
    """

    image_size: tuple[int, int]
    input_size: tuple[int, int]
    resized: tuple[int, int]
    left: int
    top: int


def letterbox_geometry(image_size: tuple[int, int], input_size: tuple[int, int]) -> Letterbox:
    """Ultralytics' letterbox (``LetterBox(auto=False, center=True)``): scale ``min(Wi / W,
    Hi / H)``, resized sides rounded, padding split around the centre (``round(pad / 2 - 0.1)``
    before)."""
    (w, h), (wi, hi) = image_size, input_size
    r = min(wi / w, hi / h)
    rw, rh = round(w * r), round(h * r)
    return Letterbox(image_size, input_size, (rw, rh), round((wi - rw) / 2 - 0.1),
                     round((hi - rh) / 2 - 0.1))


def letterbox(rgb: NDArray[np.uint8], geometry: Letterbox) -> NDArray[np.uint8]:
    """The (Hi, Wi, 3) uint8 network input of an (H, W, 3) image (bilinear resize, gray 114)."""
    import cv2

    resized = rgb if geometry.resized == geometry.image_size else cv2.resize(
        rgb, geometry.resized, interpolation=cv2.INTER_LINEAR)
    out = np.full((geometry.input_size[1], geometry.input_size[0], 3), LETTERBOX_FILL, np.uint8)
    rw, rh = geometry.resized
    out[geometry.top:geometry.top + rh, geometry.left:geometry.left + rw] = resized
    return out


def unletterbox(xyxy: NDArray[np.floating[Any]], geometry: Letterbox) -> NDArray[np.float64]:
    """(N, 4) xyxy in network-input pixels -> the image's pixels (not clipped)."""
    sx = geometry.image_size[0] / geometry.resized[0]
    sy = geometry.image_size[1] / geometry.resized[1]
    offset = np.array([geometry.left, geometry.top, geometry.left, geometry.top], np.float64)
    mapped: NDArray[np.float64] = (np.asarray(xyxy, np.float64) - offset) * np.array(
        [sx, sy, sx, sy])
    return mapped


def parse_names(text: str, *, name: str = "names") -> tuple[str, ...]:
    """Class names from ultralytics' ``names`` metadata: a dict ``{0: 'a', 1: 'b'}`` (keys
    0 .. K-1) or a list, as Python literal text."""
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError) as exc:
        raise ValueError(f"{name}: expected a Python dict {{0: 'name', ...}} or list, got "
                         f"{text[:80]!r}") from exc
    if isinstance(value, dict) and sorted(value) == list(range(len(value))):
        return tuple(str(value[i]) for i in range(len(value)))
    if isinstance(value, list | tuple) and value:
        return tuple(str(v) for v in value)
    raise ValueError(f"{name}: expected a dict with keys 0 .. K-1 or a non-empty list, got "
                     f"{text[:80]!r}")


@dataclass(frozen=True)
class OnnxModelInfo:
    """What an ONNX file says about itself: class names and (W, H) network input, where
    known, and the name of its first output."""

    names: tuple[str, ...] | None
    input_size: tuple[int, int] | None
    output: str


def read_model_info(path: Path) -> OnnxModelInfo:
    """Names (metadata ``names``) and input size (a static input shape, else metadata
    ``imgsz`` as ``[H, W]``) of an ONNX file."""
    import onnx

    try:
        model = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # onnx raises DecodeError and friends without a common base
        raise ModelError(f"expected an ONNX file, got {path} ({exc})",
                         parameter="onnx") from exc
    meta = {p.key: p.value for p in model.metadata_props}
    names = parse_names(meta["names"], name=f"{path} metadata names") if "names" in meta else None
    size: tuple[int, int] | None = None
    if model.graph.input:
        dims = model.graph.input[0].type.tensor_type.shape.dim
        if len(dims) == 4 and all(d.HasField("dim_value") for d in dims[2:]):
            size = (int(dims[3].dim_value), int(dims[2].dim_value))
    if size is None and "imgsz" in meta:
        imgsz = ast.literal_eval(meta["imgsz"])
        size = (int(imgsz[1]), int(imgsz[0]))
    if not model.graph.output:
        raise ModelError(f"expected an ONNX model with an output, got {path}", parameter="onnx")
    return OnnxModelInfo(names, size, model.graph.output[0].name)


def output_layout(shape: Sequence[int], k: int) -> Layout:
    """"v8" for ``[1, 4 + K, N]``, "v5" for ``[1, N, 5 + K]`` (both fitting: the longer axis is
    the boxes'); ValueError naming the expected shapes otherwise."""
    if len(shape) == 3 and shape[0] == 1:
        v8, v5 = shape[1] == 4 + k, shape[2] == 5 + k
        if v8 and v5:
            return "v8" if shape[2] >= shape[1] else "v5"
        if v8 or v5:
            return "v8" if v8 else "v5"
    raise ModelError(f"expected an output of shape [1, {4 + k}, N] (YOLOv8 / v11) or "
                     f"[1, N, {5 + k}] (YOLOv5) for {k} classes, got {list(shape)}",
                     parameter="onnx")


def decode_output(
    output: NDArray[np.float32],
    *,
    geometry: Letterbox,
    class_names: Sequence[str],
    confidence: float,
    nms_iou: float,
) -> Boxes:
    """Boxes in image pixels from the first output of an ultralytics export (module docstring)."""
    k = len(class_names)
    layout = output_layout(output.shape, k)
    table = np.asarray(output[0], np.float32)
    if layout == "v8":
        table = table.T
        class_scores = table[:, 4:]
    else:
        class_scores = table[:, 5:] * table[:, 4:5]
    labels = np.argmax(class_scores, axis=1)
    scores = class_scores[np.arange(len(table)), labels]
    keep = (scores >= confidence) & (scores > 0)
    cxcywh, labels, scores = table[keep, :4].astype(np.float64), labels[keep], scores[keep]
    half = cxcywh[:, 2:] / 2
    xyxy = unletterbox(np.concatenate([cxcywh[:, :2] - half, cxcywh[:, :2] + half], axis=1),
                       geometry)
    w, h = geometry.image_size
    boxes = Boxes.create(xyxy, scores=scores, labels=labels, source="supervised",
                         class_names=class_names).clip(w, h)
    kept = batched_nms(boxes.xyxy, boxes.scores, boxes.labels, iou_threshold=nms_iou)
    return boxes[kept].sorted_by_score()


class YoloOnnxDetector:
    """A loaded ultralytics YOLO ONNX network; call it on an image to get supervised proposals
    (the same interface as :class:`objchange.components.yolo.detector.YoloDetector`).

    Args:
        model: the ``.onnx`` file.
        names: class names (a sequence or a file, one per line); default the file's metadata.
        input_size: (W, H) network input; default the file's (static shape or ``imgsz``), else
            640 x 640.
        confidence: minimum box score kept, in [0, 1].
        nms_iou: per-class NMS IoU threshold, in [0, 1].
    """

    def __init__(
        self,
        model: str | Path,
        *,
        names: Sequence[str] | str | Path | None = None,
        input_size: tuple[int, int] | None = None,
        confidence: float = DEFAULT_CONFIDENCE,
        nms_iou: float = DEFAULT_NMS_IOU,
    ) -> None:
        import cv2

        self.path = Path(model).expanduser()
        if not self.path.is_file():
            raise InputFileMissing("onnx", f"no such ONNX file: {self.path}")
        for label, v in (("confidence", confidence), ("nms_iou", nms_iou)):
            if not 0.0 <= v <= 1.0:
                raise InputError(label, f"expected a value in [0, 1], got {v!r}")
        info = read_model_info(self.path)
        if names is None:
            if info.names is None:
                raise InputError("names", f"{self.path} has no 'names' metadata; give a "
                                 f"class-names file (one per line)")
            self.class_names: tuple[str, ...] = info.names
        elif isinstance(names, str | Path):
            self.class_names = read_names(names)
        else:
            self.class_names = tuple(str(n) for n in names)
        size = input_size or info.input_size or DEFAULT_INPUT_SIZE
        self.input_size = (int(size[0]), int(size[1]))
        self.confidence = float(confidence)
        self.nms_iou = float(nms_iou)
        self.output_name = info.output
        try:
            self.net: Any = cv2.dnn.readNetFromONNX(str(self.path))
            probe = self._forward(np.zeros((*self.input_size[::-1], 3), np.uint8))
        except cv2.error as exc:
            raise ModelError(f"OpenCV cannot run {self.path} ({exc})", parameter="onnx") from exc
        self.layout = output_layout(probe.shape, len(self.class_names))

    def fingerprint_options(self) -> dict[str, Any]:
        """Everything that determines this detector's boxes (for the store's fingerprints)."""
        from objchange.io.weights import sha256_of

        return {"onnx": sha256_of(self.path), "names": list(self.class_names),
                "input": list(self.input_size), "confidence": self.confidence,
                "nms": self.nms_iou}

    def _forward(self, net_input: NDArray[np.uint8]) -> NDArray[np.float32]:
        import cv2

        self.net.setInput(cv2.dnn.blobFromImage(net_input, scalefactor=1 / 255.0))
        return np.asarray(self.net.forward(self.output_name), np.float32)

    def raw_output(self, rgb: NDArray[np.uint8]) -> tuple[NDArray[np.float32], Letterbox]:
        """The network's first output for an (H, W, 3) RGB uint8 image, and its letterbox."""
        geometry = letterbox_geometry((int(rgb.shape[1]), int(rgb.shape[0])), self.input_size)
        return self._forward(letterbox(rgb, geometry)), geometry

    def __call__(self, image: ImageInput) -> Boxes:
        """Proposals for one image (path or array; gray, RGBA and 16-bit are converted), in its
        pixels."""
        output, geometry = self.raw_output(read_image(image))
        return decode_output(output, geometry=geometry, class_names=self.class_names,
                             confidence=self.confidence, nms_iou=self.nms_iou)

    def detect_many(self, images: Sequence[ImageInput]) -> list[Boxes]:
        """Proposals for many images, in order (one forward pass each)."""
        return [self(image) for image in images]


def yolo_detector(
    *,
    cfg: str | Path | None = None,
    weights: str | Path | None = None,
    onnx: str | Path | None = None,
    names: Sequence[str] | str | Path | None = None,
    input_long_side: int = DEFAULT_INPUT_LONG_SIDE,
    confidence: float = DEFAULT_CONFIDENCE,
    nms_iou: float = DEFAULT_NMS_IOU,
    backend: YoloBackend = "auto",
    device: Literal["auto", "cpu", "cuda"] = "auto",
    precision: YoloPrecision = "auto",
    environ: Mapping[str, str] | None = None,
) -> YoloDetector | YoloOnnxDetector:
    """The supervised detector the options choose, in this order: ``onnx``; darknet ``cfg`` +
    ``weights``; ``$OBJCHANGE_YOLO_ONNX``; darknet from ``$OBJCHANGE_YOLO_CFG`` /
    ``$OBJCHANGE_YOLO_WEIGHTS`` or the packaged YOLOv3-tiny. ``input_long_side``, ``backend``,
    ``device`` and ``precision`` are the darknet network's (an ONNX file has its own input size
    and runs through OpenCV DNN on the CPU)."""
    darknet = cfg is not None or weights is not None
    if onnx is not None and str(onnx) != "" and darknet:
        raise InputError("onnx", f"expected an ONNX file or a darknet cfg/weights pair, not "
                         f"both, got {str(onnx)!r} and {cfg!r} / {weights!r}")
    env = os.environ if environ is None else environ
    chosen = onnx if onnx is not None and str(onnx) != "" else (
        None if darknet else env.get(ONNX_ENV) or None)
    if chosen is not None:
        return YoloOnnxDetector(chosen, names=names, confidence=confidence, nms_iou=nms_iou)
    return YoloDetector(cfg=cfg, weights=weights, names=names, input_long_side=input_long_side,
                        confidence=confidence, nms_iou=nms_iou, backend=backend, device=device,
                        precision=precision)
