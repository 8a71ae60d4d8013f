"""VL-CMU-CD (Alcantarilla et al.'s street-view change detection data set) to a manifest.

Assumed on-disk layout (from our knowledge of the raw release; not checked against the archive
here): sequence folders anywhere below the root (e.g. ``raw/<seq>/`` or ``test/<seq>/``), each
with ``RGB/`` and ``GT/``::

    <seq>/RGB/1_00.png   (time t0: the reference)
    <seq>/RGB/2_00.png   (time t1: the query)
    <seq>/GT/gt00.png    (change mask for the pair 00)

The ground-truth file of pair ``<k>`` is ``GT/gt<k>.*`` (or ``GT/<k>.*``). GT masks colour-code
the change class on a black background, so a pixel is change when any channel is nonzero. Copies
re-packaged as ``t0/ t1/ mask/`` folders are read by :mod:`objchange.datasets.pcd` with
``change_value="white"``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from objchange.datasets.masks import list_images, mask_record, read_mask, safe_name
from objchange.io.manifest import write_manifest

_RGB_NAME = re.compile(r"^([12])_(.+)$")


def find_sequences(root: Path) -> list[Path]:
    """Folders at or below ``root`` holding ``RGB/`` and ``GT/``, sorted."""
    if not root.is_dir():
        raise FileNotFoundError(f"root: no such folder: {root}")
    candidates = [root, *sorted(p for p in root.rglob("*") if p.is_dir())]
    found = [p for p in candidates if (p / "RGB").is_dir() and (p / "GT").is_dir()]
    if not found:
        raise FileNotFoundError(f"root: expected RGB/ and GT/ folders at or below {root}")
    return found


def _gt_for(gt: dict[str, Path], key: str) -> Path | None:
    return gt.get(f"gt{key}") or gt.get(key)


def build_manifest(root: str | Path, out: str | Path, *, min_area: int = 0) -> Path:
    """Write the manifest ``out`` for every VL-CMU-CD pair below ``root`` (masks beside it).

    Pair ids are ``<sequence folder relative to root>-<k>``. A ``1_<k>`` image without its
    ``2_<k>`` partner or ground truth is an error naming the missing file.
    """
    root_p, out_p = Path(root), Path(out)
    records: list[dict[str, Any]] = []
    for seq in find_sequences(root_p):
        times: dict[str, dict[str, Path]] = {"1": {}, "2": {}}
        for p in list_images(seq / "RGB"):
            m = _RGB_NAME.match(p.stem)
            if m:
                times[m.group(1)][m.group(2)] = p
        gt = {p.stem: p for p in list_images(seq / "GT")}
        rel = seq.relative_to(root_p).parts or (seq.resolve().name,)
        for key, ref in sorted(times["1"].items()):
            query = times["2"].get(key)
            if query is None:
                raise FileNotFoundError(f"{seq / 'RGB'}: no image 2_{key}.* for {ref.name}")
            mask_path = _gt_for(gt, key)
            if mask_path is None:
                raise FileNotFoundError(f"{seq / 'GT'}: no mask gt{key}.* for {ref.name}")
            change = read_mask(mask_path).max(axis=2) > 0
            records.append(mask_record(safe_name([*rel, key]), ref, query, change, mask_path,
                                       out=out_p, min_area=min_area))
    return write_manifest(out_p, records)
