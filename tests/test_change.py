from __future__ import annotations

import numpy as np
import pytest

from objchange.core.boxes import Boxes
from objchange.core.grid import Grid, grid_shape_for
from objchange.core.loc import MAX_DISTANCE, SourceWeights, loc_grid, nearest_neighbour_distance


def unit(rng: np.random.Generator, n: int, c: int) -> np.ndarray:
    v = rng.standard_normal((n, c))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_nn_distance_matches_brute_force(rng: np.random.Generator) -> None:
    q, r = unit(rng, 57, 16), unit(rng, 33, 16)
    dist, idx = nearest_neighbour_distance(q, r, chunk=10)
    full = np.linalg.norm(q[:, None, :] - r[None, :, :], axis=2)
    np.testing.assert_allclose(dist, full.min(axis=1), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(idx, full.argmin(axis=1))


def test_nn_distance_identical_vectors_is_zero(rng: np.random.Generator) -> None:
    q = unit(rng, 20, 512)
    dist, idx = nearest_neighbour_distance(q, q[::-1])
    np.testing.assert_allclose(dist, 0.0, atol=1e-6)
    np.testing.assert_array_equal(idx, np.arange(20)[::-1])


def test_nn_distance_without_reference_is_max() -> None:
    dist, idx = nearest_neighbour_distance(np.ones((3, 4)), np.zeros((0, 4)))
    assert dist.tolist() == [MAX_DISTANCE] * 3 and idx.tolist() == [-1] * 3
    assert nearest_neighbour_distance(np.zeros((0, 4)), np.ones((2, 4)))[0].shape == (0,)
    with pytest.raises(ValueError, match=r"reference: expected shape \(M, 4\)"):
        nearest_neighbour_distance(np.ones((3, 4)), np.ones((2, 5)))


def test_grid_shape_is_floor() -> None:
    assert grid_shape_for(1024, 768) == (24, 32)
    assert grid_shape_for(1226, 370) == (11, 38)
    with pytest.raises(ValueError, match="at least 32 x 32"):
        grid_shape_for(31, 100)


def test_cell_boxes_cover_cells_row_major() -> None:
    boxes = Grid((96.0, 64.0), (2, 3)).cell_boxes()
    assert boxes.shape == (6, 4) and boxes.dtype == np.float64
    assert boxes[4].tolist() == [32, 32, 64, 64]
    assert ((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])).sum() == 96 * 64


def brute_loc_grid(boxes: np.ndarray, loc: np.ndarray, w: np.ndarray, grid: Grid) -> np.ndarray:
    h_cells, w_cells = grid.shape
    out = np.zeros(grid.shape)
    for i in range(h_cells):
        for j in range(w_cells):
            cx1, cy1, cx2, cy2 = grid.cell_boxes()[i * w_cells + j]
            ix = np.minimum(boxes[:, 2], cx2) - np.maximum(boxes[:, 0], cx1)
            iy = np.minimum(boxes[:, 3], cy2) - np.maximum(boxes[:, 1], cy1)
            hit = (ix > 0) & (iy > 0) & (w > 0)
            if hit.any():
                out[i, j] = (w[hit] * loc[hit]).sum() / w[hit].sum()
    return out


@pytest.mark.parametrize("image_size", [(320.0, 224.0), (300.0, 210.0)])
def test_loc_grid_matches_brute_force(rng: np.random.Generator,
                                      image_size: tuple[float, float]) -> None:
    grid = Grid(image_size, (7, 10))
    xy = rng.uniform(-40, 330, size=(200, 2))
    wh = rng.uniform(0, 120, size=(200, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1)
    # Boxes exactly on cell edges: they touch their neighbours without intersecting them.
    boxes[:20] = np.array([[32, 32, 64, 64]]) * np.array(image_size * 2) / np.array([320, 224] * 2)
    loc = rng.uniform(0, 2, 200)
    w = rng.choice([1.0, 1 / 20, 0.0], size=200)
    np.testing.assert_allclose(loc_grid(boxes, loc, w, grid),
                               brute_loc_grid(boxes, loc, w, grid), rtol=1e-5, atol=1e-6)


def test_loc_grid_hand_worked() -> None:
    grid = Grid((64.0, 32.0), (1, 2))
    # A supervised box over cell 0 (LOC 1), an unsupervised one over both cells (LOC 0.5),
    # and a box touching cell 1 only at its left edge x = 64 (outside).
    boxes = np.array([[0, 0, 32, 32], [10, 0, 50, 20], [64, 0, 70, 10]])
    sw = SourceWeights()
    b = Boxes.create(boxes, source=["supervised", "unsupervised", "supervised"])
    got = loc_grid(b.xyxy, [1.0, 0.5, 2.0], sw.of(b), grid)
    np.testing.assert_allclose(got, [[(1 + 0.5 / 20) / (1 + 1 / 20), 0.5]], rtol=1e-6)


def test_loc_grid_empty_is_zero() -> None:
    grid = Grid((64.0, 64.0), (2, 2))
    assert (loc_grid(np.zeros((0, 4)), [], [], grid) == 0).all()


def test_source_weights_validate() -> None:
    sw = SourceWeights({"unsupervised": 0.1})
    assert sw.weights["supervised"] == 1.0 and sw.weights["unsupervised"] == 0.1
    with pytest.raises(ValueError, match="expected keys among"):
        SourceWeights({"yolo": 1.0})
    with pytest.raises(ValueError, match=r"weights\['grid'\]"):
        SourceWeights({"grid": -1.0})


def test_grid_covered_fraction_union_is_exact() -> None:
    grid = Grid((64.0, 32.0), (1, 2))
    # Two overlapping boxes inside cell 0: union area 16*16 + 16*16 - 8*8 = 448 of 1024.
    frac = grid.covered_fraction([[0, 0, 16, 16], [8, 8, 24, 24]])
    np.testing.assert_allclose(frac, [[448 / 1024, 0.0]])
    # One box straddling the cell border at x = 32.
    np.testing.assert_allclose(grid.covered_fraction([[24, 0, 40, 32]]), [[0.25, 0.25]])
