"""Test and benchmark helper: a drive built from the KITTI odometry frames in ../shared.

The reference map is the left camera of sequence 1 (and optionally sequence 2, its positions moved
10 km east so that the two sequences never meet); the drive is the right camera (0.54 m to the
right of the left one) of the same frames, with seeded noise added to its positions and Penn-Fudan
pedestrians pasted into some frames. Positions are the camera centres on the ground plane: x (right)
and z (forward) of the 3 x 4 camera-to-world poses of poses.txt, in metres; the heading is the yaw
of the optical axis, degrees.
"""

from __future__ import annotations

import csv
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from pasting import cutout, paste

BASELINE_M = 0.54
#: Offset of sequence 2's positions, metres (east).
SEQUENCE_OFFSET_M = 10_000.0
PEDESTRIANS = (("FudanPed00001", 1), ("FudanPed00016", 1), ("PennPed00011", 1),
               ("FudanPed00035", 1), ("PennPed00050", 1), ("FudanPed00060", 1))


def kitti_dir(shared: Path, sequence: int) -> Path:
    return shared / f"data/kitti-odometry-stereo/KITTI_sequence_{sequence}"


def poses(shared: Path, sequence: int) -> NDArray[np.float64]:
    """(N, 3, 4) camera-to-world poses of the left camera."""
    return np.loadtxt(kitti_dir(shared, sequence) / "poses.txt").reshape(-1, 3, 4)


def ground_positions(pose: NDArray[np.float64], *, right: bool) -> NDArray[np.float64]:
    """(N, 3) x, y (= world z) metres and heading degrees of the left or right camera."""
    offset = np.array([BASELINE_M if right else 0.0, 0.0, 0.0])
    centre = pose[:, :, :3] @ offset + pose[:, :, 3]
    heading = np.degrees(np.arctan2(pose[:, 0, 2], pose[:, 2, 2]))
    return np.column_stack([centre[:, 0], centre[:, 2], heading])


def write_csv(path: Path, rows: Sequence[tuple[str, float, float, float | None]]) -> Path:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["image", "x", "y", "heading"])
        for image, x, y, heading in rows:
            w.writerow([image, f"{x:.3f}", f"{y:.3f}", "" if heading is None else f"{heading:.2f}"])
    return path


@dataclass(frozen=True)
class DriveScene:
    """Files of one KITTI drive: reference images and their CSV, query images and their CSV.

    ``truth[i]`` is the reference path (as given to index) of query ``i``'s frame, None for a
    query placed far from every reference; ``pedestrian[i]`` whether one was pasted into it.
    """

    references: list[Path]
    reference_csv: Path
    queries: list[Path]
    query_csv: Path
    truth: list[str | None]
    pedestrian: list[bool]


def build_scene(shared: Path, root: Path, *, reference_frames: Mapping[int, Sequence[int]],
                query_frames: Sequence[tuple[int, int]],
                pedestrian_frames: Collection[tuple[int, int]] = (),
                far_frame: int | None = None, noise_m: float = 1.0, seed: int = 14
                ) -> DriveScene:
    """Write the scene's files under ``root`` (see the module docstring): the left-camera
    ``reference_frames`` of each sequence, the right-camera ``query_frames`` ((sequence, frame)
    pairs), pedestrians pasted into ``pedestrian_frames``. ``far_frame``: one more query (a
    right-camera frame of sequence 2) whose position is 20 km from everything."""
    rng = np.random.default_rng(seed)
    refs: list[Path] = []
    ref_rows: list[tuple[str, float, float, float | None]] = []
    truth_of: dict[tuple[int, int], str] = {}
    for sequence, frames in reference_frames.items():
        pos = ground_positions(poses(shared, sequence), right=False)
        offset = SEQUENCE_OFFSET_M * (sequence - 1)
        for f in frames:
            path = kitti_dir(shared, sequence) / "image_l" / f"{f:06d}.png"
            refs.append(path)
            ref_rows.append((str(path), pos[f, 0] + offset, pos[f, 1], pos[f, 2]))
            truth_of[sequence, f] = str(path)
    ref_csv = write_csv(root / "refs.csv", ref_rows)
    qdir = root / "drive"
    qdir.mkdir(parents=True, exist_ok=True)
    cuts = [cutout(shared, name, index) for name, index in PEDESTRIANS]
    queries, q_rows, truth, pedestrian = [], [], [], []
    for k, (sequence, f) in enumerate(query_frames):
        pos = ground_positions(poses(shared, sequence), right=True)[f]
        rgb = np.asarray(Image.open(kitti_dir(shared, sequence) / "image_r" / f"{f:06d}.png")
                         .convert("RGB"))
        has = (sequence, f) in pedestrian_frames
        if has:
            foot = (int(rgb.shape[1] * (0.3 + 0.4 * rng.random())), rgb.shape[0] - 40)
            rgb, _ = paste(rgb, cuts[k % len(cuts)], foot=foot, height=200, gray=True)
        path = qdir / f"s{sequence}-{f:06d}.png"
        Image.fromarray(rgb).save(path)
        noisy = pos[:2] + rng.normal(0.0, noise_m, 2)
        queries.append(path)
        q_rows.append((path.name, float(noisy[0]) + SEQUENCE_OFFSET_M * (sequence - 1),
                       float(noisy[1]), float(pos[2])))
        truth.append(truth_of.get((sequence, f)))
        pedestrian.append(has)
    if far_frame is not None:
        path = qdir / f"far-{far_frame:06d}.png"
        Image.open(kitti_dir(shared, 2) / "image_r" / f"{far_frame:06d}.png").convert(
            "RGB").save(path)
        queries.append(path)
        q_rows.append((path.name, 2 * SEQUENCE_OFFSET_M, 0.0, None))
        truth.append(None)
        pedestrian.append(False)
    return DriveScene(refs, ref_csv, queries, write_csv(qdir / "queries.csv", q_rows), truth,
                      pedestrian)
