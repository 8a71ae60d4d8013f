"""PCD (Sakurada and Okatani's panoramic change detection data set: TSUNAMI and GSV) to a manifest.

Each subset folder (``TSUNAMI/``, ``GSV/``, a cross-validation ``set0/test/``, or any folder below
the root) holds ``t0/`` (the reference), ``t1/`` (the query) and one mask folder, one file per
pair under the same stem: ``mask/*.png`` (the converted copy peers' loaders read: change white,
anti-aliased, > 128) or the original ``ground_truth/*.bmp`` (change black); a subset with both is
read from ``mask/``. :func:`polarity` chooses from the layout, ``change_value`` overrides it, and
a :class:`~objchange.datasets.masks.PolarityWarning` names the masks whose change class covers
more than half of the image (an inverted copy). Masks written beside the manifest are nonzero =
change.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from objchange.core.image import read_mask
from objchange.datasets.masks import (
    ChangeValue,
    binary_change,
    check_change_value,
    folders_below,
    mask_record,
    triplets,
    warn_majority,
)
from objchange.io.manifest import write_manifest
from objchange.io.paths import safe_name

#: Mask folders, in the order of preference.
MASK_FOLDERS: tuple[str, ...] = ("mask", "ground_truth")


def find_subsets(root: Path) -> list[tuple[Path, Path]]:
    """(subset, mask folder) for every folder at or below ``root`` holding ``t0/``, ``t1/`` and
    ``mask/`` or ``ground_truth/``, sorted."""
    subsets = [
        (p, next(p / m for m in MASK_FOLDERS if (p / m).is_dir())) for p in folders_below(root)
        if (p / "t0").is_dir() and (p / "t1").is_dir() and any((p / m).is_dir()
                                                               for m in MASK_FOLDERS)
    ]
    if not subsets:
        raise FileNotFoundError(f"root: expected t0/, t1/ and mask/ (or ground_truth/) folders "
                                f"at or below {root}")
    return subsets


def polarity(mask_path: Path) -> ChangeValue:
    """The change colour of a PCD mask file from its folder and type: black for the original
    release (``ground_truth/``, ``.bmp``), white otherwise (``mask/*.png``)."""
    original = mask_path.parent.name == "ground_truth" or mask_path.suffix.lower() == ".bmp"
    return "black" if original else "white"


def build_manifest(
    root: str | Path, out: str | Path, *, change_value: ChangeValue | None = None,
    min_area: int = 0,
) -> Path:
    """Write the manifest ``out`` for every PCD pair below ``root`` (and its masks beside it).

    ``change_value`` None chooses each mask's polarity with :func:`polarity`. Pair ids are
    ``<subset folder relative to root>-<stem>``. A mask without both images is an error naming
    the missing file.
    """
    check_change_value(change_value)
    root_p, out_p = Path(root), Path(out)
    records: list[dict[str, Any]] = []
    majority: list[Path] = []
    for subset, mask_dir in find_subsets(root_p):
        rel = subset.relative_to(root_p).parts or (subset.resolve().name,)
        for stem, ref, query, mask_path in triplets(subset, mask_dir):
            change = binary_change(read_mask(mask_path), change_value or polarity(mask_path))
            if change.mean() > 0.5:
                majority.append(mask_path)
            records.append(mask_record(
                safe_name("-".join([*rel, stem])), ref, query, change, mask_path, out=out_p,
                min_area=min_area,
            ))
    warn_majority(majority, len(records),
                  hint="pass the other colour ('black' or 'white')", parameter="change_value")
    return write_manifest(out_p, records)
