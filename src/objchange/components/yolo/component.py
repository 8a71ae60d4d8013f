"""The ``yolo`` component: supervised proposals of an image, for the object methods."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numpy.typing import NDArray

from objchange.components.base import register_component
from objchange.components.config import ComponentConfig
from objchange.components.yolo.detector import YoloDetector
from objchange.components.yolo.onnx_model import YoloOnnxDetector, yolo_detector
from objchange.components.yolo.options import CANDIDATE_CONFIDENCE, YoloOptions
from objchange.core.boxes import Boxes
from objchange.core.prepare import PreparedImage


@register_component("yolo")
class YoloComponent:
    """The ``yolo`` component: detector boxes in working-image pixels, best first, down to the
    candidate score :func:`candidate_confidence`; the supervised proposals are its
    :func:`confident` ones (the boxes at the ``confidence`` option or above, the same boxes a
    detector at that threshold returns: NMS keeps a box unless a better one overlaps it).

    YOLO sees the larger of the original and the working image (its input keeps the aspect ratio
    and is never enlarged, so more pixels find smaller objects); boxes without area are dropped.
    The network (:attr:`detector`, at the candidate score) loads on first use.
    """

    name = "yolo"
    stage = "yolo"

    def __init__(self, config: ComponentConfig) -> None:
        self.config = config
        self._detector: YoloDetector | YoloOnnxDetector | None = None

    @property
    def detector(self) -> YoloDetector | YoloOnnxDetector:
        """The darknet or ONNX network the config chooses
        (:func:`objchange.components.yolo.onnx_model.yolo_detector`)."""
        if self._detector is None:
            y = self.config.yolo
            self._detector = yolo_detector(
                cfg=y.cfg, weights=y.weights, onnx=y.onnx, names=y.names,
                confidence=candidate_confidence(y), nms_iou=y.nms, backend=y.backend,
                device=self.config.device, precision=y.precision)
        return self._detector

    def fingerprint(self) -> dict[str, Any]:
        return self.detector.fingerprint_options()

    def compute(self, image: PreparedImage) -> Boxes:
        return self.compute_many([image])[0]

    def compute_many(self, images: Sequence[PreparedImage]) -> list[Boxes]:
        seen = [im.rgb if im.rgb.shape[1] > im.working.shape[1] else im.working for im in images]
        out = []
        for image, boxes in zip(images, self.detector.detect_many(seen), strict=True):
            if image.rgb.shape[1] > image.working.shape[1]:
                boxes = boxes.scaled(image.working_size[0] / image.rgb.shape[1],
                                     image.working_size[1] / image.rgb.shape[0])
            out.append(boxes[boxes.areas > 0])
        return out

    def to_arrays(self, value: Boxes) -> dict[str, NDArray[Any]]:
        return value.to_arrays()

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> Boxes:
        return Boxes.from_arrays(arrays)


def candidate_confidence(options: YoloOptions) -> float:
    """The lowest score of the ``yolo`` component's boxes: :data:`CANDIDATE_CONFIDENCE`, or the
    ``confidence`` option where that is lower."""
    return min(options.confidence, CANDIDATE_CONFIDENCE)


def confident(boxes: Boxes, options: YoloOptions) -> Boxes:
    """The supervised proposals among the ``yolo`` component's ``boxes``: those scoring at
    least the ``confidence`` option, in their order."""
    return boxes[boxes.scores >= options.confidence]
