"""BING's normed gradients: ``min(|gx| + |gy|, 255)`` per pixel, in one of three colour spaces.

These follow OpenCV's ``ObjectnessBING::gradientRGB / gradientHSV / gradientGray`` exactly:

- ``maxbgr``: the channel-wise maximum of absolute differences; interior pixels use the central
  difference ``|p[x+1] - p[x-1]|`` (not halved), border pixels twice the one-sided difference;
- ``hsv``: the sum over H, S, V (OpenCV's 8-bit HSV, H in [0, 180)) of absolute differences;
  interior pixels use the central difference halved (integer division), border pixels the
  one-sided difference (not doubled);
- ``i``: the grey level (OpenCV's BGR-to-grey weights), like ``maxbgr`` with one channel.

The input is RGB (the project's convention); every formula is symmetric in the channel order or
uses OpenCV's RGB conversion, so the result equals OpenCV's on the same image in BGR order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from objchange.components.bing.model import ColorSpace, check_color


def _diffs(
    a: NDArray[np.int16], *, axis: int
) -> tuple[NDArray[np.int16], NDArray[np.int16], NDArray[np.int16]]:
    """Absolute differences along ``axis``: (first border, interior central, last border)."""
    if axis == 1:
        first = np.abs(a[:, 1] - a[:, 0])
        inner = np.abs(a[:, 2:] - a[:, :-2])
        last = np.abs(a[:, -1] - a[:, -2])
    else:
        first = np.abs(a[1] - a[0])
        inner = np.abs(a[2:] - a[:-2])
        last = np.abs(a[-1] - a[-2])
    return first, inner, last


def _directional(a: NDArray[np.int16], *, axis: int, color: ColorSpace) -> NDArray[np.int16]:
    """(H, W) int16 |gradient| along ``axis`` of an (H, W) or (H, W, 3) int16 image."""
    first, inner, last = _diffs(a, axis=axis)
    # Channel max / sum written out: numpy's reductions over a length-3 last axis are slow.
    if color == "maxbgr":
        first, inner, last = (np.maximum(np.maximum(d[..., 0], d[..., 1]), d[..., 2])
                              for d in (first, inner, last))
        first, last = first * 2, last * 2
    elif color == "hsv":
        first, inner, last = (d[..., 0] + d[..., 1] + d[..., 2] for d in (first, inner, last))
        inner = inner // 2
    else:
        first, last = first * 2, last * 2
    out = np.empty(a.shape[:2], np.int16)
    if axis == 1:
        out[:, 0], out[:, 1:-1], out[:, -1] = first, inner, last
    else:
        out[0], out[1:-1], out[-1] = first, inner, last
    return out


def normed_gradient(image: NDArray[np.uint8], *, color: ColorSpace) -> NDArray[np.uint8]:
    """(H, W) uint8 normed gradient ``min(|gx| + |gy|, 255)`` of an (H, W, 3) RGB uint8 image.

    ``H`` and ``W`` must be at least 2 (the border differences need two pixels).
    """
    import cv2

    color = check_color(color)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image: expected (H, W, 3) uint8, got {image.dtype} {image.shape}")
    if image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError(f"image: expected at least 2 x 2 pixels, got shape {image.shape}")
    if color == "hsv":
        src = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    elif color == "i":
        src = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    else:
        src = image
    a: NDArray[np.int16] = np.asarray(src, dtype=np.int16)
    total = _directional(a, axis=1, color=color) + _directional(a, axis=0, color=color)
    out: NDArray[np.uint8] = np.minimum(total, 255).astype(np.uint8)
    return out
