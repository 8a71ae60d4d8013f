"""Test helper: paste real Penn-Fudan pedestrians (cut out with their masks) into a real image."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image


def cutout(shared: Path, name: str, index: int) -> tuple[np.ndarray, np.ndarray]:
    """(rgb (h, w, 3) uint8, mask (h, w) bool) of pedestrian ``index`` of a Penn-Fudan photo."""
    root = shared / "data/PennFudanPed"
    rgb = np.asarray(Image.open(root / "PNGImages" / f"{name}.png").convert("RGB"))
    mask = np.asarray(Image.open(root / "PedMasks" / f"{name}_mask.png")) == index
    ys, xs = np.nonzero(mask)
    sl = np.s_[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1]
    return rgb[sl], mask[sl]


def paste(image: np.ndarray, rgb: np.ndarray, mask: np.ndarray, *, foot: tuple[int, int],
          height: int) -> tuple[np.ndarray, list[float]]:
    """A copy of ``image`` with the cut-out scaled to ``height`` px and its bottom centre at
    ``foot`` = (x, y); returns the new image and the pasted mask's tight xyxy box."""
    scale = height / rgb.shape[0]
    w = max(1, round(rgb.shape[1] * scale))
    obj = np.asarray(Image.fromarray(rgb).resize((w, height), Image.Resampling.BILINEAR))
    m = np.asarray(Image.fromarray(mask.astype(np.uint8) * 255).resize(
        (w, height), Image.Resampling.BILINEAR)) > 127
    x0, y0 = foot[0] - w // 2, foot[1] - height
    out = image.copy()
    region = out[y0 : y0 + height, x0 : x0 + w]
    region[m] = obj[m]
    ys, xs = np.nonzero(m)
    return out, [float(x0 + xs.min()), float(y0 + ys.min()), float(x0 + xs.max() + 1),
                 float(y0 + ys.max() + 1)]
