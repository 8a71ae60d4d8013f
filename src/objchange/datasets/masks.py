"""Change masks of mask-annotated datasets: reading, connected-component boxes, binary output.

Every mask loader turns its dataset's own mask encoding into one bool (H, W) array (True =
change), writes it as a binary PNG (0 / 255, single channel) beside the manifest so that every
manifest's ``change_mask`` reads "nonzero = change", and lists the mask's connected components
as the pair's change boxes. A data set with "don't care" pixels writes them the same way as the
pair's ``ignore_mask`` (nonzero = don't care).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import image_size
from objchange.io.atomic import write_bytes
from objchange.io.image_files import encode_image, images_by_stem
from objchange.io.manifest import pair_record, relative_posix
from objchange.io.paths import safe_name

#: The colour that marks change in a binary (possibly anti-aliased) gray mask.
ChangeValue = Literal["black", "white"]
CHANGE_VALUES: tuple[ChangeValue, ...] = get_args(ChangeValue)


class PolarityWarning(UserWarning):
    """Masks whose change class covers most of the image: the polarity may be the wrong one."""


def folders_below(root: Path) -> list[Path]:
    """``root`` and every folder below it (sorted); FileNotFoundError when ``root`` is none."""
    if not root.is_dir():
        raise FileNotFoundError(f"root: no such folder: {root}")
    return [root, *sorted(p for p in root.rglob("*") if p.is_dir())]


def triplets(folder: Path, mask_dir: Path) -> list[tuple[str, Path, Path, Path]]:
    """(stem, t0 image, t1 image, mask) of every mask in ``mask_dir`` (sorted by stem), paired
    by stem with the images in ``folder/t0`` and ``folder/t1``; a mask without both images is
    a FileNotFoundError naming the missing file."""
    t0 = images_by_stem(folder / "t0", name=str(folder / "t0"))
    t1 = images_by_stem(folder / "t1", name=str(folder / "t1"))
    out = []
    for stem, mask_path in images_by_stem(mask_dir, name=str(mask_dir)).items():
        for label, images in (("t0", t0), ("t1", t1)):
            if stem not in images:
                raise FileNotFoundError(f"{folder / label}: no image {stem}.* for mask "
                                        f"{mask_path}")
        out.append((stem, t0[stem], t1[stem], mask_path))
    return out


def check_change_value(change_value: str | None) -> None:
    """ValueError unless ``change_value`` is None (automatic) or one of :data:`CHANGE_VALUES`."""
    if change_value is not None and change_value not in CHANGE_VALUES:
        raise ValueError(f"change_value: expected one of {list(CHANGE_VALUES)} or None, got "
                         f"{change_value!r}")


def binary_change(mask: NDArray[np.uint8], change_value: ChangeValue) -> NDArray[np.bool_]:
    """(H, W) bool change of an (H, W, C) uint8 binary mask (brightest channel per pixel):
    ``"white"``: value > 128; ``"black"``: 255 - value > 128 (value < 127), the exact inverse
    of the white rule on the inverted image. Anti-aliased edges split at mid-gray."""
    gray = mask.max(axis=2).astype(np.int16)
    out: NDArray[np.bool_] = gray > 128 if change_value == "white" else 255 - gray > 128
    return out


def warn_majority(sources: Sequence[Path], total: int, *, hint: str,
                  parameter: str | None = None) -> None:
    """A :class:`PolarityWarning` when some of ``total`` masks (``sources``: those whose change
    class covers more than half of the image) look inverted; ``hint`` says what to do, and its
    text begins with ``"<parameter>: "`` when a parameter can change it."""
    if sources:
        warnings.warn(
            f"{'' if parameter is None else parameter + ': '}{len(sources)} of {total} masks "
            f"mark more than half of the image as change (first: {sources[0]}); if this copy "
            f"uses the other polarity, {hint}",
            PolarityWarning, stacklevel=3,
        )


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
    w, h = image_size(image, name="query")
    if mask.shape[:2] != (h, w):
        raise ValueError(
            f"mask {mask_path}: expected the size of its query image {image} ({w} x {h}), "
            f"got {mask.shape[1]} x {mask.shape[0]}"
        )


def mask_record(
    pair_id: str, reference: Path, query: Path, change: NDArray[np.bool_], source: Path, *,
    out: Path, min_area: int = 0, ignore: NDArray[np.bool_] | None = None, **extra: Any,
) -> dict[str, Any]:
    """The manifest record of a mask-annotated pair.

    Checks that the bool (H, W) ``change`` mask (read from ``source``) has the query's size,
    writes it as ``<manifest stem>_masks/<pair_id>.png`` beside the manifest ``out`` and lists its
    connected components of at least ``min_area`` pixels as the change boxes. A bool (H, W)
    ``ignore`` mask (don't care) is written as ``<manifest stem>_masks/ignore/<pair_id>.png``
    and recorded as ``ignore_mask``. ``extra`` keys are added to the record (``"mask_source"``
    records ``source``). File names are the pair id made a safe file name
    (:func:`objchange.io.paths.safe_name`).
    """
    check_size(change, query, source)
    boxes = mask_boxes(change, min_area=min_area)
    name = f"{safe_name(pair_id)}.png"
    mask_path = write_mask(masks_dir_for(out) / name, change)
    ignore_path = None
    if ignore is not None:
        check_size(ignore, query, source)
        ignore_path = write_mask(masks_dir_for(out) / "ignore" / name, ignore)
    return pair_record(pair_id, reference, query, boxes, base=out.parent, change_mask=mask_path,
                       ignore_mask=ignore_path, mask_source=relative_posix(source, out.parent),
                       **extra)
