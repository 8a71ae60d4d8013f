"""An input image decoded and resized to its working size, keyed by its pixel content."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import ImageInput, image_size, read_image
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
        rgb: (H', W', 3) uint8, the decoded image: the image as given, or, for a JPEG file larger
            than twice the working size, a 1/2, 1/4 or 1/8 decode that is still at least the
            working size (:func:`objchange.core.image.read_image` ``at_least``), which keeps a
            large photo's memory small.
        working: (h, w, 3) uint8, resized to ``working_size`` (sides multiples of 32).
        key: content hash of ``rgb``.
        size: (width, height) of the image as given (EXIF orientation applied); None: the
            size of ``rgb``.
        seconds: wall time spent reading, decoding, resizing and hashing it.
    """

    rgb: NDArray[np.uint8]
    working: NDArray[np.uint8]
    key: str
    size: tuple[int, int] | None = None
    seconds: float = 0.0

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the image as given: boxes and results are in these pixels."""
        if self.size is not None:
            return self.size
        return int(self.rgb.shape[1]), int(self.rgb.shape[0])

    @property
    def working_size(self) -> tuple[int, int]:
        """(width, height) of the working image."""
        return int(self.working.shape[1]), int(self.working.shape[0])


def prepare_image(
    image: ImageInput, *, long_side: int = DEFAULT_LONG_SIDE, name: str = "image"
) -> PreparedImage:
    """Decode (path or array; gray / RGBA / 16-bit handled) and resize to the working size.

    A file's size is read from its header first, so that a large JPEG is decoded reduced (see
    :class:`PreparedImage`). Images smaller than 32 x 32 px are a ValueError: they do not hold
    one LOC cell.
    """
    start = time.perf_counter()
    given = image_size(image, name=name) if isinstance(image, str | Path) else None
    if given is None:
        rgb = read_image(image, name=name)
        w, h = int(rgb.shape[1]), int(rgb.shape[0])
    else:
        w, h = given
    if w < MIN_SIDE or h < MIN_SIDE:
        raise ValueError(
            f"{name}: expected an image of at least {MIN_SIDE} x {MIN_SIDE} px, got {w} x {h}"
        )
    size = working_size(w, h, long_side=long_side)
    if given is not None:
        rgb = read_image(image, name=name, at_least=size)
    working, key = resize_rgb(rgb, size), array_hash(rgb)
    return PreparedImage(rgb, working, key, size=(w, h), seconds=time.perf_counter() - start)
