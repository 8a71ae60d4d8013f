"""An input image decoded and resized to its working size, keyed by its pixel content."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import ImageInput, read_image
from objchange.core.resize import DEFAULT_LONG_SIDE, resize_rgb, working_size

#: The smallest input side we accept: one 32-pixel LOC cell.
MIN_SIDE = 32


def array_hash(array: NDArray[Any]) -> str:
    """sha256 hex digest of an array's shape, dtype and bytes (images are keyed by pixels)."""
    a = np.ascontiguousarray(array)
    h = hashlib.sha256(f"{a.shape}{a.dtype.str}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class PreparedImage:
    """An input image decoded and resized to the working size.

    Attributes:
        rgb: (H, W, 3) uint8, the image as given.
        working: (h, w, 3) uint8, resized to ``working_size`` (sides multiples of 32).
        key: content hash of ``rgb``.
    """

    rgb: NDArray[np.uint8]
    working: NDArray[np.uint8]
    key: str

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the image as given."""
        return int(self.rgb.shape[1]), int(self.rgb.shape[0])

    @property
    def working_size(self) -> tuple[int, int]:
        """(width, height) of the working image."""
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
