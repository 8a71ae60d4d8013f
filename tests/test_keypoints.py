"""Dense SIFT / OpponentSIFT / HueSIFT baselines: shapes, hand-worked colour maths, NN and grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from objchange.components import keypoints as kp
from objchange.core.boxes import SOURCES
from objchange.core.grid import Grid, grid_shape_for
from objchange.core.image import read_image
from objchange.core.resize import resize_rgb, working_size


def textured(seed: int, h: int = 64, w: int = 96) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (h // 4, w // 4, 3), dtype=np.uint8)
    return np.ascontiguousarray(np.repeat(np.repeat(small, 4, axis=0), 4, axis=1))


def test_dense_grid_layout() -> None:
    pts = kp.dense_grid(40, 24, step=8, patch_size=16)
    # x centres 8, 16, 24, 32 (patch [24, 40) fits); y centres 8, 16.
    assert pts.dtype == np.float32
    assert pts.tolist() == [[x, y] for y in (8, 16) for x in (8, 16, 24, 32)]
    assert kp.dense_grid(15, 100).shape == (0, 2)
    with pytest.raises(ValueError, match="step"):
        kp.dense_grid(40, 40, step=0)


@pytest.mark.parametrize(("method", "dim"), [("sift", 128), ("opponentsift", 384),
                                             ("huesift", 165)])
def test_descriptor_shapes_norms_and_determinism(method: kp.KeypointMethod, dim: int) -> None:
    image = textured(0)
    a = kp.dense_keypoints(image, method=method)
    b = kp.dense_keypoints(image.copy(), method=method)
    n = len(kp.dense_grid(96, 64))
    assert a.points.shape == (n, 2) and a.descriptors.shape == (n, dim)
    assert a.descriptors.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(a.descriptors, axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(a.descriptors, b.descriptors)
    boxes = a.boxes()
    assert len(boxes) == n and set(boxes.source_names) == {"keypoint"}
    assert SOURCES[int(boxes.sources[0])] == "keypoint"
    np.testing.assert_array_equal(boxes.xyxy[0], [0, 0, 16, 16])


def test_flat_gray_image_has_zero_descriptors() -> None:
    flat = np.full((48, 48, 3), 120, np.uint8)
    for method in kp.KEYPOINT_METHODS:
        d = kp.dense_keypoints(flat, method=method).descriptors
        assert not d.any()


def test_unknown_method_lists_valid_ones() -> None:
    with pytest.raises(ValueError, match="huesift"):
        kp.dense_keypoints(textured(0), method="surf")  # type: ignore[arg-type]


def test_opponent_transform_hand_worked_pixel() -> None:
    pixel = np.array([[[200, 100, 50]]], np.uint8)
    o = kp.opponent_channels(pixel)[0, 0]
    np.testing.assert_allclose(o, [100 / np.sqrt(2), 200 / np.sqrt(6), 350 / np.sqrt(3)])
    # (100 + 255) / 2 = 177.5 -> 178; (200 + 510) / 4 = 177.5 -> 178; 350 / 3 = 116.67 -> 117.
    assert kp.opponent_uint8(pixel)[0, 0].tolist() == [178, 178, 117]
    extremes = np.array([[[255, 0, 0], [0, 255, 255], [255, 255, 255], [0, 0, 0]]], np.uint8)
    assert kp.opponent_uint8(extremes)[0].tolist() == [[255, 191, 85], [0, 64, 170],
                                                       [128, 128, 255], [128, 128, 0]]


def test_hue_histogram_hand_worked_patch() -> None:
    # 16 x 16 patch at centre (8, 8): 4 red, 4 blue, 248 gray pixels (gray adds nothing).
    image = np.full((16, 16, 3), 90, np.uint8)
    image[0, :4] = (255, 0, 0)
    image[15, 12:] = (0, 0, 255)
    hist = kp.hue_histograms(image, np.array([[8, 8]], np.float32), patch_size=16)
    # red: O1 = 255/sqrt2, O2 = 255/sqrt6 -> hue 60 deg -> bin floor(60 / 360 * 37) = 6,
    # saturation 255 * sqrt(2/3). blue: O1 = 0, O2 = -510/sqrt6 -> hue 180 deg -> bin 18,
    # saturation 510 / sqrt6 (the same number).
    expected = np.zeros((1, 37))
    expected[0, 6] = 4 * 255 * np.sqrt(2 / 3)
    expected[0, 18] = 4 * 510 / np.sqrt(6)
    np.testing.assert_allclose(hist, expected, rtol=1e-5)
    # The patch of a keypoint at (8, 8) with size 8 is pixels 4..11: none coloured.
    assert not kp.hue_histograms(image, np.array([[8, 8]], np.float32), patch_size=8).any()
    # Pure green: hue -60 deg = 300 deg -> bin 30.
    green = np.zeros((16, 16, 3), np.uint8)
    green[..., 1] = 255
    g = kp.hue_histograms(green, np.array([[8, 8]], np.float32))
    assert np.flatnonzero(g[0]).tolist() == [30]


def test_huesift_hue_part_weighs_half() -> None:
    image = textured(3)
    d = kp.dense_hue_sift(image).descriptors
    sift_part, hue_part = d[:, :128], d[:, 128:]
    both = (np.abs(sift_part).sum(1) > 0) & (np.abs(hue_part).sum(1) > 0)
    assert both.any()
    np.testing.assert_allclose(np.linalg.norm(hue_part[both], axis=1), np.sqrt(0.5), atol=1e-5)


def test_identical_images_give_zero_loc() -> None:
    image = textured(1)
    for method in kp.KEYPOINT_METHODS:
        q = kp.dense_keypoints(image, method=method)
        r = kp.dense_keypoints(image, method=method)
        loc = kp.keypoint_loc(q, r)
        assert loc.shape == (len(q),)
        np.testing.assert_allclose(loc, 0.0, atol=1e-6)
        grid = kp.cell_loc_grid(q.points, loc, Grid((96, 64), grid_shape_for(96, 64)))
        assert grid.shape == (2, 3)
        np.testing.assert_allclose(grid, 0.0, atol=1e-6)


def test_keypoint_loc_equals_brute_force_and_max_without_reference() -> None:
    q, r = kp.dense_sift(textured(4)), kp.dense_sift(textured(5))
    brute = np.sqrt(((q.descriptors[:, None, :].astype(np.float64) - r.descriptors[None]) ** 2)
                    .sum(-1)).min(1)
    for chunk in (1, 37, 4096):
        np.testing.assert_allclose(kp.keypoint_loc(q, r, chunk=chunk), brute, rtol=1e-5)
    empty = kp.dense_sift(np.zeros((8, 8, 3), np.uint8))
    assert len(empty) == 0
    np.testing.assert_array_equal(kp.keypoint_loc(q, empty), np.full(len(q), 2.0))


def test_keypoint_loc_refuses_mixed_methods() -> None:
    image = textured(2)
    with pytest.raises(ValueError, match="reference"):
        kp.keypoint_loc(kp.dense_sift(image), kp.dense_hue_sift(image))


def test_cell_grid_means_against_loop() -> None:
    rng = np.random.default_rng(5)
    width, height = 100, 70  # grid (2, 3): cells 33.33 x 35 pixels
    pts = np.stack([rng.uniform(0, width, 200), rng.uniform(0, height, 200)], 1)
    vals = rng.uniform(0, 2, 200)
    grid = kp.cell_loc_grid(pts, vals, Grid((width, height), grid_shape_for(width, height)))
    assert grid.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            inside = ((pts[:, 0] >= j * width / 3) & (pts[:, 0] < (j + 1) * width / 3)
                      & (pts[:, 1] >= i * height / 2) & (pts[:, 1] < (i + 1) * height / 2))
            expected = vals[inside].mean() if inside.any() else 0.0
            assert grid[i, j] == pytest.approx(expected, rel=1e-6)
    # A cell without keypoints is 0; a point on a cell's left edge belongs to that cell.
    g = kp.cell_loc_grid(np.array([[32.0, 0.0]]), np.array([1.5]), Grid((64, 64), (2, 2)))
    assert g.tolist() == [[0.0, 1.5], [0.0, 0.0]]


def test_real_stereo_pair_has_lower_loc_than_other_scene(shared_dir: Path) -> None:
    kitti = shared_dir / "data" / "kitti-odometry-stereo"

    def load(seq: int, side: str) -> np.ndarray:
        img = read_image(kitti / f"KITTI_sequence_{seq}" / f"image_{side}" / "000000.png")
        return resize_rgb(img, working_size(img.shape[1], img.shape[0], long_side=512))

    left, right, other = load(1, "l"), load(1, "r"), load(2, "r")
    for method in kp.KEYPOINT_METHODS:
        q = kp.dense_keypoints(left, method=method)
        same = kp.keypoint_loc(q, kp.dense_keypoints(right, method=method)).mean()
        different = kp.keypoint_loc(q, kp.dense_keypoints(other, method=method)).mean()
        assert same < different, (method, same, different)
