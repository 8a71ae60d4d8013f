"""Point-wise baseline proposals: every LOC grid cell is a box."""

from __future__ import annotations

import numpy as np

from objchange.boxes import Boxes
from objchange.grid import Grid


def grid_proposals(grid: Grid) -> Boxes:
    """One box per cell of ``grid`` (source "grid", score 1), row-major: cell (i, j) is box
    ``i * w + j``."""
    h, w = grid.shape
    xe, ye = grid.x_edges, grid.y_edges
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    j, i = jj.reshape(-1), ii.reshape(-1)
    xyxy = np.stack([xe[j], ye[i], xe[j + 1], ye[i + 1]], axis=1)
    return Boxes.create(xyxy, source="grid")
