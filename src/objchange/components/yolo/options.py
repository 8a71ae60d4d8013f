"""The ``yolo`` component's options (:class:`YoloOptions`) and the detectors' defaults."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal, get_args

from objchange.components.options import check, check_choice, check_path, is_number, option

#: Longer side of a darknet network's input (a multiple of 32), aspect ratio kept.
DEFAULT_INPUT_LONG_SIDE = 1216
DEFAULT_CONFIDENCE = 0.25
#: The ``yolo`` component keeps boxes down to this score (or ``confidence`` where lower) as
#: change-object candidates; the proposals are those at ``confidence`` or above.
CANDIDATE_CONFIDENCE = 0.05
DEFAULT_NMS_IOU = 0.45
YoloBackend = Literal["auto", "opencv", "torch"]
YOLO_BACKENDS: tuple[YoloBackend, ...] = get_args(YoloBackend)
YoloPrecision = Literal["auto", "fp32", "bf16", "fp16"]
YOLO_PRECISIONS: tuple[YoloPrecision, ...] = get_args(YoloPrecision)


@dataclass(frozen=True)
class YoloOptions:
    """The supervised detector's files and thresholds (library parameters ``yolo_<field>``).

    Raises InputError naming the parameter when a value is out of its domain.
    """

    prefix: ClassVar[str] = "yolo_"

    cfg: Path | None = option(None, "darknet cfg (e.g. YOLOv2)")
    weights: Path | None = option(None, "darknet weights")
    onnx: Path | None = option(
        None, "an ultralytics YOLOv5/v8/v11 ONNX export instead of darknet YOLO "
        "(default $OBJCHANGE_YOLO_ONNX)")
    names: Path | None = option(
        None, "class-names file, one per line (default: COCO / the ONNX metadata)")
    confidence: float = option(
        DEFAULT_CONFIDENCE, f"minimum class score of a supervised proposal (change objects "
        f"also weigh boxes down to {CANDIDATE_CONFIDENCE:g})")
    nms: float = option(DEFAULT_NMS_IOU, "per-class NMS IoU threshold")
    backend: YoloBackend = option(
        "auto", "YOLO through OpenCV DNN or our PyTorch port (auto: the port; the same boxes "
        "in fp32)")
    precision: YoloPrecision = option(
        "auto", "the torch backend's precision (auto: fp16 on CUDA, fp32 on the CPU; bf16 is "
        "3x faster on an AMX CPU but moves mAP; fp16 on CUDA only)")

    def __post_init__(self) -> None:
        for name in ("cfg", "weights", "onnx", "names"):
            check_path(self, name)
        check(self, "confidence", is_number(self.confidence) and 0 <= self.confidence <= 1,
              "a score in [0, 1]")
        check(self, "nms", is_number(self.nms) and 0 <= self.nms <= 1, "an IoU in [0, 1]")
        check_choice(self, "backend", YOLO_BACKENDS)
        check_choice(self, "precision", YOLO_PRECISIONS)
