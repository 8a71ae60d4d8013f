from __future__ import annotations

import numpy as np

from objchange.render.pictures import (
    draw_boxes,
    heatmap_overlay,
    mask_image,
    top_cells_panel,
    upsample,
)


def test_upsample_follows_cell_edges() -> None:
    cells = np.array([[1, 2, 3]])
    px = upsample(cells, 7, 2)  # cells are 7/3 px wide: edges 0, 2.33, 4.67, 7
    assert px.tolist() == [[1, 1, 2, 2, 2, 3, 3]] * 2  # by pixel centre


def test_mask_and_overlay_pictures() -> None:
    image = np.full((64, 96, 3), 100, np.uint8)
    mask = np.array([[True, False, False], [False, False, True]])
    m = mask_image(mask, 96, 64)
    assert m.shape == (64, 96) and m[0, 0] == 255 and m[0, 40] == 0 and m[40, 70] == 255
    loc = np.array([[0.0, 1.0, 2.0], [0.0, 0.0, 0.0]])
    over = heatmap_overlay(image, loc)
    assert over.shape == image.shape and over.dtype == np.uint8
    # Highest LOC is red-ish, lowest blue-ish.
    assert over[10, 80, 0] > over[10, 80, 2] and over[10, 10, 2] > over[10, 10, 0]
    boxed = draw_boxes(image, [[10, 10, 30, 30]], ["car 0.71"])
    assert (boxed != image).any() and (boxed[50:, 50:] == image[50:, 50:]).all()


def test_top_cells_panel_orders_patches_by_loc() -> None:
    image = np.zeros((64, 96, 3), np.uint8)
    image[:32, 64:] = 200  # cell (0, 2) is bright
    loc = np.array([[0.1, 0.5, 0.9], [0.0, 0.0, 0.2]])
    panel = top_cells_panel(image, loc, loc >= 0.5, patch=16, columns=4)
    assert panel.shape == (64, 96 + 8 + 64, 3)
    first = panel[:16, 104:120]
    assert (first == 200).all()  # the highest-LOC patch comes first
    assert (panel[40, 10] == 0).all()
