"""Supervised proposals: darknet YOLO (v2 / v3 / v3-tiny / v4 cfg + weights) through OpenCV DNN
or our PyTorch port of the same network (:mod:`objchange.components.yolo.darknet`).

The default network is YOLOv3-tiny trained on COCO (:mod:`objchange.io.weights`; ``cfg`` /
``weights`` or ``$OBJCHANGE_YOLO_CFG`` / ``$OBJCHANGE_YOLO_WEIGHTS`` select another). The image is
resized (no letterbox, aspect kept, sides multiples of 32) to the longer side
``input_long_side`` (default 1216; never enlarged beyond its own size), or to ``input_size``.
Each output row gives a box labelled with its best class and scored by that class's score
(multiplied by the objectness); rows below ``confidence`` are dropped, then per-class NMS
(``nms_iou``). Boxes: float xyxy in the input image's pixels, clipped, best score first, source
"supervised". Backends: "opencv" (CPU only), "torch" (the port: batched, CPU fp32 / bf16 or CUDA
fp16 / fp32; in fp32 OpenCV's boxes) or "auto" (:func:`auto_backend`).
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from objchange.components.yolo.names import COCO_CLASSES, read_names
from objchange.components.yolo.options import (
    DEFAULT_CONFIDENCE,
    DEFAULT_INPUT_LONG_SIDE,
    DEFAULT_NMS_IOU,
    YOLO_BACKENDS,
    YOLO_PRECISIONS,
    YoloBackend,
    YoloPrecision,
)
from objchange.core.boxes import Boxes, batched_nms, from_darknet_cxcywh
from objchange.core.image import ImageInput, read_image
from objchange.core.resize import DEFAULT_MULTIPLE, working_size

if TYPE_CHECKING:
    from objchange.components.yolo.darknet import DarknetRunner

OUTPUT_SECTIONS = ("yolo", "region")
#: Images per forward pass of the torch backend on CUDA by default.
CUDA_BATCH = 16


def _sections(text: str) -> list[tuple[str, str]]:
    """(section name, stripped line without comment) for every line of a darknet cfg."""
    out, section = [], ""
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if line.startswith("["):
            section = line.strip("[] ").lower()
        out.append((section, line))
    return out


def darknet_classes(cfg_text: str, *, name: str = "cfg") -> int:
    """The ``classes=`` of the last [yolo] / [region] section of a darknet cfg's text."""
    classes: int | None = None
    for section, line in _sections(cfg_text):
        if section in OUTPUT_SECTIONS and (m := re.fullmatch(r"classes\s*=\s*(\d+)", line)):
            classes = int(m.group(1))
    if classes is None:
        raise ValueError(f"{name}: expected a [yolo] or [region] section with classes=, "
                         f"found none")
    return classes


def with_output_threshold(cfg_text: str, thresh: float) -> str:
    """The cfg with ``thresh=`` set in every [yolo] / [region] section.

    OpenCV zeroes class scores at or below that value (0.2 when the cfg has none), so it must not
    exceed the confidence threshold for low thresholds to have an effect.
    """
    lines: list[str] = []
    for (section, line), raw in zip(_sections(cfg_text), cfg_text.splitlines(), strict=True):
        if section in OUTPUT_SECTIONS and re.fullmatch(r"thresh\s*=.*", line):
            continue
        lines.append(raw)
        if line.startswith("[") and section in OUTPUT_SECTIONS:
            lines.append(f"thresh={thresh!r}")
    return "\n".join(lines) + "\n"


def decode_outputs(
    outputs: Sequence[NDArray[np.float32]],
    *,
    image_size: tuple[int, int],
    confidence: float,
    nms_iou: float,
    class_names: Sequence[str],
) -> Boxes:
    """Boxes from OpenCV darknet output arrays (each (R, 5 + K) rows ``[cx, cy, w, h, obj,
    scores...]``, fractions of the network input) for an image of ``image_size`` = (W, H)."""
    k = len(class_names)
    rows = [np.asarray(o, np.float32).reshape(-1, np.asarray(o).shape[-1]) for o in outputs]
    for r in rows:
        if r.shape[1] != 5 + k:
            raise ValueError(f"outputs: expected rows of 5 + {k} values (the cfg's classes), "
                             f"got {r.shape[1]}")
    table = np.concatenate(rows) if rows else np.zeros((0, 5 + k), np.float32)
    scores_all = table[:, 5:]
    labels = np.argmax(scores_all, axis=1) if k else np.zeros(len(table), np.intp)
    scores = scores_all[np.arange(len(table)), labels] if k else np.zeros(0, np.float32)
    keep = (scores >= confidence) & (scores > 0)
    table, labels, scores = table[keep], labels[keep], scores[keep]
    w, h = image_size
    xyxy = from_darknet_cxcywh(table[:, :4], width=w, height=h)
    boxes = Boxes.create(xyxy, scores=scores, labels=labels, source="supervised",
                         class_names=class_names).clip(w, h)
    kept = batched_nms(boxes.xyxy, boxes.scores, boxes.labels, iou_threshold=nms_iou)
    return boxes[kept].sorted_by_score()


def auto_backend(device: str, precision: str) -> Literal["opencv", "torch"]:
    """The backend "auto" picks: torch on CUDA, for a bf16 / fp16 ``precision`` (only torch runs
    them) and on CPUs with AMX or whose flags cannot be read; OpenCV DNN on other CPUs (the
    faster one there, with the same boxes)."""
    from objchange.components.hardware import cpu_flags

    if device != "cpu" or precision in ("bf16", "fp16"):
        return "torch"
    flags = cpu_flags()
    return "torch" if flags is None or "amx_tile" in flags else "opencv"


class YoloDetector:
    """A darknet YOLO network; call it on an image to get supervised proposals.

    The options and the cfg are checked when it is made; the weights load on first use, so
    :meth:`fingerprint_options` needs neither OpenCV's network nor PyTorch.

    Args:
        cfg, weights: darknet files; default ``$OBJCHANGE_YOLO_CFG`` / ``$OBJCHANGE_YOLO_WEIGHTS``
            or the packaged YOLOv3-tiny. Give both or neither.
        names: class names (a sequence or a ``.names`` file); default the 80 COCO names, which a
            cfg with ``classes`` other than 80 cannot use.
        input_long_side: longer side of the network input (a multiple of 32), aspect ratio kept.
        input_size: an explicit (width, height) network input (multiples of 32) instead.
        confidence: minimum class score kept, in [0, 1].
        nms_iou: per-class NMS IoU threshold, in [0, 1].
        backend: "auto" (:func:`auto_backend`), "opencv" or "torch" (see the module docstring).
        device: the torch backend's device: "auto" (CUDA if available), "cpu" or "cuda".
        precision: the torch backend's precision: "auto" (fp16 on CUDA, fp32 on the CPU),
            "fp32", "bf16" (CPU or CUDA) or "fp16" (CUDA).
        batch_size: images per forward pass in :meth:`detect_many` (torch backend); default 1
            on the CPU (the fastest there), :data:`CUDA_BATCH` on CUDA.

    Raises:
        ValueError: a bad option or cfg, named in the message; the :mod:`objchange.io.weights`
            errors for a missing or corrupt model file.

    Example::

        boxes = YoloDetector()("street.jpg")   # Boxes, best score first
        boxes.xyxy, boxes.scores, boxes.labels
    """

    def __init__(
        self,
        *,
        cfg: str | Path | None = None,
        weights: str | Path | None = None,
        names: Sequence[str] | str | Path | None = None,
        input_long_side: int = DEFAULT_INPUT_LONG_SIDE,
        input_size: tuple[int, int] | None = None,
        confidence: float = DEFAULT_CONFIDENCE,
        nms_iou: float = DEFAULT_NMS_IOU,
        backend: YoloBackend = "auto",
        device: Literal["auto", "cpu", "cuda"] = "auto",
        precision: YoloPrecision = "auto",
        batch_size: int | None = None,
    ) -> None:
        from objchange.components.hardware import check_bf16_runs, resolve_device
        from objchange.io.weights import resolve

        if backend not in YOLO_BACKENDS:
            raise ValueError(f"backend: expected one of {list(YOLO_BACKENDS)}, got {backend!r}")
        if precision not in YOLO_PRECISIONS:
            raise ValueError(f"precision: expected one of {list(YOLO_PRECISIONS)}, "
                             f"got {precision!r}")
        if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
            raise ValueError(f"batch_size: expected a positive integer, got {batch_size!r}")
        self.device = resolve_device(device)
        self.backend: Literal["opencv", "torch"] = (
            auto_backend(self.device, precision) if backend == "auto" else backend)
        if self.backend == "opencv" and self.device != "cpu":
            raise ValueError(f"backend: opencv runs on the CPU only, got device {device!r}; use "
                             f"backend='torch'")
        self.precision: Literal["fp32", "bf16", "fp16"] = (
            precision if precision != "auto" else "fp16" if self.device == "cuda" else "fp32")
        if self.precision == "fp16" and self.device != "cuda":
            raise ValueError(f"precision: fp16 runs on CUDA only, got device {self.device!r}")
        if self.precision == "bf16" and self.backend == "torch":
            check_bf16_runs(self.device)
        self.batch_size = (int(batch_size) if batch_size is not None
                           else CUDA_BATCH if self.device == "cuda" else 1)
        if (cfg is None) != (weights is None):
            raise ValueError(f"cfg, weights: expected both or neither, got cfg={cfg!r}, "
                             f"weights={weights!r}")
        for name, v in (("confidence", confidence), ("nms_iou", nms_iou)):
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}: expected a value in [0, 1], got {v!r}")
        sides = [("input_long_side", input_long_side)]
        if input_size is not None:
            sides += [("input_size width", input_size[0]), ("input_size height", input_size[1])]
        for name, v in sides:
            if int(v) != v or v < DEFAULT_MULTIPLE or v % DEFAULT_MULTIPLE:
                raise ValueError(f"{name}: expected a positive multiple of {DEFAULT_MULTIPLE}, "
                                 f"got {v!r}")
        self.cfg = resolve("yolo", "cfg", path=cfg)
        self.weights = resolve("yolo", "weights", path=weights)
        cfg_text = self.cfg.path.read_text(encoding="utf-8", errors="replace")
        n_classes = darknet_classes(cfg_text, name=f"cfg {self.cfg.path}")
        if names is None:
            if n_classes != len(COCO_CLASSES):
                raise ValueError(f"names: the cfg {self.cfg.path} has {n_classes} classes, so "
                                 f"the 80 COCO names do not fit; give its class names")
            self.class_names: tuple[str, ...] = COCO_CLASSES
        elif isinstance(names, str | Path):
            self.class_names = read_names(names)
        else:
            self.class_names = tuple(str(n) for n in names)
        if len(self.class_names) != n_classes:
            raise ValueError(f"names: expected {n_classes} class names (the cfg's classes), "
                             f"got {len(self.class_names)}")
        self._cfg_text = with_output_threshold(cfg_text, float(confidence))
        self._net: Any = None
        self._output_names: list[str] = []
        self._runner: DarknetRunner | None = None
        self.input_long_side = int(input_long_side)
        self.input_size = None if input_size is None else (int(input_size[0]),
                                                           int(input_size[1]))
        self.confidence = float(confidence)
        self.nms_iou = float(nms_iou)

    def _load(self) -> None:
        """Load the network (OpenCV DNN or our PyTorch darknet) once."""
        if self._net is not None or self._runner is not None:
            return
        if self.backend == "opencv":
            import cv2

            try:
                with tempfile.TemporaryDirectory(prefix="objchange-yolo-") as tmp:
                    cfg_file = Path(tmp) / self.cfg.path.name
                    cfg_file.write_text(self._cfg_text, encoding="utf-8")
                    net = cv2.dnn.readNetFromDarknet(str(cfg_file), str(self.weights.path))
            except cv2.error as exc:
                raise ValueError(f"cfg, weights: OpenCV cannot load {self.cfg.path} with "
                                 f"{self.weights.path} as a darknet network ({exc})") from exc
            self._output_names = list(net.getUnconnectedOutLayersNames())
            self._net = net
        else:
            from objchange.components.yolo.darknet import DarknetRunner, load_darknet

            darknet = load_darknet(self.cfg.path, self.weights.path, cfg_text=self._cfg_text)
            self._runner = DarknetRunner(darknet, device=self.device, precision=self.precision)

    def fingerprint_options(self) -> dict[str, Any]:
        """Everything that determines this detector's boxes (for the store's fingerprints)."""
        from objchange.io.weights import sha256_of

        return {"cfg": sha256_of(self.cfg.path), "weights": sha256_of(self.weights.path),
                "names": list(self.class_names), "input": self.input_long_side,
                "confidence": self.confidence, "nms": self.nms_iou,
                "backend": "opencv" if self.backend == "opencv" else f"torch-{self.precision}"}

    def network_input_size(self, width: int, height: int) -> tuple[int, int]:
        """(width, height) of the network input for a ``width`` x ``height`` image: aspect kept,
        sides multiples of 32, the longer side ``input_long_side`` or the image's own longer side
        rounded to 32 where that is smaller (a small image is not enlarged)."""
        if self.input_size is not None:
            return self.input_size
        own = max(DEFAULT_MULTIPLE, round(max(width, height) / DEFAULT_MULTIPLE) * DEFAULT_MULTIPLE)
        return working_size(width, height, long_side=min(self.input_long_side, own))

    def raw_outputs(self, image: NDArray[np.uint8]) -> list[NDArray[np.float32]]:
        """The network's output arrays for an (H, W, 3) RGB uint8 image, each (R, 5 + K)."""
        return [rows[0] for rows in self.raw_outputs_many(image[None])]

    def raw_outputs_many(self, images: NDArray[np.uint8]) -> list[NDArray[np.float32]]:
        """The output arrays for (N, H, W, 3) RGB uint8 images of one size, each (N, R, 5 + K).

        Each image is resized (bilinear, as ``cv2.dnn.blobFromImage``) to the network input."""
        import cv2

        self._load()
        size = self.network_input_size(int(images.shape[2]), int(images.shape[1]))
        if self._runner is not None:
            resized = np.stack([cv2.resize(im, size, interpolation=cv2.INTER_LINEAR)
                                for im in images])
            return self._runner(resized)
        blob = cv2.dnn.blobFromImages(list(images), scalefactor=1 / 255.0, size=size,
                                      swapRB=False, crop=False)
        self._net.setInput(blob)
        outs = [np.asarray(o, np.float32) for o in self._net.forward(self._output_names)]
        return [o.reshape(len(images), -1, o.shape[-1]) for o in outs]

    def __call__(self, image: ImageInput) -> Boxes:
        """Proposals for one image (path or array; gray, RGBA and 16-bit are converted), in its
        pixels."""
        return self.detect_many([image])[0]

    def detect_many(self, images: Sequence[ImageInput]) -> list[Boxes]:
        """Proposals for many images, in order; images of one size share forward passes of up to
        ``batch_size`` (OpenCV: one image per pass)."""
        if isinstance(images, str | Path | np.ndarray):
            raise TypeError(f"images: expected a sequence of images, got {type(images).__name__}")
        rgbs = [read_image(im, name=f"images[{k}]") for k, im in enumerate(images)]
        step = self.batch_size if self.backend == "torch" else 1
        by_size: dict[tuple[int, ...], list[int]] = {}
        for k, rgb in enumerate(rgbs):
            by_size.setdefault(tuple(rgb.shape), []).append(k)
        out: list[Boxes | None] = [None] * len(rgbs)
        for idxs in by_size.values():
            for start in range(0, len(idxs), step):
                chunk = idxs[start:start + step]
                rows = self.raw_outputs_many(np.stack([rgbs[k] for k in chunk]))
                for b, k in enumerate(chunk):
                    h, w = rgbs[k].shape[:2]
                    out[k] = decode_outputs([r[b] for r in rows], image_size=(int(w), int(h)),
                                            confidence=self.confidence, nms_iou=self.nms_iou,
                                            class_names=self.class_names)
        return [b for b in out if b is not None]
