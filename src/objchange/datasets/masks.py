"""Change masks of mask-annotated datasets: reading, connected-component boxes, binary output.

Every mask loader turns its dataset's own mask encoding into one bool (H, W) array (True =
change), writes it as a binary PNG (0 / 255, single channel) beside the manifest so that every
manifest's ``change_mask`` reads "nonzero = change", and lists the mask's connected components
as the pair's change boxes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.io.atomic import write_bytes
from objchange.io.manifest import pair_record, relative_posix
from objchange.render.pictures import encode_image

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".tif", ".tiff")


def list_images(folder: Path) -> list[Path]:
    """Image files (by suffix, case-insensitive) directly in ``folder``, sorted by name."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def images_by_stem(folder: Path, *, name: str) -> dict[str, Path]:
    """{stem: path} of the images in ``folder``; errors name ``name`` (the argument or folder)."""
    if not folder.is_dir():
        raise FileNotFoundError(f"{name}: no such folder: {folder}")
    files: dict[str, Path] = {}
    for p in list_images(folder):
        if p.stem in files:
            raise ValueError(f"{name}: two images share the name {p.stem!r} in {folder}: "
                             f"{files[p.stem].name}, {p.name}")
        files[p.stem] = p
    return files


def read_mask(path: Path, *, name: str = "mask") -> NDArray[np.uint8]:
    """A mask image as (H, W, C) uint8: C = 1 for a gray or 1-bit file, 3 otherwise (palette and
    colour files as RGB, alpha dropped); integer (16/32-bit) values are clipped to 255."""
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise FileNotFoundError(f"{name}: no such mask file: {path}")
    try:
        with Image.open(path) as im:
            if im.mode.startswith(("I", "F")):
                arr = np.clip(np.asarray(im, dtype=np.float64), 0, 255).astype(np.uint8)
            else:
                arr = np.asarray(im.convert("L" if im.mode in ("1", "L", "LA") else "RGB"))
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise ValueError(f"{name}: cannot read {path} as an image ({exc})") from exc
    return arr.reshape(arr.shape[0], arr.shape[1], -1)


def mask_boxes(mask: NDArray[np.bool_], *, min_area: int = 0) -> NDArray[np.float32]:
    """(K, 4) float32 tight xyxy boxes (half-open pixels) of the 8-connected components of a bool
    (H, W) mask with at least ``min_area`` pixels, ordered by top-left corner (y, then x)."""
    import cv2

    if mask.ndim != 2:
        raise ValueError(f"mask: expected a 2-D (H, W) array, got shape {mask.shape}")
    if int(min_area) != min_area or min_area < 0:
        raise ValueError(f"min_area: expected an integer >= 0, got {min_area!r}")
    count, _, stats, _ = cv2.connectedComponentsWithStats(
        np.ascontiguousarray(mask, np.uint8), connectivity=8
    )
    boxes = []
    for k in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[k])
        if area >= min_area:
            boxes.append((y, x, [x, y, x + w, y + h]))
    boxes.sort(key=lambda t: (t[0], t[1]))
    return np.array([b for _, _, b in boxes], np.float32).reshape(-1, 4)


def write_mask(path: Path, mask: NDArray[np.bool_]) -> Path:
    """Write a bool (H, W) mask as a single-channel 0 / 255 PNG, atomically."""
    return write_bytes(path, encode_image(np.where(mask, 255, 0).astype(np.uint8)))


def masks_dir_for(out: Path) -> Path:
    """The folder beside manifest ``out`` that holds its binary masks: ``<stem>_masks``."""
    return out.parent / f"{out.stem}_masks"


def check_size(mask: NDArray[np.generic], image: Path, mask_path: Path) -> None:
    """ValueError when a mask and its query image differ in size."""
    from objchange.core.image import image_size

    w, h = image_size(image, name="query")
    if mask.shape[:2] != (h, w):
        raise ValueError(
            f"mask {mask_path}: expected the size of its query image {image} ({w} x {h}), "
            f"got {mask.shape[1]} x {mask.shape[0]}"
        )


def safe_name(parts: Sequence[str]) -> str:
    """A file-name-safe id from path parts: joined with '-', characters other than letters,
    digits, '.', '_' and '-' replaced by '_'."""
    text = "-".join(parts)
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in text)


def mask_record(
    pair_id: str, reference: Path, query: Path, change: NDArray[np.bool_], source: Path, *,
    out: Path, min_area: int = 0, **extra: Any,
) -> dict[str, Any]:
    """The manifest record of a mask-annotated pair.

    Checks that the bool (H, W) ``change`` mask (read from ``source``) has the query's size,
    writes it as ``<manifest stem>_masks/<pair_id>.png`` beside the manifest ``out`` and lists its
    connected components of at least ``min_area`` pixels as the change boxes; ``extra`` keys are
    added to the record (``"mask_source"`` records ``source``).
    """
    check_size(change, query, source)
    boxes = mask_boxes(change, min_area=min_area)
    mask_path = write_mask(masks_dir_for(out) / f"{pair_id}.png", change)
    return pair_record(pair_id, reference, query, boxes, base=out.parent, change_mask=mask_path,
                       mask_source=relative_posix(source, out.parent), **extra)
