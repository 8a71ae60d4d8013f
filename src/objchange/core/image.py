"""Reading images into one convention: RGB uint8 arrays of shape (H, W, 3), EXIF orientation
applied.

Files are read with PIL. The EXIF orientation tag (0x0112) is honoured as PIL's
``ImageOps.exif_transpose`` does, so a phone photo taken upright is read upright, and
:func:`image_size` reports the size after that transposition. 16-bit images are scaled by
255/65535, 32-bit integer TIFFs by 255/(2^32 - 1) (signed ones by 255/(2^31 - 1); negative
values are refused), 32-bit float images must hold values in [0, 1] (scaled by 255). Images with
more pixels than ``OBJCHANGE_MAX_IMAGE_PIXELS`` (default: PIL's decompression-bomb limit,
89,478,485) are refused before they are decoded.
"""

from __future__ import annotations

import os
import struct
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from objchange.core.locations import Location, check_file, location, open_file

if TYPE_CHECKING:
    from PIL import Image

ImageInput = str | Path | NDArray[np.generic]

#: Environment variable that sets the largest image (in pixels) objchange decodes.
MAX_PIXELS_ENV = "OBJCHANGE_MAX_IMAGE_PIXELS"

#: EXIF orientation tag.
ORIENTATION_TAG = 0x0112


def to_rgb_uint8(array: NDArray[np.generic], *, name: str = "image") -> NDArray[np.uint8]:
    """(H, W), (H, W, 1), (H, W, 3) or (H, W, 4) uint8 / uint16 array to (H, W, 3) RGB uint8.

    Grayscale is replicated to three channels, alpha is dropped, 16-bit values are scaled by 1/257.
    """
    arr = np.asarray(array)
    if arr.dtype == np.uint16:
        arr = (arr.astype(np.uint32) * 255 + 32767) // 65535
        arr = arr.astype(np.uint8)
    if arr.dtype != np.uint8:
        raise TypeError(f"{name}: expected a uint8 or uint16 array, got {arr.dtype}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ValueError(f"{name}: expected shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name}: expected a non-empty image, got shape {arr.shape}")
    return np.ascontiguousarray(arr[:, :, :3])


def max_image_pixels() -> int:
    """The largest image objchange decodes: ``$OBJCHANGE_MAX_IMAGE_PIXELS`` or PIL's default."""
    from PIL import Image

    text = os.environ.get(MAX_PIXELS_ENV, "").strip()
    if not text:
        return int(Image.MAX_IMAGE_PIXELS or 0) or 89_478_485
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"{MAX_PIXELS_ENV}: expected a positive integer, got {text!r}")
    return value


def check_image_file(path: str | Path, *, name: str = "image") -> Location:
    """``path`` as a location (:mod:`objchange.core.locations`: a Path, or a URL) when it is a
    file; FileNotFoundError / ValueError naming ``name``."""
    return check_file(location(path), name=name, what="image file")


@contextmanager
def open_image(path: str | Path, *, name: str = "image") -> Iterator[Image.Image]:
    """The PIL image of file ``path`` (a local path or a URL, :mod:`objchange.core.locations`),
    opened lazily (header only), within the pixel limit.

    Missing files, folders, unreadable files and images over :func:`max_image_pixels` are
    clear errors naming ``name``; the limit message says how to raise it.
    """
    from PIL import Image, UnidentifiedImageError

    p = location(path)
    limit = max_image_pixels()
    with open_file(p, name=name, what="image file") as f:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                # PIL's own guard (at twice its limit) must not fire below ours.
                saved, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None
                try:
                    im = Image.open(f)
                finally:
                    Image.MAX_IMAGE_PIXELS = saved
        except (UnidentifiedImageError, OSError, SyntaxError) as exc:
            raise ValueError(f"{name}: cannot read {p} as an image ({exc})") from exc
        with im:
            _check_size(im, p, name=name, limit=limit)
            yield im


def _check_size(im: Image.Image, p: Location, *, name: str, limit: int) -> None:
    """ValueError naming ``name`` unless ``im`` is non-empty and within ``limit`` pixels."""
    w, h = im.size
    if w * h > limit:
        raise ValueError(
            f"{name}: {p} has {w} x {h} = {w * h:,} pixels, more than the limit of "
            f"{limit:,} (a guard against decompression bombs); set {MAX_PIXELS_ENV} to a "
            f"larger number of pixels to read it"
        )
    if w == 0 or h == 0:
        raise ValueError(f"{name}: expected a non-empty image, got {w} x {h} in {p}")


def _png_exif_chunk(fp: IO[bytes]) -> bytes | None:
    """The payload of a PNG file's eXIf chunk, found by walking the chunk headers (the pixel data
    is skipped, never decoded); None when there is none. The file position is restored."""
    position = fp.tell()
    try:
        fp.seek(8)  # the PNG signature
        while len(head := fp.read(8)) == 8:
            length, kind = struct.unpack(">I4s", head)
            if kind == b"eXIf":
                return fp.read(length)
            if kind == b"IEND":
                return None
            fp.seek(length + 4, os.SEEK_CUR)  # data and CRC
        return None
    finally:
        fp.seek(position)


def exif_orientation(im: Image.Image) -> int:
    """The EXIF orientation (1-8) of an opened image; 1 when it has none or an invalid one.

    Reads headers only: PIL's own ``getexif`` decodes a whole PNG to look for an eXIf chunk after
    the pixel data, so for PNG that chunk is looked up by walking the chunk headers instead.
    """
    from PIL import Image, ImageFile

    try:
        if (im.format == "PNG" and "exif" not in im.info
                and isinstance(im, ImageFile.ImageFile) and im.fp is not None):
            payload = _png_exif_chunk(im.fp)
            exif = Image.Exif()
            if payload is not None:
                exif.load(b"Exif\x00\x00" + payload)
        else:
            exif = im.getexif()
        value = int(exif.get(ORIENTATION_TAG, 1))
    except (TypeError, ValueError, SyntaxError, OSError, struct.error):
        return 1
    return value if 1 <= value <= 8 else 1


def apply_orientation(array: NDArray[np.generic], orientation: int) -> NDArray[np.generic]:
    """(H, W, ...) pixels as stored turned upright for EXIF ``orientation`` (1-8), as
    ``ImageOps.exif_transpose`` does (2: mirrored, 3: 180 deg, 6: rotated 90 deg clockwise...)."""
    a = np.asarray(array)
    if orientation in (5, 6, 7, 8):
        a = np.swapaxes(a, 0, 1)  # transpose: out[x, y] = in[y, x]
    flips = {1: (), 2: (1,), 3: (0, 1), 4: (0,), 5: (), 6: (1,), 7: (0, 1), 8: (0,)}[orientation]
    for axis in flips:
        a = np.flip(a, axis=axis)
    return a


def _pixels(im: Image.Image, *, name: str) -> NDArray[np.generic]:
    """(H, W[, C]) uint8 or uint16 pixels of a loaded PIL image, deep bit depths scaled."""
    mode = im.mode
    if mode in ("I;16", "I;16B", "I;16L", "I;16N"):
        return np.asarray(im).astype(np.uint16)
    if mode in ("L", "RGB", "RGBA"):
        return np.asarray(im)
    if mode == "I":
        return _int32_pixels(np.asarray(im, dtype=np.int32), im, name=name)
    if mode.startswith("F"):
        return _float_to_uint8(np.asarray(im, dtype=np.float64), name=name)
    return np.asarray(im.convert("RGBA" if "A" in mode else "RGB"))


def _int32_pixels(values: NDArray[np.int32], im: Image.Image, *,
                  name: str) -> NDArray[np.uint8] | NDArray[np.uint16]:
    """Mode-I pixels: 32-bit TIFF samples scaled from their full range to uint8; other formats
    (16-bit PGM / PNG decoded as mode I) as uint16 0-65535."""
    tags = getattr(im, "tag_v2", None)
    bits = tuple(tags.get(258, ())) if tags is not None else ()
    if tags is not None and bits[:1] == (32,):
        if tuple(tags.get(339, (1,)))[:1] == (2,):  # SampleFormat 2: signed
            if values.min() < 0:
                raise ValueError(f"{name}: expected non-negative 32-bit integer pixels, got a "
                                 f"minimum of {int(values.min())}")
            full, wide = float(2**31 - 1), values.astype(np.float64)
        else:
            full, wide = float(2**32 - 1), values.view(np.uint32).astype(np.float64)
        return np.round(wide * (255.0 / full)).astype(np.uint8)
    low, high = int(values.min()), int(values.max())
    if low < 0 or high > 65535:
        raise ValueError(f"{name}: expected integer pixels in [0, 65535], got [{low}, {high}]")
    return values.astype(np.uint16)


def _float_to_uint8(values: NDArray[np.float64], *, name: str) -> NDArray[np.uint8]:
    """Floating-point pixels in [0, 1] to uint8 (x 255, rounded); other values are refused."""
    if not np.all(np.isfinite(values)) or values.min() < 0.0 or values.max() > 1.0:
        finite = values[np.isfinite(values)]
        span = f"[{finite.min():g}, {finite.max():g}]" if finite.size else "no finite values"
        raise ValueError(f"{name}: expected floating-point pixels in [0, 1], got {span}"
                         + ("" if finite.size == values.size else " and NaN/inf"))
    return np.round(values * 255.0).astype(np.uint8)


def read_image(image: ImageInput, *, name: str = "image",
               at_least: tuple[int, int] | None = None) -> NDArray[np.uint8]:
    """An image path (or URL, :mod:`objchange.core.locations`) or array as (H, W, 3) RGB uint8,
    upright (EXIF orientation applied); a clear error names ``name`` otherwise.

    ``at_least`` = (width, height), upright: a JPEG file may then be decoded at 1/2, 1/4 or 1/8 of
    its size (libjpeg's DCT scaling, much less memory for a large photo) as long as the result is
    at least that large; arrays and other formats are returned at full size.
    """
    if isinstance(image, np.ndarray):
        return to_rgb_uint8(image, name=name)
    if not isinstance(image, str | Path):
        raise TypeError(f"{name}: expected a path or a numpy array, got {type(image).__name__}")
    path = location(image)
    with open_image(path, name=name) as im:
        orientation = exif_orientation(im)
        if at_least is not None and im.format == "JPEG":
            w, h = at_least if orientation < 5 else at_least[::-1]
            im.draft("RGB", (int(w), int(h)))
        try:
            im.load()
            arr = _pixels(im, name=f"{name} ({path})")
        except (OSError, SyntaxError) as exc:
            raise ValueError(f"{name}: cannot read {path} as an image ({exc})") from exc
    return to_rgb_uint8(apply_orientation(arr, orientation), name=f"{name} ({path})")


def image_size(path: str | Path, *, name: str = "image") -> tuple[int, int]:
    """(width, height) of an image file as :func:`read_image` returns it (EXIF orientation
    applied), read from its header only."""
    with open_image(path, name=name) as im:
        w, h = im.size
        turned = exif_orientation(im) >= 5
    return (int(h), int(w)) if turned else (int(w), int(h))


def read_mask(path: str | Path, *, name: str = "mask") -> NDArray[np.uint8]:
    """A mask image as (H, W, C) uint8, upright: C = 1 for a gray or 1-bit file, 3 otherwise
    (palette and colour files as RGB, alpha dropped); integer (16/32-bit) and float values are
    clipped to [0, 255]. A truncated or damaged file is a ValueError naming ``name``."""
    with open_image(path, name=name) as im:
        orientation = exif_orientation(im)
        try:
            if im.mode.startswith(("I", "F")):
                arr = np.clip(np.asarray(im, dtype=np.float64), 0, 255).astype(np.uint8)
            else:
                arr = np.asarray(im.convert("L" if im.mode in ("1", "L", "LA") else "RGB"))
        except (OSError, SyntaxError) as exc:
            raise ValueError(f"{name}: cannot read {path} as an image ({exc})") from exc
    upright = apply_orientation(arr, orientation)
    return np.ascontiguousarray(upright.reshape(upright.shape[0], upright.shape[1], -1),
                                dtype=np.uint8)


def read_labels(path: str | Path, *, name: str = "label image") -> NDArray[np.generic]:
    """The raw single-channel values of a label image (palette indices, gray or integer levels)
    as (H, W), upright; a truncated or damaged file is a ValueError naming ``name``."""
    with open_image(path, name=name) as im:
        orientation = exif_orientation(im)
        try:
            arr = np.asarray(im)
        except (OSError, SyntaxError) as exc:
            raise ValueError(f"{name}: cannot read {path} as an image ({exc})") from exc
    if arr.ndim != 2:
        raise ValueError(f"{name}: expected a single-channel label image, got shape "
                         f"{arr.shape} in {path}")
    return np.ascontiguousarray(apply_orientation(arr, orientation))
