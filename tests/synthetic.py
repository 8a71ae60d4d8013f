"""Test helper: synthetic frames of one place (a textured scene, an object moving across it),
written as image files, for the tests that need neither real data nor models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

#: (width, height) of the frames: CDnet's 360 x 240.
SIZE = (360, 240)


def scene(size: tuple[int, int] = SIZE, *, seed: int = 7, blocks: int = 12) -> NDArray[np.uint8]:
    """(H, W, 3) uint8: smooth colour noise with ``blocks`` solid rectangles (corners and texture
    for keypoint descriptors)."""
    width, height = size
    rng = np.random.default_rng(seed)
    coarse = rng.integers(0, 256, ((height + 7) // 8, (width + 7) // 8, 3), dtype=np.uint8)
    image = np.asarray(Image.fromarray(coarse).resize((width, height), Image.Resampling.BICUBIC))
    image = image.copy()
    for _ in range(blocks):
        x, y = int(rng.integers(0, width - 20)), int(rng.integers(0, height - 20))
        w, h = int(rng.integers(8, 40)), int(rng.integers(8, 40))
        image[y:y + h, x:x + w] = rng.integers(0, 256, 3, dtype=np.uint8)
    return image


def object_box(index: int, size: tuple[int, int] = SIZE) -> tuple[int, int, int, int]:
    """The moving object's xyxy box in frame ``index`` (it moves right by a fifth of the width
    per frame, wrapping)."""
    width, height = size
    w, h = width // 9, height // 3
    x = (width // 10 + index * (width // 5)) % (width - w)
    y = height // 2 - h // 3
    return x, y, x + w, y + h


def frame(index: int, size: tuple[int, int] = SIZE) -> NDArray[np.uint8]:
    """Frame ``index``: the scene with the object (a dark striped block) at
    :func:`object_box`."""
    image = scene(size)
    x1, y1, x2, y2 = object_box(index, size)
    image[y1:y2, x1:x2] = 30
    image[y1:y2:6, x1:x2] = 200
    return image


def frame_files(folder: Path, count: int, size: tuple[int, int] = SIZE, suffix: str = ".jpg",
                first: int = 301) -> list[Path]:
    """Frames 0 .. count - 1 written to ``folder`` (created) as ``in<first + index>`` files,
    named like CDnet's ``in000301.jpg``."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(count):
        path = folder / f"in{first + index:06d}{suffix}"
        Image.fromarray(frame(index, size)).save(path, quality=95)
        paths.append(path)
    return paths
