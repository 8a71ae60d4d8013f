"""Ground truth of a manifest pair: its change and don't-care pixels, and its cells on a grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from objchange.core.grid import Grid
from objchange.core.image import image_size, read_mask
from objchange.core.locations import Location
from objchange.eval.protocol import (
    change_cells,
    change_cells_from_mask,
    mask_fractions,
    valid_cells,
)
from objchange.io.manifest import Pair


@dataclass(frozen=True)
class PixelTruth:
    """A pair's ground truth in query pixels.

    Attributes:
        change: (H, W) bool change pixels, don't-care pixels removed.
        dont_care: (H, W) bool don't-care pixels, or None when the pair has no ``ignore_mask``.
    """

    change: NDArray[np.bool_]
    dont_care: NDArray[np.bool_] | None = None

    @property
    def valid(self) -> NDArray[np.bool_] | None:
        """(H, W) bool pixels that count (not don't care), None when all do."""
        return None if self.dont_care is None else ~self.dont_care


def _nonzero(path: Location, *, name: str) -> NDArray[np.bool_]:
    """(H, W) bool nonzero pixels of a mask image (any channel), upright; errors name ``name``."""
    return np.asarray(read_mask(path, name=name).any(axis=2), dtype=bool)


def box_pixels(changes: NDArray[np.float32], width: int, height: int) -> NDArray[np.bool_]:
    """(H, W) bool: the pixels whose centre lies in one of the (K, 4) xyxy boxes (half-open)."""
    xs, ys = np.arange(width) + 0.5, np.arange(height) + 0.5
    out = np.zeros((height, width), dtype=bool)
    for x1, y1, x2, y2 in np.asarray(changes, dtype=np.float64).reshape(-1, 4):
        out |= ((ys >= y1) & (ys < y2))[:, None] & ((xs >= x1) & (xs < x2))[None, :]
    return out


def pixel_truth(pair: Pair) -> PixelTruth:
    """``pair``'s change pixels (from ``change_mask`` when it has one, nonzero = change, else
    the pixels whose centre lies in a change box) and don't-care pixels (``ignore_mask``,
    nonzero = don't care); a pixel marked both is don't care."""
    if pair.change_mask is not None:
        change = _nonzero(pair.change_mask, name=f"pair {pair.id!r} change_mask")
    else:
        width, height = image_size(pair.query, name=f"pair {pair.id!r} query")
        change = box_pixels(pair.changes, width, height)
    if pair.ignore_mask is None:
        return PixelTruth(change)
    dont_care = _nonzero(pair.ignore_mask, name=f"pair {pair.id!r} ignore_mask")
    return PixelTruth(change & ~dont_care, dont_care)


def cell_truth(
    pair: Pair, pixels: PixelTruth, grid_shape: tuple[int, int], *, min_fraction: float = 0.0
) -> tuple[NDArray[np.bool_], NDArray[np.bool_] | None]:
    """(h, w) bool change cells of ``pair`` (from its change mask's ``pixels`` when it has one,
    else exactly from its change boxes) and the (h, w) bool valid cells (None when the pair has
    no don't-care pixel; see :func:`objchange.eval.protocol.valid_cells`)."""
    if pair.change_mask is not None:
        truth = change_cells_from_mask(pixels.change, grid_shape, min_fraction=min_fraction)
    else:
        height, width = pixels.change.shape
        truth = change_cells(pair.changes, Grid((float(width), float(height)), grid_shape),
                             min_fraction=min_fraction)
    if pixels.dont_care is None:
        return truth, None
    return truth, valid_cells(truth, mask_fractions(pixels.dont_care, grid_shape))


def truth_grid(
    pair: Pair, grid_shape: tuple[int, int], *, min_fraction: float = 0.0
) -> NDArray[np.bool_]:
    """(h, w) bool change cells of ``pair`` over its query image (see :func:`cell_truth`)."""
    return cell_truth(pair, pixel_truth(pair), grid_shape, min_fraction=min_fraction)[0]
