"""Reading images into one convention: RGB uint8 arrays of shape (H, W, 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

ImageInput = str | Path | NDArray[np.generic]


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


def read_image(image: ImageInput, *, name: str = "image") -> NDArray[np.uint8]:
    """An image path or array as (H, W, 3) RGB uint8; a clear error names ``name`` otherwise."""
    if isinstance(image, np.ndarray):
        return to_rgb_uint8(image, name=name)
    if not isinstance(image, str | Path):
        raise TypeError(f"{name}: expected a path or a numpy array, got {type(image).__name__}")
    path = Path(image)
    if not path.is_file():
        raise FileNotFoundError(f"{name}: no such image file: {path}")
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                arr = np.asarray(im, dtype=np.uint32).astype(np.uint16)
            elif im.mode in ("L", "RGB", "RGBA"):
                arr = np.asarray(im)
            else:
                arr = np.asarray(im.convert("RGBA" if "A" in im.mode else "RGB"))
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise ValueError(f"{name}: cannot read {path} as an image ({exc})") from exc
    return to_rgb_uint8(arr, name=f"{name} ({path})")


def image_size(path: str | Path, *, name: str = "image") -> tuple[int, int]:
    """(width, height) of an image file, read from its header only."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{name}: no such image file: {p}")
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(p) as im:
            w, h = im.size
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError(f"{name}: cannot read {p} as an image ({exc})") from exc
    if w == 0 or h == 0:
        raise ValueError(f"{name}: expected a non-empty image, got {w} x {h} in {p}")
    return int(w), int(h)
