"""BING inference: exactness against cv2.saliency.ObjectnessBING on real images, and each step
(normed gradients, binarised stage-I scores, NMS, ranking) against brute-force oracles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bing_opencv import opencv_bing
from objchange.components.bing.detect import (
    Bing,
    binarize_filter,
    bing_proposals,
    load_bing,
    rank_opencv,
    size_grid,
    stage1_scores,
)
from objchange.components.bing.features import normed_gradient
from objchange.components.bing.model import COLOR_SPACES, ColorSpace, load_model
from objchange.components.bing.nms import (
    compiled_greedy_grid_nms,
    greedy_grid_nms,
    grid_nms,
    ranked_points,
)
from objchange.core.boxes import Boxes
from objchange.core.image import read_image

REAL_IMAGES = (
    "data/kitti2015-stereo-pair/training/image_2/000046_10.png",
    "data/PennFudanPed/PNGImages/FudanPed00001.png",
)


# --- exactness against OpenCV -------------------------------------------------------------


@pytest.mark.parametrize("relpath", REAL_IMAGES)
@pytest.mark.parametrize("color", COLOR_SPACES)
def test_same_boxes_in_same_order_as_opencv(
    shared_dir: Path, voc_dir: Path, tmp_path: Path, relpath: str, color: ColorSpace
) -> None:
    image = read_image(shared_dir / relpath)
    expected, side_files = opencv_bing(image, voc_dir, (color,), tmp_path)
    ours = load_bing(voc_dir, color=color)(image)
    assert len(expected) > 3000
    # Every box, in the same order (not only the top 1,000).
    np.testing.assert_array_equal(ours.xyxy, expected)
    # OpenCV wrote its side file into the temporary folder.
    assert (side_files / "BBoxesB2W8I" / "bb.txt").is_file()


def test_union_of_colour_spaces_matches_opencv(
    shared_dir: Path, voc_dir: Path, tmp_path: Path
) -> None:
    image = read_image(shared_dir / REAL_IMAGES[0])
    expected, _ = opencv_bing(image, voc_dir, COLOR_SPACES, tmp_path)
    per_color = [load_bing(voc_dir, color=c)(image) for c in COLOR_SPACES]
    # OpenCV's union is the per-colour rankings concatenated (MAXBGR, HSV, I) ...
    np.testing.assert_array_equal(np.concatenate([b.xyxy for b in per_color]), expected)
    # ... ours is the same multiset ranked by calibrated score, stable over that order.
    union = load_bing(voc_dir, color="all")(image)
    scores = np.concatenate([b.scores for b in per_color])
    order = np.argsort(-scores, kind="stable")
    np.testing.assert_array_equal(union.xyxy, expected[order])
    np.testing.assert_array_equal(union.scores, scores[order])


def test_boxes_scores_and_conventions(shared_dir: Path, voc_dir: Path) -> None:
    image = read_image(shared_dir / REAL_IMAGES[1])
    boxes = load_bing(voc_dir, color="maxbgr")(image)
    h, w = image.shape[:2]
    assert boxes.source_names == ["unsupervised"] * len(boxes)
    assert (boxes.labels == -1).all()
    assert (np.diff(boxes.scores) <= 0).all()  # best first, real calibrated scores
    assert len(np.unique(boxes.scores)) > len(boxes) // 2
    assert boxes.xyxy[:, :2].min() >= 0 and boxes.xyxy[:, 2].max() <= w
    assert boxes.xyxy[:, 3].max() <= h
    # Sizes are quantised to 16 ... 512 pixels per side, except where clipped by the image.
    widths = boxes.xyxy[:, 2] - boxes.xyxy[:, 0]
    unclipped = boxes.xyxy[:, 2] < w
    assert set(np.unique(widths[unclipped]).astype(int)) <= {16, 32, 64, 128, 256, 512}


def test_per_size_limits_windows(shared_dir: Path, voc_dir: Path) -> None:
    image = read_image(shared_dir / REAL_IMAGES[1])
    few = Bing((load_model(voc_dir, "i"),), per_size=3)(image)
    many = load_bing(voc_dir, color="i")(image)
    assert 0 < len(few) <= 3 * 28 < len(many)


def test_tiny_image_has_no_boxes_and_bad_options(voc_dir: Path) -> None:
    # Every size (>= 16 px) is more than twice a 7 x 7 image: OpenCV skips them all.
    assert len(bing_proposals(np.zeros((7, 7, 3), np.uint8), model_dir=voc_dir)) == 0
    with pytest.raises(ValueError, match="color: expected one of"):
        load_bing(voc_dir, color="rgb")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="per_size: expected a positive integer"):
        load_bing(voc_dir, per_size=0)
    with pytest.raises(FileNotFoundError, match="model_dir"):
        load_bing(voc_dir / "missing")


def test_size_grid_follows_opencv() -> None:
    # Size index 7: 32 wide (7 % 6 = 1 -> 2^5), 32 high (7 // 6 = 1 -> 2^5).
    g = size_grid(7, 559, 536)
    assert g is not None
    assert (g.width, g.height, g.map_width, g.map_height) == (32, 32, 140, 134)
    assert (g.step_x, g.step_y) == (4, 4)
    # 512 high on a 370-high image: clipped to 370, resized to 8 rows, step 370 // 8 = 46.
    g = size_grid(30, 1242, 370)
    assert g is not None and (g.height, g.map_height, g.step_y) == (370, 8, 46)
    assert size_grid(30, 1242, 255) is None  # 512 > 2 * 255


# --- normed gradients against a per-pixel transcription of OpenCV's loops ------------------


def brute_gradient(image: np.ndarray, color: ColorSpace) -> np.ndarray:
    import cv2

    if color == "hsv":
        a = cv2.cvtColor(image[:, :, ::-1].copy(), cv2.COLOR_BGR2HSV).astype(int)
    elif color == "i":
        a = cv2.cvtColor(image[:, :, ::-1].copy(), cv2.COLOR_BGR2GRAY).astype(int)[:, :, None]
    else:
        a = image.astype(int)
    h, w = a.shape[:2]

    def dist(u: np.ndarray, v: np.ndarray) -> int:
        d = np.abs(u - v)
        return int(d.sum()) if color == "hsv" else int(d.max())

    ix = np.zeros((h, w), int)
    iy = np.zeros((h, w), int)
    border = 1 if color == "hsv" else 2
    for y in range(h):
        for x in range(w):
            if 0 < x < w - 1:
                d = dist(a[y, x + 1], a[y, x - 1])
                ix[y, x] = d // 2 if color == "hsv" else d
            else:
                ix[y, x] = dist(a[y, 1], a[y, 0]) * border if x == 0 else \
                    dist(a[y, w - 1], a[y, w - 2]) * border
            if 0 < y < h - 1:
                d = dist(a[y + 1, x], a[y - 1, x])
                iy[y, x] = d // 2 if color == "hsv" else d
            else:
                iy[y, x] = dist(a[1, x], a[0, x]) * border if y == 0 else \
                    dist(a[h - 1, x], a[h - 2, x]) * border
    return np.minimum(ix + iy, 255).astype(np.uint8)


@pytest.mark.parametrize("color", COLOR_SPACES)
def test_normed_gradient_matches_brute_force(rng: np.random.Generator, color: ColorSpace) -> None:
    image = rng.integers(0, 256, (9, 11, 3), dtype=np.uint8)
    image[2:5, 3:8] = 0  # flat and saturated parts too
    np.testing.assert_array_equal(normed_gradient(image, color=color), brute_gradient(image, color))


def test_normed_gradient_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="image: expected"):
        normed_gradient(np.zeros((4, 4), np.uint8), color="maxbgr")
    with pytest.raises(ValueError, match="at least 2 x 2"):
        normed_gradient(np.zeros((1, 4, 3), np.uint8), color="i")


# --- binarised filter and stage-I scores ----------------------------------------------------


def test_binarize_filter_recovers_a_binary_filter(rng: np.random.Generator) -> None:
    signs = np.where(rng.random((8, 8)) < 0.5, -1.0, 1.0).astype(np.float32)
    bf = binarize_filter((0.25 * signs).astype(np.float32))
    np.testing.assert_array_equal(bf.bases[0], signs)
    assert bf.coeffs.tolist() == [0.25, 0.0]


def test_binarize_filter_shrinks_the_residual(rng: np.random.Generator) -> None:
    w = rng.normal(size=(8, 8)).astype(np.float32)
    bf = binarize_filter(w)
    one = bf.coeffs[0] * bf.bases[0]
    two = one + bf.coeffs[1] * bf.bases[1]
    assert np.abs(w - two).sum() < np.abs(w - one).sum() < np.abs(w).sum()
    assert (bf.coeffs > 0).all()


def test_stage1_scores_match_brute_force(rng: np.random.Generator) -> None:
    grad = rng.integers(0, 256, (13, 17), dtype=np.uint8)
    bf = binarize_filter(rng.normal(size=(8, 8)).astype(np.float32))
    got = stage1_scores(grad, bf)
    q = (grad >> 4).astype(np.int64)
    expected = np.zeros((6, 10), np.float32)
    for y in range(6):
        for x in range(10):
            n = [int((q[y:y + 8, x:x + 8] * b.astype(np.int64)).sum()) for b in bf.bases]
            expected[y, x] = np.float32(bf.coeffs[0] * np.float32(n[0])) + np.float32(
                bf.coeffs[1] * np.float32(n[1]))
    np.testing.assert_array_equal(got, expected)


# --- NMS and ranking against OpenCV's algorithm, written plainly ---------------------------


def brute_nms(scores: np.ndarray, nss: int, max_points: int) -> list[int]:
    h, w = scores.shape
    pairs = sorted(((float(v), i) for i, v in enumerate(scores.reshape(-1))), reverse=True)
    alive = np.ones((h, w), bool)
    kept: list[int] = []
    for _, i in pairs:
        y, x = divmod(i, w)
        if alive[y, x]:
            kept.append(i)
            alive[max(0, y - nss):y + nss + 1, max(0, x - nss):x + nss + 1] = False
        if len(kept) >= max_points:
            break
    return kept


@pytest.mark.parametrize(("shape", "nss", "max_points"),
                         [((20, 30), 2, 250), ((40, 25), 2, 7), ((9, 9), 1, 100), ((1, 50), 2, 5)])
def test_grid_nms_matches_opencv_algorithm(
    rng: np.random.Generator, shape: tuple[int, int], nss: int, max_points: int
) -> None:
    # Small integers make many ties; negative and zero scores occur.
    scores = rng.integers(-3, 4, shape).astype(np.float32)
    assert grid_nms(scores, nss=nss, max_points=max_points).tolist() == \
        brute_nms(scores, nss, max_points)
    smooth = rng.normal(size=shape).astype(np.float32)
    assert grid_nms(smooth, nss=nss, max_points=max_points).tolist() == \
        brute_nms(smooth, nss, max_points)


def test_compiled_nms_equals_python_nms(rng: np.random.Generator) -> None:
    scores = rng.integers(0, 5, (30, 30)).astype(np.float32)
    order = ranked_points(scores, limit=scores.size)
    args = (order, 30, 30, 2, 40)
    np.testing.assert_array_equal(compiled_greedy_grid_nms()(*args), greedy_grid_nms(*args))


def test_ranked_points_order() -> None:
    scores = np.array([[1.0, -2.0, 1.0], [0.0, -0.0, 5.0]], np.float32)
    # 5 first; the two 1s by higher raster index first; 0 and -0 tie (index 4 before 3).
    assert ranked_points(scores, limit=6).tolist() == [5, 2, 0, 4, 3, 1]
    assert ranked_points(scores, limit=2).tolist() == [5, 2]


def test_rank_opencv_breaks_ties_by_higher_index() -> None:
    assert rank_opencv(np.array([0.5, 1.0, 0.5, 1.0], np.float32)).tolist() == [3, 1, 2, 0]


def test_grid_nms_empty_and_errors() -> None:
    assert grid_nms(np.zeros((0, 5), np.float32)).tolist() == []
    with pytest.raises(ValueError, match="scores: expected a 2-D float32"):
        grid_nms(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="max_points"):
        grid_nms(np.zeros((3, 3), np.float32), max_points=0)


def test_bing_on_an_array_and_a_path_agree(shared_dir: Path, voc_dir: Path) -> None:
    path = shared_dir / REAL_IMAGES[1]
    source = load_bing(voc_dir, color="hsv", per_size=20)
    a, b = source(path), source(read_image(path))
    assert isinstance(a, Boxes)
    np.testing.assert_array_equal(a.xyxy, b.xyxy)
    np.testing.assert_array_equal(a.scores, b.scores)
