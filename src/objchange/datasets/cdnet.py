"""CDnet 2014 (changedetection.net) videos, or a fixed pair list, to a manifest.

Layout: ``<category>/<video>/input/inNNNNNN.jpg``, ``groundtruth/gtNNNNNN.png`` (0 static, 50
shadow, 85 outside the ROI, 170 unknown motion, 255 motion) and ``temporalROI.txt``. Each video's
pairs share one reference frame (the first empty frame of the temporal ROI, or
``reference_frame``); queries are every ``frame_step``-th ROI frame with a motion component of at
least ``min_area`` pixels. Change = 255; 85 and 170 are don't care (the pair's ``ignore_mask``).
``pairs`` reads a peer list of ``reference query ground-truth`` lines instead (CD2014). The rules
in full: docs/datasets.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.errors import InputError
from objchange.core.image import read_mask
from objchange.datasets.masks import mask_boxes, mask_record
from objchange.io.manifest import write_manifest
from objchange.io.paths import safe_name

SHADOW, OUTSIDE_ROI, UNKNOWN = 50, 85, 170
DONT_CARE: tuple[int, ...] = (OUTSIDE_ROI, UNKNOWN)


def labels_to_masks(labels: NDArray[np.uint8]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """(change, don't care) bool (H, W) masks of an (H, W) uint8 CDnet ground-truth image:
    don't care = 85 or 170, change = any other value except 0 and 50."""
    dont_care = np.isin(labels, DONT_CARE)
    change = ~dont_care & ~np.isin(labels, (0, SHADOW))
    return change, dont_care


def find_videos(root: Path) -> list[Path]:
    """Video folders at or below ``root``, sorted."""
    if not root.is_dir():
        raise FileNotFoundError(f"root: no such folder: {root}")
    found = sorted(p.parent for p in root.rglob("temporalROI.txt")
                   if (p.parent / "input").is_dir() and (p.parent / "groundtruth").is_dir())
    if not found:
        raise FileNotFoundError(
            f"root: expected CDnet videos (input/, groundtruth/, temporalROI.txt) below {root}"
        )
    return found


def read_temporal_roi(path: Path) -> tuple[int, int]:
    """(first, last) frame numbers (1-based, inclusive) from a ``temporalROI.txt``."""
    try:
        first, last = (int(v) for v in path.read_text(encoding="utf-8").split()[:2])
    except ValueError as exc:
        raise ValueError(f"{path}: expected two frame numbers 'first last' ({exc})") from exc
    if not 1 <= first <= last:
        raise ValueError(f"{path}: expected 1 <= first <= last, got {first} {last}")
    return first, last


def _frame(folder: Path, prefix: str, number: int) -> Path | None:
    for suffix in (".jpg", ".png", ".jpeg", ".bmp"):
        p = folder / f"{prefix}{number:06d}{suffix}"
        if p.is_file():
            return p
    return None


def _gt(video: Path, number: int) -> tuple[Path, NDArray[np.uint8]] | None:
    path = _frame(video / "groundtruth", "gt", number)
    if path is None:
        return None
    return path, read_mask(path)[:, :, 0]


def _reference(video: Path, first: int, last: int, reference_frame: int | None) -> Path:
    if reference_frame is not None:
        ref = _frame(video / "input", "in", reference_frame)
        if ref is None:
            raise FileNotFoundError(
                f"reference_frame: no frame in{reference_frame:06d}.* in {video / 'input'}"
            )
        return ref
    for number in range(first, last + 1):
        gt = _gt(video, number)
        ref = _frame(video / "input", "in", number)
        if gt is not None and ref is not None and not (
            labels_to_masks(gt[1])[0].any() or (gt[1] == UNKNOWN).any()
        ):
            return ref
    raise InputError(
        "reference_frame", f"{video}: no frame of the temporal ROI {first}-{last} is free of "
        "motion; give one"
    )


def build_manifest(
    root: str | Path, out: str | Path, *, reference_frame: int | None = None,
    frame_step: int = 1, min_area: int = 0, videos: Sequence[str] = (),
) -> Path:
    """Write the manifest ``out`` for the CDnet videos below ``root`` (masks beside it).

    ``videos`` keeps only videos whose folder name (e.g. ``"highway"``) is listed. Pair ids are
    ``<video folder relative to root>-<frame number>``.
    """
    if int(frame_step) != frame_step or frame_step < 1:
        raise ValueError(f"frame_step: expected a positive integer, got {frame_step!r}")
    root_p, out_p = Path(root), Path(out)
    found = find_videos(root_p)
    if videos:
        unknown = sorted(set(videos) - {v.name for v in found})
        if unknown:
            raise ValueError(f"videos: expected names among {[v.name for v in found]}, "
                             f"got {unknown}")
        found = [v for v in found if v.name in set(videos)]
    records: list[dict[str, Any]] = []
    for video in found:
        first, last = read_temporal_roi(video / "temporalROI.txt")
        reference = _reference(video, first, last, reference_frame)
        rel = video.relative_to(root_p).parts or (video.resolve().name,)
        for number in range(first, last + 1, int(frame_step)):
            gt = _gt(video, number)
            query = _frame(video / "input", "in", number)
            if gt is None or query is None or query == reference:
                continue
            motion, dont_care = labels_to_masks(gt[1])
            if not motion.any() or len(mask_boxes(motion, min_area=min_area)) == 0:
                continue
            records.append(mask_record(
                safe_name("-".join([*rel, f"{number:06d}"])), reference, query, motion, gt[0],
                out=out_p,
                min_area=min_area, ignore=dont_care, frame=number,
                reference_frame=int(reference.stem[2:]),
            ))
    return write_manifest(out_p, records)


def read_pair_list(path: Path) -> list[tuple[int, str, str, str]]:
    """(line number, reference, query, ground truth) of every pair line of a pair list; blank
    lines and lines starting with '#' are skipped."""
    if not path.is_file():
        raise FileNotFoundError(f"pairs: no such file: {path}")
    out = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != 3:
            raise ValueError(f"pairs: {path} line {number}: expected 3 paths 'reference query "
                             f"ground-truth', got {len(fields)} fields")
        out.append((number, fields[0], fields[1], fields[2]))
    if not out:
        raise ValueError(f"pairs: expected at least one pair line in {path}")
    return out


def build_from_pairs(root: str | Path, pairs: str | Path, out: str | Path, *,
                     min_area: int = 0) -> Path:
    """Write the manifest ``out`` for the pairs listed in ``pairs`` (paths relative to ``root``).

    Pair ids are ``<ground truth's folder two levels up, relative to root>-<reference stem>-
    <query stem>`` (e.g. ``baseline-highway-in000474-in000776``); a listed file that does not
    exist, or a pair listed twice, is an error naming the line.
    """
    root_p, list_p, out_p = Path(root), Path(pairs), Path(out)
    if not root_p.is_dir():
        raise FileNotFoundError(f"root: no such folder: {root_p}")
    records: list[dict[str, Any]] = []
    seen: dict[str, int] = {}
    for number, *names in read_pair_list(list_p):
        reference, query, gt = (root_p / n for n in names)
        for label, path in (("reference", reference), ("query", query), ("ground truth", gt)):
            if not path.is_file():
                raise FileNotFoundError(f"pairs: {list_p} line {number}: no {label} file {path}")
        video = Path(names[2]).parent.parent
        pair_id = safe_name("-".join([*video.parts, reference.stem, query.stem]))
        if pair_id in seen:
            raise ValueError(f"pairs: {list_p} line {number}: pair {pair_id!r} already listed "
                             f"on line {seen[pair_id]}")
        seen[pair_id] = number
        change, dont_care = labels_to_masks(read_mask(gt, name="pairs")[:, :, 0])
        records.append(mask_record(pair_id, reference, query, change, gt, out=out_p,
                                   min_area=min_area, ignore=dont_care))
    return write_manifest(out_p, records)
