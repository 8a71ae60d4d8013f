"""Class names of YOLO networks: the 80 COCO names in darknet's order (``coco.names``: label k of a
COCO-trained YOLO is ``COCO_CLASSES[k]``) and the reader of a ``.names`` file."""

from __future__ import annotations

from pathlib import Path

COCO_CLASSES: tuple[str, ...] = (
    "person", "bicycle", "car", "motorbike", "aeroplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella",
    "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite",
    "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle",
    "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange",
    "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "sofa", "pottedplant",
    "bed", "diningtable", "toilet", "tvmonitor", "laptop", "mouse", "remote", "keyboard",
    "cell phone", "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase",
    "scissors", "teddy bear", "hair drier", "toothbrush",
)


def read_names(names: str | Path) -> tuple[str, ...]:
    """Class names from a darknet ``.names`` file (one per line, blank lines ignored)."""
    path = Path(names)
    if not path.is_file():
        raise FileNotFoundError(f"names: no such class-names file: {path}")
    return tuple(s.strip() for s in path.read_text(encoding="utf-8").splitlines() if s.strip())
