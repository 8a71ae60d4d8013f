"""The pixel difference of a registered pair (``core/difference.py``): warping checked against a
brute-force remap, the regions' boxes and means hand-worked and against a brute-force oracle,
and on real pixels a Penn-Fudan pedestrian pasted into a KITTI frame is boxed by a region."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from conftest import SHARED
from objchange.core.boxes import iou_matrix
from objchange.core.difference import (
    CLOSE_FRACTION,
    MIN_AREA,
    box_contrast,
    difference_map,
    difference_regions,
    warp_onto,
)
from pasting import cutout, paste

KITTI = SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1/image_l/000002.png"


def test_warp_by_a_translation_moves_every_pixel() -> None:
    rng = np.random.default_rng(0)
    reference = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    shift = np.array([[1.0, 0.0, 5.0], [0.0, 1.0, 3.0], [0.0, 0.0, 1.0]])
    warped, covered = warp_onto(reference, shift, (60, 40))
    np.testing.assert_array_equal(warped[3:, 5:], reference[:37, :55])
    expected = np.zeros((40, 60), bool)
    expected[3:, 5:] = True
    np.testing.assert_array_equal(covered, expected)
    with pytest.raises(ValueError, match="reference_to_query"):
        warp_onto(reference, np.eye(2), (60, 40))


def test_identical_images_differ_nowhere_and_uncovered_pixels_are_zero() -> None:
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (32, 48, 3), dtype=np.uint8)
    assert not difference_map(image, image).any()
    other = 255 - image
    covered = np.zeros((32, 48), bool)
    covered[:, :20] = True
    d = difference_map(image, other, covered)
    assert (d[:, 20:] == 0).all() and (d[:, :20] > 0).all()
    with pytest.raises(ValueError, match="query, reference"):
        difference_map(image, image[:, :40])


def test_regions_hand_worked() -> None:
    width, height = 640, 480
    d = np.zeros((height, width), np.float32)
    d[100:160, 200:240] = 100.0   # a strong region: 40 x 60 px
    d[300:340, 400:480] = 30.0    # a weak one: at the lowest level (0.2 x 100) only
    d[10:12, 10:12] = 100.0       # too small to keep (4 px: under MIN_AREA of the image)
    found = difference_regions(d, levels=(0.2, 0.5))
    boxes = found.xyxy
    means, ring = box_contrast(d, boxes)
    # the 99.5th percentile is 100 (2,404 of the 307,200 px, 0.8 %, are 100); the 2 x 2 square
    # is under MIN_AREA of the image; the strong region's box at 0.5 repeats the one at 0.2
    assert MIN_AREA * width * height > 4
    np.testing.assert_array_equal(boxes, [[200, 100, 240, 160], [400, 300, 480, 340]])
    np.testing.assert_allclose(means, [100.0, 30.0])
    # the rings (each box grown by a quarter of its sides) hold nothing
    np.testing.assert_allclose(ring, [0.0, 0.0])
    assert found.spread == pytest.approx((2400 + 3200 + 4) / (width * height))
    assert CLOSE_FRACTION * width >= 3


def test_region_means_equal_a_brute_force_sum() -> None:
    rng = np.random.default_rng(2)
    d = np.zeros((240, 320), np.float32)
    for _ in range(6):
        y, x = rng.integers(0, 200), rng.integers(0, 280)
        d[y:y + rng.integers(10, 40), x:x + rng.integers(10, 40)] += rng.uniform(20, 80)
    d += rng.uniform(0, 5, d.shape).astype(np.float32)
    found = difference_regions(d)
    assert len(found) > 0
    for (x0, y0, x1, y1), mean, ring in zip(found.xyxy.astype(int), *box_contrast(d, found.xyxy),
                                            strict=True):
        assert mean == pytest.approx(float(d[y0:y1, x0:x1].astype(np.float64).mean()),
                                     rel=1e-9)
        mx, my = round(0.25 * (x1 - x0)), round(0.25 * (y1 - y0))
        g0, h0 = max(0, x0 - mx), max(0, y0 - my)
        g1, h1 = min(320, x1 + mx), min(240, y1 + my)
        outer = d[h0:h1, g0:g1].astype(np.float64)
        inner = d[y0:y1, x0:x1].astype(np.float64)
        expected = (outer.sum() - inner.sum()) / (outer.size - inner.size)
        assert ring == pytest.approx(expected, rel=1e-9)


def test_box_contrast_of_any_box_equals_a_brute_force_sum() -> None:
    """Integer boxes anywhere, some partly outside the map (clipped) or empty there."""
    rng = np.random.default_rng(3)
    d = rng.uniform(0, 255, (60, 80)).astype(np.float32)
    xy = rng.integers(-20, 90, size=(50, 2))
    boxes = np.concatenate([xy, xy + rng.integers(1, 30, size=(50, 2))], axis=1)
    inside, ring = box_contrast(d, boxes.astype(float))
    for (x0, y0, x1, y1), mean, around in zip(np.clip(boxes, 0, [80, 60, 80, 60]), inside,
                                              ring, strict=True):
        inner = d[y0:y1, x0:x1].astype(np.float64)
        if inner.size == 0:
            assert mean == 0.0 and around == 0.0
            continue
        assert mean == pytest.approx(inner.mean(), rel=1e-9)
        mx, my = round(0.25 * (x1 - x0)), round(0.25 * (y1 - y0))
        outer = d[max(0, y0 - my):min(60, y1 + my),
                  max(0, x0 - mx):min(80, x1 + mx)].astype(np.float64)
        expected = ((outer.sum() - inner.sum()) / (outer.size - inner.size)
                    if outer.size > inner.size else inner.mean())
        assert around == pytest.approx(expected, rel=1e-9)
    empty_inside, empty_ring = box_contrast(d, np.zeros((0, 4)))
    assert empty_inside.shape == (0,) and empty_ring.shape == (0,)


def test_flat_map_gives_no_region() -> None:
    found = difference_regions(np.zeros((100, 100), np.float32))
    assert found.xyxy.shape == (0, 4) and found.spread == 0
    with pytest.raises(ValueError, match="difference"):
        difference_regions(np.zeros((4, 4, 3)))


def test_a_pasted_pedestrian_is_boxed_on_real_pixels() -> None:
    frame = np.asarray(Image.open(KITTI).convert("RGB"))
    query, box = paste(frame, cutout(SHARED, "FudanPed00002", 1), foot=(600, 340), height=120)
    difference = difference_map(query, frame)
    boxes = difference_regions(difference).xyxy
    means, _ = box_contrast(difference, boxes)
    assert len(boxes) > 0
    best = int(iou_matrix(boxes, np.array([box])).argmax())
    assert iou_matrix(boxes[best:best + 1], np.array([box]))[0, 0] >= 0.7
    assert means[best] > 0
