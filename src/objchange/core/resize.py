"""The working resolution: every image is resized to it before proposals and features."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

DEFAULT_LONG_SIDE = 1024
DEFAULT_MULTIPLE = 32
#: The largest working long side: four times the paper's 1024. Every component runs on the
#: working image, VGG16's first two convolutions each hold 64 float32 channels of it (a square
#: 4096 image: 4 GiB each; 8192: 16 GiB each, more than a workstation has), and an image is
#: enlarged to it whatever its own size.
MAX_LONG_SIDE = 4096


def working_size(
    width: int, height: int, *, long_side: int = DEFAULT_LONG_SIDE,
    multiple: int = DEFAULT_MULTIPLE,
) -> tuple[int, int]:
    """(width, height) of the working image for a ``width`` x ``height`` input.

    The longer side becomes ``long_side`` (at most :data:`MAX_LONG_SIDE`), the aspect ratio is
    kept, and each side is rounded to the nearest multiple of ``multiple`` (at least one
    multiple). A 1024 x 768 image stays
    1024 x 768; a 1226 x 370 KITTI frame becomes 1024 x 320.
    """
    for name, v in (("width", width), ("height", height), ("long_side", long_side),
                    ("multiple", multiple)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name}: expected a positive integer, got {v!r}")
    if long_side % multiple:
        raise ValueError(
            f"long_side: expected a multiple of multiple={multiple}, got {long_side}"
        )
    if long_side > MAX_LONG_SIDE:
        raise ValueError(f"long_side: expected at most {MAX_LONG_SIDE}, got {long_side}")
    scale = long_side / max(width, height)

    def side(v: int) -> int:
        return max(multiple, round(v * scale / multiple) * multiple)

    return side(width), side(height)


def resize_rgb(image: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 image resized to ``size`` = (width, height): area averaging when shrinking,
    bilinear when enlarging; the same array when the size already matches."""
    import cv2

    w, h = size
    if image.shape[1] == w and image.shape[0] == h:
        return image
    shrink = w * h < image.shape[0] * image.shape[1]
    interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return np.asarray(cv2.resize(image, (w, h), interpolation=interp), dtype=np.uint8)
