"""An input image decoded and resized to its working size, keyed by its pixel content."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import ImageInput, check_image_file, image_size, read_image
from objchange.core.resize import DEFAULT_LONG_SIDE, resize_rgb, working_size

#: The smallest input side we accept: one 32-pixel LOC cell.
MIN_SIDE = 32


def array_hash(array: NDArray[Any]) -> str:
    """sha256 hex digest of an array's shape, dtype and bytes (images are keyed by pixels)."""
    a = np.ascontiguousarray(array)
    h = hashlib.sha256(f"{a.shape}{a.dtype.str}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


class KeyMemo(Protocol):
    """Remembers image files' content keys (e.g. :class:`objchange.io.image_keys.ImageKeys`, in
    the store), so that an image whose components are all stored need not be decoded."""

    def recall(self, path: Path | str, long_side: int) -> tuple[str, tuple[int, int]] | None:
        """(key, (width, height) as given) remembered for the file as it is now, or None."""
        ...

    def remember(self, path: Path | str, long_side: int, key: str, size: tuple[int, int]
                 ) -> None:
        """Remember the file's key and size (as given), for the file as it is now."""
        ...


@dataclass(frozen=True, eq=False)
class PreparedImage:
    """An input image decoded and resized to the working size.

    Attributes:
        key: content hash of :attr:`rgb`.
        size: (width, height) of the image as given (EXIF orientation applied).
        working_size: (width, height) of :attr:`working` (sides multiples of 32).
        seconds: wall time spent reading, decoding, resizing and hashing it.
        source: the file it was read from (a local path or a URL; None for an array); an image
            whose key came from a :class:`KeyMemo` is decoded from it when its pixels are first
            asked for.
    """

    key: str
    size: tuple[int, int]
    working_size: tuple[int, int]
    seconds: float = 0.0
    source: Path | str | None = None
    _pixels: tuple[NDArray[np.uint8], NDArray[np.uint8]] | None = field(
        default=None, repr=False)

    @property
    def rgb(self) -> NDArray[np.uint8]:
        """(H', W', 3) uint8, the decoded image: the image as given, or, for a JPEG file larger
        than twice the working size, a 1/2, 1/4 or 1/8 decode that is still at least the
        working size (:func:`objchange.core.image.read_image` ``at_least``), which keeps a
        large photo's memory small."""
        return self._decoded()[0]

    @property
    def working(self) -> NDArray[np.uint8]:
        """(h, w, 3) uint8, resized to :attr:`working_size`."""
        return self._decoded()[1]

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the image as given: boxes and results are in these pixels."""
        return self.size

    def _decoded(self) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        if self._pixels is None:
            assert self.source is not None  # made by prepare_image: pixels or a file
            rgb, working = _decode(self.source, self.working_size, name=str(self.source))
            if array_hash(rgb) != self.key:
                raise ValueError(f"image {self.source}: its pixels changed after it was read "
                                 "(same size and modification time); run again")
            object.__setattr__(self, "_pixels", (rgb, working))
        assert self._pixels is not None
        return self._pixels


def _decode(image: Path | str, size: tuple[int, int], *, name: str
            ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """(decoded rgb, working image of ``size``) of a file (decoded at least ``size``)."""
    rgb = read_image(image, name=name, at_least=size)
    return rgb, resize_rgb(rgb, size)


def prepare_image(
    image: ImageInput, *, long_side: int = DEFAULT_LONG_SIDE, name: str = "image",
    keys: KeyMemo | None = None,
) -> PreparedImage:
    """Decode (path or array; gray / RGBA / 16-bit handled) and resize to the working size.

    A file's size is read from its header first, so that a large JPEG is decoded reduced (see
    :attr:`PreparedImage.rgb`). With ``keys``, a file whose key is remembered is not decoded
    at all until its pixels are asked for, and a decoded file's key is remembered. Images
    smaller than 32 x 32 px are a ValueError: they do not hold one LOC cell.
    """
    start = time.perf_counter()
    path = check_image_file(image, name=name) if isinstance(image, str | Path) else None
    if path is not None and keys is not None:
        known = keys.recall(path, long_side)
        if known is not None:
            key, (w, h) = known
            return PreparedImage(key, (w, h), working_size(w, h, long_side=long_side),
                                 seconds=time.perf_counter() - start, source=path)
    if path is None:
        rgb = read_image(image, name=name)
        w, h = int(rgb.shape[1]), int(rgb.shape[0])
    else:
        w, h = image_size(path, name=name)
    if w < MIN_SIDE or h < MIN_SIDE:
        raise ValueError(
            f"{name}: expected an image of at least {MIN_SIDE} x {MIN_SIDE} px, got {w} x {h}"
        )
    size = working_size(w, h, long_side=long_side)
    if path is None:
        working = resize_rgb(rgb, size)
    else:
        rgb, working = _decode(path, size, name=name)
    key = array_hash(rgb)
    if path is not None and keys is not None:
        keys.remember(path, long_side, key, (w, h))
    return PreparedImage(key, (w, h), size, seconds=time.perf_counter() - start, source=path,
                         _pixels=(rgb, working))
