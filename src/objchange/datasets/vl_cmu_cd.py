"""VL-CMU-CD (Alcantarilla et al.'s street-view change detection data set) to a manifest.

Two layouts, found anywhere below the root and read together: **raw** (``<seq>/RGB/1_XX.png``
reference, ``2_XX.png`` query, ``GT/gtXX.png`` a label image where 0 is no change, 255 is sky and
any other value a change class; a binary ``GT/maskXX.png``, > 128, wins where present) and
**binary255** (``{train,test}/{t0,t1,mask}/<group>_1_<seq>_<angle>.png``, white = change; the
training split also holds copies rotated by 90, 180, 270 degrees, dropped with
``rotations=False``). A :class:`~objchange.datasets.masks.PolarityWarning` names the masks whose
change class covers more than half of the image.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import read_mask
from objchange.datasets.masks import (
    binary_change,
    folders_below,
    mask_record,
    triplets,
    warn_majority,
)
from objchange.io.image_files import list_images
from objchange.io.manifest import write_manifest
from objchange.io.paths import safe_name

_RGB_NAME = re.compile(r"^([12])_(.+)$")
_GT_NAME = re.compile(r"^(gt|mask)(.+)$")
_ANGLE = re.compile(r"_(\d+)$")


def label_change(labels: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """(H, W) bool change of an (H, W, C) uint8 raw ``gt<k>`` label image: not black (0, no
    change) and not white (255, sky)."""
    out: NDArray[np.bool_] = (labels > 0).any(axis=2) & ~(labels == 255).all(axis=2)
    return out


def _raw_pairs(seq: Path) -> list[tuple[str, Path, Path, Path, bool]]:
    """(key, t0, t1, ground truth, is binary) of one raw sequence, sorted by key."""
    times: dict[str, dict[str, Path]] = {"1": {}, "2": {}}
    for p in list_images(seq / "RGB"):
        m = _RGB_NAME.match(p.stem)
        if m:
            times[m.group(1)][m.group(2)] = p
    truth: dict[str, dict[str, Path]] = {"gt": {}, "mask": {}}
    for p in list_images(seq / "GT"):
        m = _GT_NAME.match(p.stem)
        if m:
            truth[m.group(1)][m.group(2)] = p
    pairs = []
    for key in sorted(set(truth["gt"]) | set(truth["mask"])):
        binary = key in truth["mask"]
        gt = truth["mask" if binary else "gt"][key]
        for t in ("1", "2"):
            if key not in times[t]:
                raise FileNotFoundError(f"{seq / 'RGB'}: no image {t}_{key}.* for {gt.name}")
        pairs.append((key, times["1"][key], times["2"][key], gt, binary))
    return pairs


def _is_angle_zero(stem: str, path: Path) -> bool:
    m = _ANGLE.search(stem)
    if m is None:
        raise ValueError(f"rotations: expected binary255 names <group>_1_<seq>_<angle>.png, got "
                         f"{path}")
    return int(m.group(1)) == 0


def build_manifest(
    root: str | Path, out: str | Path, *, min_area: int = 0, rotations: bool = True,
) -> Path:
    """Write the manifest ``out`` for every VL-CMU-CD pair below ``root`` (masks beside it).

    Pair ids are ``<folder relative to root>-<k>`` (raw) and ``<split folder relative to
    root>-<stem>`` (binary255). An annotated pair without both images is an error naming the
    missing file; so is a binary255 name without an angle when ``rotations`` is False.
    """
    root_p, out_p = Path(root), Path(out)
    records: list[dict[str, Any]] = []
    majority: list[Path] = []
    folders = folders_below(root_p)
    raw = [p for p in folders if (p / "RGB").is_dir() and (p / "GT").is_dir()]
    binary255 = [p for p in folders if all((p / d).is_dir() for d in ("t0", "t1", "mask"))]
    if not raw and not binary255:
        raise FileNotFoundError(f"root: expected RGB/ and GT/ folders (raw) or t0/, t1/ and "
                                f"mask/ folders (binary255) at or below {root_p}")

    def add(rel: list[str], ref: Path, query: Path, change: NDArray[np.bool_],
            source: Path) -> None:
        if change.mean() > 0.5:
            majority.append(source)
        records.append(mask_record(safe_name("-".join(rel)), ref, query, change, source, out=out_p,
                                   min_area=min_area))

    for seq in raw:
        rel = list(seq.relative_to(root_p).parts or (seq.resolve().name,))
        for key, ref, query, gt, binary in _raw_pairs(seq):
            labels = read_mask(gt)
            add([*rel, key], ref, query,
                binary_change(labels, "white") if binary else label_change(labels), gt)
    for split in binary255:
        rel = list(split.relative_to(root_p).parts or (split.resolve().name,))
        for stem, ref, query, mask_path in triplets(split, split / "mask"):
            if rotations or _is_angle_zero(stem, mask_path):
                add([*rel, stem], ref, query, binary_change(read_mask(mask_path), "white"),
                    mask_path)
    warn_majority(majority, len(records), hint="check the copy: VL-CMU-CD marks change in "
                  "colour or white on black")
    return write_manifest(out_p, records)
