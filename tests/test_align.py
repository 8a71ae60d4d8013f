"""Alignment: homography helpers by hand, estimation on a frame (a real KITTI one and a synthetic
scene) warped by a known homography, and the fallback on unrelated images."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from objchange.core.align import (
    apply_homography,
    estimate_alignment,
    fit_alignment,
    match_keypoints,
    plausible,
    size_scaling,
    transform_boxes,
)
from objchange.core.image import read_image
from synthetic import scene


def test_apply_homography_and_boxes_by_hand() -> None:
    m = np.array([[2.0, 0, 10], [0, 1, -5], [0, 0, 1]])
    assert apply_homography(m, [[1, 2], [0, 0]]).tolist() == [[12, -3], [10, -5]]
    assert transform_boxes(m, [[0, 0, 4, 6]]).tolist() == [[10, -5, 18, 1]]
    proj = np.array([[1.0, 0, 0], [0, 1, 0], [0.001, 0, 1]])
    # x' = x / (1 + 0.001 x): corner (100, 50) -> (90.909.., 45.45..).
    np.testing.assert_allclose(apply_homography(proj, [[100, 50]]), [[100 / 1.1, 50 / 1.1]])
    with pytest.raises(ValueError, match="matrix"):
        apply_homography(np.eye(2), [[0, 0]])


def test_plausible() -> None:
    assert plausible(np.eye(3), (100, 50))
    assert not plausible(np.diag([-1.0, 1, 1]), (100, 50))  # a mirror flips the corner order
    assert not plausible(np.diag([3.0, 3, 1]), (100, 50))
    assert plausible(np.diag([1.5, 1.5, 1]), (100, 50), max_scale=2.5)
    assert size_scaling((100, 50), (200, 25)).tolist() == [[2, 0, 0], [0, 0.5, 0], [0, 0, 1]]


@pytest.fixture(scope="module",
                params=["synthetic", pytest.param("kitti", marks=pytest.mark.shared)])
def frame(request: pytest.FixtureRequest) -> np.ndarray:
    """An 800 x 375 frame: a synthetic scene (tests/synthetic.py), or KITTI's (../shared)."""
    if request.param == "synthetic":
        return scene((800, 375))
    shared_dir: Path = request.getfixturevalue("shared_dir")
    path = shared_dir / "data" / "kitti-odometry-stereo" / "KITTI_sequence_1" / "image_l"
    return read_image(sorted(path.glob("*.png"))[0])[:, :800]


def test_recovers_a_known_homography(frame: np.ndarray) -> None:
    import cv2

    h, w = frame.shape[:2]
    # reference = query warped: a reference pixel p_r = T p_q.
    truth = np.array([[1.03, 0.01, -12.0], [-0.005, 1.02, 7.0], [1e-5, 0.0, 1.0]])
    reference = cv2.warpPerspective(frame, truth, (w, h), flags=cv2.INTER_LINEAR)
    al = estimate_alignment(frame, reference)
    assert al.found and al.inliers >= 50 and al.error_px < 1.5
    pts = np.array([[100.0, 100], [400, 200], [700, 300]])
    np.testing.assert_allclose(apply_homography(al.query_to_reference, pts),
                               apply_homography(truth, pts), atol=2.0)
    assert al.summary()["found"] is True


def test_unrelated_images_fall_back_to_the_size_scaling(
        frame: np.ndarray, rng: np.random.Generator) -> None:
    noise = rng.integers(0, 256, size=(200, 300, 3), dtype=np.uint8)
    al = estimate_alignment(frame, noise)
    assert not al.found and al.inliers == 0 and np.isnan(al.error_px)
    np.testing.assert_allclose(al.query_to_reference,
                               size_scaling((frame.shape[1], frame.shape[0]), (300, 200)))
    flat = np.zeros((64, 64), np.uint8)
    assert not estimate_alignment(flat, flat).found
    with pytest.raises(ValueError, match="query"):
        estimate_alignment(np.zeros((4, 4), np.float32), flat)


def test_recovers_a_known_similarity(frame: np.ndarray) -> None:
    import cv2

    h, w = frame.shape[:2]
    angle, scale = np.deg2rad(2.0), 1.06
    c, s = scale * np.cos(angle), scale * np.sin(angle)
    truth = np.array([[c, -s, -20.0], [s, c, 9.0], [0, 0, 1]])
    reference = cv2.warpPerspective(frame, truth, (w, h), flags=cv2.INTER_LINEAR)
    matches = match_keypoints(frame, reference)
    al = fit_alignment(matches, model="similarity")
    assert al.found and al.model == "similarity" and al.inliers >= 50 and al.error_px < 1.5
    assert al.query_to_reference[2].tolist() == [0, 0, 1]
    m = al.query_to_reference[:2, :2]
    assert m[0, 0] == pytest.approx(m[1, 1]) and m[0, 1] == pytest.approx(-m[1, 0])
    pts = np.array([[100.0, 100], [400, 200], [700, 300]])
    np.testing.assert_allclose(apply_homography(al.query_to_reference, pts),
                               apply_homography(truth, pts), atol=2.0)
    assert al.summary()["model"] == "similarity"
    # The same matches fit a homography as well; estimate_alignment matches and fits in one go.
    assert fit_alignment(matches).found
    assert estimate_alignment(frame, reference, model="similarity").inliers == al.inliers
    affine: Any = "affine"
    with pytest.raises(ValueError, match="model"):
        fit_alignment(matches, model=affine)
