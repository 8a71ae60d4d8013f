from __future__ import annotations

import numpy as np

from objchange.render.pictures import (
    draw_boxes,
    heatmap_overlay,
    mask_image,
    outline_cells,
    place_labels,
    side_by_side,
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
    # Highest LOC is red-ish, LOC 0 is left as it was.
    assert over[10, 80, 0] > over[10, 80, 2] and (over[10, 10] == 100).all()
    boxed = draw_boxes(image, [[10, 10, 30, 30]], ["car 0.71"])
    assert (boxed != image).any()  # the caption goes below the box (no room above): y 32..52
    assert (boxed[54:] == image[54:]).all() and (boxed[:, 80:] == image[:, 80:]).all()


def test_top_cells_panel_orders_patches_by_loc() -> None:
    image = np.zeros((64, 96, 3), np.uint8)
    image[:32, 64:] = 200  # cell (0, 2) is bright
    loc = np.array([[0.1, 0.5, 0.9], [0.0, 0.0, 0.2]])
    panel = top_cells_panel(image, loc, loc >= 0.5, patch=16, columns=4)
    assert panel.shape == (64, 96 + 8 + 64, 3)
    first = panel[:16, 104:120]
    assert (first == 200).all()  # the highest-LOC patch comes first
    assert (panel[40, 10] == 0).all()


def test_low_loc_cells_stay_clear_and_high_ones_show_the_image() -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    loc = np.array([[0.0, 0.5, 1.0], [0.0, 0.0, 0.0]])
    over = heatmap_overlay(image, loc)
    np.testing.assert_array_equal(over[32:], image[32:])  # LOC 0: untouched
    np.testing.assert_array_equal(over[:32, :32], image[:32, :32])
    top = over[:32, 64:].astype(float)
    # opacity 0.45 at the maximum: jet's dark red blended in, the image still there
    expected = 0.55 * image[:32, 64:] + 0.45 * np.array([128, 0, 0])
    np.testing.assert_allclose(top, expected, atol=1.01)
    half = np.abs(over[:32, 32:64].astype(float) - image[:32, 32:64]).mean()
    assert 0 < half < np.abs(top - image[:32, 64:]).mean() / 2  # 0.45 * 0.5^2


def test_outline_follows_the_masked_region_not_cell_edges() -> None:
    image = np.full((64, 96, 3), 100, np.uint8)
    mask = np.array([[True, True, False], [False, False, False]])  # cells (0,0), (0,1): 64 x 32
    out = outline_cells(image, mask, colour=(255, 0, 0), thickness=1)
    changed = (out != image).any(axis=2)
    assert changed[0, 10] and changed[10, 0] and changed[31, 40] and changed[10, 63]
    assert not changed[10, 32] and not changed[16, 16]  # the shared edge and the inside
    assert not changed[:, 70:].any() and not changed[40:].any()


def test_labels_never_overlap_and_stay_inside() -> None:
    boxes = [[10, 30, 60, 60], [14, 30, 64, 60], [18, 34, 70, 64], [0, 0, 20, 10]]
    sizes = [(80, 14)] * 4
    spots = place_labels(boxes, sizes, (120, 90))
    placed = [s for s in spots if s is not None]
    assert len(placed) == 4
    for n, a in enumerate(placed):
        assert 0 <= a[0] < a[2] <= 120 and 0 <= a[1] < a[3] <= 90
        assert (a[2] - a[0], a[3] - a[1]) == (80, 14)
        for b in placed[n + 1:]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], (a, b)
    assert spots[0] == (10, 14, 90, 28)  # just above the first box, left-aligned
    assert place_labels([[0, 0, 10, 10]], [(200, 10)], (100, 100)) == [None]  # too wide


def test_neighbouring_captions_get_separate_tags() -> None:
    import cv2

    image = np.full((120, 200, 3), 200, np.uint8)
    boxes = [[20, 60, 80, 100], [30, 62, 90, 102]]
    captions = ["unsupervised 0.87", "unsupervised 0.83"]
    out = draw_boxes(image, boxes, captions)
    (tw, th), base = cv2.getTextSize(captions[0], cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    tag_area = (tw + 6) * (th + base + 6)
    dark = (out.max(axis=2) <= 50).sum()  # tags darken to a quarter; text is white
    assert dark > 1.5 * tag_area * 0.7  # two tags' worth, not one


def test_side_by_side_scales_tiles_to_one_height() -> None:
    a = np.zeros((100, 200, 3), np.uint8)
    b = np.full((50, 50, 3), 255, np.uint8)
    panel = side_by_side([("a", a), ("b", b)], gap=8)
    assert panel.shape == (24 + 100 + 8, 8 + 200 + 8 + 100 + 8, 3)
    assert (panel[24:124, 8:208] == 0).all() and (panel[24:124, 216:316] == 255).all()
    small = side_by_side([("a", a)], max_width=100)
    assert small.shape == (24 + 50 + 8, 8 + 100 + 8, 3)


def test_cells_at_or_below_the_median_loc_stay_clear() -> None:
    image = np.full((32, 128, 3), 90, np.uint8)
    loc = np.array([[0.80, 0.82, 0.90, 1.00]])  # median 0.86: levels 0, 0, 2/7, 1
    over = heatmap_overlay(image, loc)
    np.testing.assert_array_equal(over[:, :64], image[:, :64])
    assert (over[:, 64:96] != image[:, 64:96]).any() and (over[:, 96:] != image[:, 96:]).any()
    flat = heatmap_overlay(image, np.full((1, 4), 0.5))  # all equal: the floor falls to 0
    assert (flat != image).all(axis=2).all()
