"""Test helper: paste real Penn-Fudan pedestrians into a real image with the generator's own
pieces (:mod:`objchange.datasets.synth`: cut-out, scaling, compositing)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from objchange.datasets.synth import Cutout, alpha_box, composite, crop_cutout, scaled_cutout


def cutout(shared: Path, name: str, index: int) -> Cutout:
    """Pedestrian ``index`` of a Penn-Fudan photo, cut out with its mask."""
    root = shared / "data/PennFudanPed"
    rgb = np.asarray(Image.open(root / "PNGImages" / f"{name}.png").convert("RGB"))
    mask = np.asarray(Image.open(root / "PedMasks" / f"{name}_mask.png")) == index
    return crop_cutout(rgb, mask, f"{name}.png#{index}")


def paste(image: np.ndarray, cut: Cutout, *, foot: tuple[int, int], height: int,
          gray: bool = False) -> tuple[np.ndarray, list[float]]:
    """A copy of ``image`` with ``cut`` (made gray when ``gray``) scaled to ``height`` px and its
    bottom centre at ``foot`` = (x, y); returns the new image and the object's tight xyxy box."""
    colour, alpha = scaled_cutout(cut, height, feather=0.0, gray=gray)
    x, y = foot[0] - alpha.shape[1] // 2, foot[1] - height
    return (composite(image, colour, alpha, x=x, y=y),
            [float(v) for v in alpha_box(alpha, x=x, y=y)])


def pasted_kitti_manifest(shared: Path, folder: Path,
                          ids: tuple[str, ...] = ("colour", "gray", "nochange")) -> Path:
    """``folder/manifest.json`` of real KITTI stereo pairs with Penn-Fudan pedestrians pasted
    into the query: "colour" (one, KITTI 2015 colour), "gray" (two, made gray, odometry
    grayscale), "nochange" (none); the pairs of ``ids``, PNG images next to the manifest."""
    from objchange.io.manifest import pair_record, write_manifest

    odo = shared / "data/kitti-odometry-stereo"
    k15 = shared / "data/kitti2015-stereo-pair/training"
    sources = {
        "colour": (k15 / "image_2/000046_10.png", k15 / "image_3/000046_10.png",
                   [((300, 300), 150)]),
        "gray": (odo / "KITTI_sequence_1/image_l/000010.png",
                 odo / "KITTI_sequence_1/image_r/000010.png",
                 [((600, 330), 120), ((200, 300), 90)]),
        "nochange": (odo / "KITTI_sequence_2/image_l/000000.png",
                     odo / "KITTI_sequence_2/image_r/000000.png", []),
    }
    records = []
    for pid in ids:
        ref_path, qry_path, pastes = sources[pid]
        ref = np.asarray(Image.open(ref_path).convert("RGB"))
        qry = np.asarray(Image.open(qry_path).convert("RGB"))
        boxes = []
        for foot, height in pastes:
            qry, box = paste(qry, cutout(shared, "FudanPed00002", 1), foot=foot, height=height,
                             gray=pid == "gray")
            boxes.append(box)
        Image.fromarray(ref).save(folder / f"{pid}_ref.png")
        Image.fromarray(qry).save(folder / f"{pid}_qry.png")
        records.append(pair_record(pid, folder / f"{pid}_ref.png", folder / f"{pid}_qry.png",
                                   boxes, base=folder))
    return write_manifest(folder / "manifest.json", records)
