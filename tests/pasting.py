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
