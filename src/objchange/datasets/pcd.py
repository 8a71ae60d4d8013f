"""PCD (Sakurada and Okatani's panoramic change detection data set: TSUNAMI and GSV) to a manifest.

Assumed on-disk layout (as distributed and as the common loaders read it; not checked against
the original archive here): each subset folder (``TSUNAMI/``, ``GSV/``, or any folder found below
the root) holds ``t0/``, ``t1/`` and ``mask/`` with one file per pair under the same stem::

    TSUNAMI/t0/00000000.jpg   TSUNAMI/t1/00000000.jpg   TSUNAMI/mask/00000000.png (or .bmp)

``t0`` is the reference and ``t1`` the query. Mask polarity: we believe PCD's masks mark change
in *black* on a white background (``change_value="black"``, the default: a pixel is change when
its gray value is below 128); pass ``change_value="white"`` for copies that use white = change
(e.g. re-packaged VL-CMU-CD in the same layout). The binary mask written beside the manifest
always uses nonzero = change.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, get_args

from objchange.datasets.masks import images_by_stem, mask_record, read_mask, safe_name
from objchange.io.manifest import write_manifest

ChangeValue = Literal["black", "white"]
CHANGE_VALUES: tuple[ChangeValue, ...] = get_args(ChangeValue)


def find_subsets(root: Path) -> list[Path]:
    """Folders at or below ``root`` holding ``t0/``, ``t1/`` and ``mask/``, sorted."""
    if not root.is_dir():
        raise FileNotFoundError(f"root: no such folder: {root}")
    candidates = [root, *sorted(p for p in root.rglob("*") if p.is_dir())]
    found = [p for p in candidates if all((p / d).is_dir() for d in ("t0", "t1", "mask"))]
    if not found:
        raise FileNotFoundError(f"root: expected t0/, t1/ and mask/ folders at or below {root}")
    return found


def build_manifest(
    root: str | Path, out: str | Path, *, change_value: ChangeValue = "black", min_area: int = 0,
) -> Path:
    """Write the manifest ``out`` for every PCD pair below ``root`` (and its masks beside it).

    Pair ids are ``<subset folder relative to root>-<stem>``. A mask without both images is an
    error naming the missing file.
    """
    if change_value not in CHANGE_VALUES:
        raise ValueError(f"change_value: expected one of {list(CHANGE_VALUES)}, got "
                         f"{change_value!r}")
    root_p, out_p = Path(root), Path(out)
    records: list[dict[str, Any]] = []
    for subset in find_subsets(root_p):
        t0 = images_by_stem(subset / "t0", name=str(subset / "t0"))
        t1 = images_by_stem(subset / "t1", name=str(subset / "t1"))
        rel = subset.relative_to(root_p).parts or (subset.resolve().name,)
        for stem, mask_path in images_by_stem(subset / "mask", name=str(subset / "mask")).items():
            for label, images in (("t0", t0), ("t1", t1)):
                if stem not in images:
                    raise FileNotFoundError(
                        f"{subset / label}: no image {stem}.* for mask {mask_path}"
                    )
            gray = read_mask(mask_path).max(axis=2)
            change = gray < 128 if change_value == "black" else gray >= 128
            records.append(mask_record(
                safe_name([*rel, stem]), t0[stem], t1[stem], change, mask_path, out=out_p,
                min_area=min_area,
            ))
    return write_manifest(out_p, records)

