from __future__ import annotations

import numpy as np
import pytest

from objchange.core.grid import Grid
from objchange.core.integral import FeatureMap

K = 8  # supersampling: each cell becomes K x K sub-cells


def brute_mean(data: np.ndarray, stride: float, box: np.ndarray) -> np.ndarray:
    """Mean over a box whose clipped corners lie on the 1/K sub-cell lattice, by slicing the
    K-times supersampled map."""
    c, h, w = data.shape
    sup = np.repeat(np.repeat(data, K, axis=1), K, axis=2)
    x1, y1, x2, y2 = (np.asarray(box, float) / stride * K).round().astype(int)
    x1, x2 = np.clip([x1, x2], 0, w * K)
    y1, y2 = np.clip([y1, y2], 0, h * K)
    return sup[:, y1:y2, x1:x2].reshape(c, -1).mean(axis=1)


def lattice_boxes(rng: np.random.Generator, n: int, h: int, w: int, stride: float) -> np.ndarray:
    """Boxes with corners on the sub-cell lattice, some on cell borders, some partly outside."""
    u = rng.integers(-2 * K, (w + 2) * K, size=(n, 2))
    v = rng.integers(-2 * K, (h + 2) * K, size=(n, 2))
    u.sort(axis=1)
    v.sort(axis=1)
    u[:, 1] = np.maximum(u[:, 1], u[:, 0] + 1)
    v[:, 1] = np.maximum(v[:, 1], v[:, 0] + 1)
    boxes = np.stack([u[:, 0], v[:, 0], u[:, 1], v[:, 1]], axis=1) * (stride / K)
    # Keep boxes with some area inside the map.
    inside = ((np.minimum(boxes[:, 2], w * stride) - np.maximum(boxes[:, 0], 0)) > 0) & (
        (np.minimum(boxes[:, 3], h * stride) - np.maximum(boxes[:, 1], 0)) > 0)
    return boxes[inside]


@pytest.mark.parametrize("stride", [32.0, 16.0, 1.0, 12.5])
def test_box_means_match_supersampled_brute_force(rng: np.random.Generator,
                                                  stride: float) -> None:
    data = rng.standard_normal((5, 6, 7)).astype(np.float32)
    fmap = FeatureMap(data, stride)
    boxes = lattice_boxes(rng, 300, 6, 7, stride)
    cell_aligned = np.array([[0, 0, 7, 6], [1, 2, 3, 4], [6, 5, 7, 6]]) * stride
    boxes = np.concatenate([boxes, cell_aligned])
    got = fmap.integral().box_means(boxes)
    want = np.stack([brute_mean(data, stride, b) for b in boxes])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_single_cell_and_whole_map() -> None:
    data = np.arange(12, dtype=np.float32).reshape(1, 3, 4)
    ii = FeatureMap(data, 32.0).integral()
    got = ii.box_means([[32, 32, 64, 64], [0, 0, 128, 96], [-100, -100, 1000, 1000]])
    np.testing.assert_allclose(got[:, 0], [5.0, 5.5, 5.5])


def test_fractional_box_hand_worked() -> None:
    # Two cells with values 0 and 1; a box covering 3/4 of the first and 1/4 of the second.
    data = np.array([[[0.0, 1.0]]], dtype=np.float32)
    got = FeatureMap(data, 4.0).integral().box_means([[1, 0, 5, 4]])
    np.testing.assert_allclose(got, [[0.25]])


def test_box_sums_report_clipped_areas() -> None:
    ii = FeatureMap(np.ones((2, 2, 2), np.float32), 10.0).integral()
    sums, areas = ii.box_sums([[-5, -5, 5, 5], [15, 15, 40, 40]])
    np.testing.assert_allclose(areas, [0.25, 0.25])
    np.testing.assert_allclose(sums, [[0.25, 0.25], [0.25, 0.25]])


@pytest.mark.parametrize("box", [[10, 10, 10, 20], [200, 0, 300, 10], [-50, -50, -1, -1]])
def test_zero_area_box_is_a_clear_error(box: list[float]) -> None:
    ii = FeatureMap(np.ones((1, 2, 2), np.float32), 32.0).integral()
    with pytest.raises(ValueError, match=r"positive area inside the 64 x 64 px map.*box 1"):
        ii.box_means([[0, 0, 8, 8], box])


def test_empty_boxes_and_bad_shapes() -> None:
    ii = FeatureMap(np.ones((3, 2, 2), np.float32), 32.0).integral()
    assert ii.box_means(np.zeros((0, 4))).shape == (0, 3)
    with pytest.raises(ValueError, match=r"xyxy: expected shape \(N, 4\)"):
        ii.box_means([[0, 0, 1]])
    with pytest.raises(ValueError, match=r"data: expected float32 \(C, H, W\)"):
        FeatureMap(np.ones((2, 2)), 32.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="stride"):
        FeatureMap(np.ones((1, 2, 2), np.float32), 0.0)


def test_cell_boxes_and_vectors_are_row_major() -> None:
    data = np.arange(2 * 2 * 3, dtype=np.float32).reshape(2, 2, 3)
    fmap = FeatureMap(data, 32.0)
    boxes = Grid((96.0, 64.0), fmap.grid_shape).cell_boxes()
    assert boxes[4].tolist() == [32, 32, 64, 64]
    np.testing.assert_array_equal(fmap.cell_vectors()[4], data[:, 1, 1])
    np.testing.assert_allclose(fmap.integral().box_means(boxes), fmap.cell_vectors(), atol=1e-5)
