"""Image files: the suffixes read as images, a folder's images (all, or by file stem), and an
array encoded as PNG or JPEG bytes."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from objchange.core.errors import InputError, InputFileMissing

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".tif", ".tiff")


def list_images(folder: Path) -> list[Path]:
    """Image files (by suffix, case-insensitive) directly in ``folder``, sorted by name."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def images_by_stem(folder: Path, *, name: str) -> dict[str, Path]:
    """{stem: path} of the images in ``folder``; errors name ``name`` (the argument or folder)."""
    if not folder.is_dir():
        raise InputFileMissing(name, f"no such folder: {folder}")
    files: dict[str, Path] = {}
    for p in list_images(folder):
        if p.stem in files:
            raise InputError(name, f"two images share the name {p.stem!r} in {folder}: "
                             f"{files[p.stem].name}, {p.name}")
        files[p.stem] = p
    return files


def encode_image(image: NDArray[np.uint8], *, image_format: Literal["PNG", "JPEG"] = "PNG",
                 quality: int = 85, max_width: int | None = None) -> bytes:
    """PNG (or JPEG at ``quality``) bytes of an (H, W) or (H, W, 3) uint8 image, first scaled
    down (Lanczos, aspect kept) to ``max_width`` when it is wider. PNG uses zlib level 1 (fast,
    slightly larger files)."""
    from PIL import Image

    im = Image.fromarray(np.ascontiguousarray(image))
    if max_width is not None and im.width > max_width:
        im = im.resize((max_width, round(im.height * max_width / im.width)),
                       Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    if image_format == "JPEG":
        im.save(buf, format="JPEG", quality=quality)
    else:
        im.save(buf, format="PNG", compress_level=1)
    return buf.getvalue()
