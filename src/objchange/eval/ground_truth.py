"""Ground-truth change cells of a manifest pair on a given grid."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from objchange.core.grid import Grid
from objchange.core.image import image_size
from objchange.eval.protocol import change_cells, change_cells_from_mask
from objchange.io.manifest import Pair


def truth_grid(
    pair: Pair, grid_shape: tuple[int, int], *, min_fraction: float = 0.0
) -> NDArray[np.bool_]:
    """(h, w) bool change cells of ``pair`` over its query image: from ``change_mask`` when the
    pair has one (nonzero = change), else from its change boxes."""
    if pair.change_mask is not None:
        from PIL import Image

        with Image.open(pair.change_mask) as im:
            mask = np.asarray(im.convert("L")) > 0
        return change_cells_from_mask(mask, grid_shape, min_fraction=min_fraction)
    width, height = image_size(pair.query, name=f"pair {pair.id!r} query")
    return change_cells(pair.changes, Grid((float(width), float(height)), grid_shape),
                        min_fraction=min_fraction)
