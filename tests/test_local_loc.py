"""Windowed local distances against brute-force loops."""

from __future__ import annotations

import numpy as np
import pytest

import objchange.core.local_loc as local_loc_module
from objchange.core.integral import FeatureMap
from objchange.core.loc import MAX_DISTANCE
from objchange.core.local_loc import (
    LOCAL_CHUNK,
    aligned_box_distance,
    aligned_cell_distance,
    aligned_cell_distances,
    fine_cell_distances,
    fuse_normalised,
    local_box_distance,
    local_cell_distance,
    window_offsets,
)


def _map(rng: np.random.Generator, c: int = 6, h: int = 5, w: int = 7, stride: float = 32.0
         ) -> FeatureMap:
    return FeatureMap(rng.normal(size=(c, h, w)).astype(np.float32), stride)


def test_window_offsets() -> None:
    assert window_offsets(0).tolist() == [[0, 0]]
    off = window_offsets(2)
    assert off.shape == (25, 2) and set(map(tuple, off.tolist())) == {
        (a, b) for a in range(-2, 3) for b in range(-2, 3)}
    with pytest.raises(ValueError, match="radius"):
        window_offsets(-1)


@pytest.mark.parametrize("radius", [0, 1, 2])
def test_local_cell_distance_matches_brute_force(rng: np.random.Generator, radius: int) -> None:
    fmap = _map(rng)
    c, h, w = fmap.data.shape
    n = 40
    query = rng.normal(size=(n, c)).astype(np.float32)
    # Centres inside, near the edges and far outside the 224 x 160 px map.
    centres = rng.uniform([-120, -120], [w * 32 + 120, h * 32 + 120], size=(n, 2))
    dist, valid = local_cell_distance(query, fmap, centres, radius=radius)
    for k in range(n):
        i0, j0 = int(np.floor(centres[k, 1] / 32)), int(np.floor(centres[k, 0] / 32))
        best = np.inf
        for i in range(i0 - radius, i0 + radius + 1):
            for j in range(j0 - radius, j0 + radius + 1):
                if 0 <= i < h and 0 <= j < w:
                    best = min(best, float(np.linalg.norm(query[k] - fmap.data[:, i, j])))
        assert valid[k] == np.isfinite(best)
        assert dist[k] == pytest.approx(best if np.isfinite(best) else MAX_DISTANCE, rel=1e-5)
    assert (~valid).any() and valid.any()


def test_local_cell_distance_by_chunks_equals_one_pass(rng: np.random.Generator,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    fmap = _map(rng)
    query = rng.normal(size=(40, 6)).astype(np.float32)
    centres = rng.uniform(-40, 260, size=(40, 2))
    whole = local_cell_distance(query, fmap, centres, radius=2)
    monkeypatch.setattr(local_loc_module, "LOCAL_CELLS", 7 * 35)  # 7 queries a block
    chunked = local_cell_distance(query, fmap, centres, radius=2)
    np.testing.assert_allclose(chunked[0], whole[0], rtol=1e-6)
    np.testing.assert_array_equal(chunked[1], whole[1])


def test_local_cell_distance_finds_the_shifted_twin(rng: np.random.Generator) -> None:
    fmap = _map(rng)
    query = fmap.data[:, 2, 4][None]  # the cell one column right of where it is looked for
    centre = np.array([[3 * 32 + 5.0, 2 * 32 + 5.0]])
    assert local_cell_distance(query, fmap, centre, radius=0)[0][0] > 0.1
    assert local_cell_distance(query, fmap, centre, radius=1)[0][0] == pytest.approx(0, abs=1e-6)


@pytest.mark.parametrize(("radius", "chunk"), [(0, LOCAL_CHUNK), (1, LOCAL_CHUNK), (1, 7),
                                               (1, 1)])
def test_local_box_distance_matches_brute_force(rng: np.random.Generator, radius: int,
                                                chunk: int, monkeypatch: pytest.MonkeyPatch
                                                ) -> None:
    """Also with the boxes taken a few (7) and one at a time."""
    monkeypatch.setattr(local_loc_module, "LOCAL_CHUNK", chunk)
    fmap = _map(rng)
    integral = fmap.integral()
    c, h, w = fmap.data.shape
    n = 30
    x1 = rng.uniform(-60, w * 32, n)
    y1 = rng.uniform(-60, h * 32, n)
    boxes = np.stack([x1, y1, x1 + rng.uniform(10, 120, n), y1 + rng.uniform(10, 90, n)], 1)
    query = rng.normal(size=(n, c)).astype(np.float32) * 0.3
    dist, valid = local_box_distance(query, integral, boxes, radius=radius, step=20.0,
                                     min_inside=0.5)
    for k in range(n):
        best = np.inf
        bw, bh = boxes[k, 2] - boxes[k, 0], boxes[k, 3] - boxes[k, 1]
        for dy in range(-radius, radius + 1):
            for dx in range(-radius, radius + 1):
                b = boxes[k] + np.array([dx, dy, dx, dy]) * 20.0
                cb = np.clip(b, 0, [w * 32, h * 32, w * 32, h * 32])
                inside = max(cb[2] - cb[0], 0) * max(cb[3] - cb[1], 0)
                if inside <= 0 or inside < 0.5 * bw * bh:
                    continue
                mean = integral.box_means(b[None])[0]
                best = min(best, float(np.linalg.norm(query[k] - mean)))
        assert valid[k] == np.isfinite(best)
        assert dist[k] == pytest.approx(best if np.isfinite(best) else MAX_DISTANCE, rel=1e-4)
    assert (~valid).any() and valid.any()


def test_local_box_distance_empty_and_bad_input(rng: np.random.Generator) -> None:
    integral = _map(rng).integral()
    dist, valid = local_box_distance(np.zeros((0, 6)), integral, np.zeros((0, 4)))
    assert dist.shape == (0,) and valid.shape == (0,)
    with pytest.raises(ValueError, match=r"query: expected shape \(N, 6\)"):
        local_box_distance(np.zeros((2, 5)), integral, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="boxes"):
        local_box_distance(np.zeros((2, 6)), integral, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="min_inside"):
        local_box_distance(np.zeros((1, 6)), integral, np.zeros((1, 4)), min_inside=0)


def test_aligned_cell_distance_is_the_minimum_over_maps(rng: np.random.Generator) -> None:
    q, r = _map(rng), _map(rng)
    shift = np.array([[1.0, 0, 40], [0, 1, 0], [0, 0, 1]])  # 40 px right
    both = aligned_cell_distance(q, r, [np.eye(3), shift], radius=1)
    h, w = q.grid_shape
    centres = np.array([[(j + 0.5) * 32, (i + 0.5) * 32] for i in range(h) for j in range(w)])
    one = [local_cell_distance(q.cell_vectors(), r, c, radius=1)
           for c in (centres, centres + np.array([40.0, 0.0]))]
    expect = np.where(one[1][1], np.minimum(one[0][0], one[1][0]), one[0][0])
    np.testing.assert_allclose(both.ravel(), expect, rtol=1e-6)
    assert both.shape == q.grid_shape


@pytest.mark.parametrize("radius", [0, 1])
def test_fine_cell_distance_matches_brute_force(rng: np.random.Generator, radius: int) -> None:
    """Grid cells of 32 px compared on stride-16 maps: each grid cell the mean over its 2 x 2
    finer cells of the nearest reference finer cell within 2 * radius finer cells."""
    q, r = _map(rng, h=6, w=8, stride=16.0), _map(rng, h=6, w=8, stride=16.0)
    (got,) = fine_cell_distances(q, r, [np.eye(3)], (3, 4), (radius,))
    fine = np.empty((6, 8))
    for i in range(6):
        for j in range(8):
            fine[i, j] = min(np.linalg.norm(q.data[:, i, j] - r.data[:, a, b])
                             for a in range(max(0, i - 2 * radius), min(6, i + 2 * radius + 1))
                             for b in range(max(0, j - 2 * radius), min(8, j + 2 * radius + 1)))
    brute = fine.reshape(3, 2, 4, 2).mean(axis=(1, 3))
    assert got.shape == (3, 4) and got.dtype == np.float32
    np.testing.assert_allclose(got, brute, rtol=1e-5)


def test_fine_cell_distance_of_maps_at_the_grid_is_the_aligned_distance(
        rng: np.random.Generator) -> None:
    q, r = _map(rng), _map(rng)
    shift = np.array([[1.0, 0, 40], [0, 1, 0], [0, 0, 1]])
    got = fine_cell_distances(q, r, [np.eye(3), shift], (5, 7), (1, 3))
    each = aligned_cell_distances(q, r, [np.eye(3), shift], (1, 3))
    for k, radius in enumerate((1, 3)):
        np.testing.assert_array_equal(got[k], each[k])
        np.testing.assert_array_equal(each[k], aligned_cell_distance(q, r, [np.eye(3), shift],
                                                                     radius=radius))
    with pytest.raises(ValueError, match=r"query: expected a map of \(f \* 3, f \* 4\) cells"):
        fine_cell_distances(q, r, [np.eye(3)], (3, 4), (1,))


def test_aligned_cell_distance_falls_back_to_the_global_neighbour(
        rng: np.random.Generator) -> None:
    q, r = _map(rng), _map(rng)
    away = np.array([[1.0, 0, 1e4], [0, 1, 0], [0, 0, 1]])  # every cell maps far outside
    got = aligned_cell_distance(q, r, [away], radius=1)
    cells, ref = q.cell_vectors(), r.cell_vectors()
    brute = np.linalg.norm(cells[:, None] - ref[None], axis=2).min(axis=1)
    np.testing.assert_allclose(got.ravel(), brute, rtol=1e-5)
    with pytest.raises(ValueError, match="query_to_reference"):
        aligned_cell_distance(q, r, [])


def test_aligned_box_distance_is_the_minimum_over_maps_with_a_global_fallback(
        rng: np.random.Generator) -> None:
    fmap = _map(rng)
    integral = fmap.integral()
    c = fmap.data.shape[0]
    boxes = np.array([[10.0, 10, 70, 60], [100, 40, 180, 150], [150, 0, 224, 70]])
    query = rng.normal(size=(3, c)).astype(np.float32)
    fallback = rng.normal(size=(4, c)).astype(np.float32)
    shift = np.array([[1.0, 0, 100], [0, 1, 0], [0, 0, 1]])  # 100 px right: box 2 leaves the map
    got = aligned_box_distance(query, integral, boxes, [np.eye(3), shift], fallback, radius=1)
    moved = boxes + np.array([100.0, 0, 100, 0])
    one = [local_box_distance(query, integral, b, radius=1) for b in (boxes, moved)]
    assert one[0][1].all() and not one[1][1][2]
    expect = np.where(one[1][1], np.minimum(one[0][0], one[1][0]), one[0][0])
    np.testing.assert_allclose(got, expect, rtol=1e-6)
    # Mapped far outside by every map: the nearest of the fallback features, or 2 without any.
    away = np.array([[1.0, 0, 1e4], [0, 1, 0], [0, 0, 1]])
    brute = np.linalg.norm(query[:, None] - fallback[None], axis=2).min(axis=1)
    np.testing.assert_allclose(
        aligned_box_distance(query, integral, boxes, [away], fallback), brute, rtol=1e-5)
    assert (aligned_box_distance(query, integral, boxes, [away], np.zeros((0, c)))
            == MAX_DISTANCE).all()
    with pytest.raises(ValueError, match="query_to_reference"):
        aligned_box_distance(query, integral, boxes, [], fallback)


def test_fuse_normalised_by_hand() -> None:
    a = np.array([[1.0, 2.0], [0.0, 4.0]])
    b = np.array([[10.0, 0.0], [5.0, 0.0]])
    np.testing.assert_allclose(fuse_normalised([a, b], [0.5, 0.5]),
                               [[0.625, 0.25], [0.25, 0.5]])
    np.testing.assert_allclose(fuse_normalised([np.zeros((2, 2)), b], [1, 1]), b / 10)
    with pytest.raises(ValueError, match="weights"):
        fuse_normalised([a, b], [0.5])
    with pytest.raises(ValueError, match="weights"):
        fuse_normalised([a, b], [0.5, -1])
    with pytest.raises(ValueError, match="shape"):
        fuse_normalised([a, np.zeros(3)], [1, 1])
