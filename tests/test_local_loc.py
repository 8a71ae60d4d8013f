"""Windowed local distances against brute-force loops."""

from __future__ import annotations

import numpy as np
import pytest

from objchange.core.loc import MAX_DISTANCE
from objchange.core.local_loc import local_box_distance, local_cell_distance, window_offsets
from objchange.core.integral import FeatureMap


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


def test_local_cell_distance_finds_the_shifted_twin(rng: np.random.Generator) -> None:
    fmap = _map(rng)
    query = fmap.data[:, 2, 4][None]  # the cell one column right of where it is looked for
    centre = np.array([[3 * 32 + 5.0, 2 * 32 + 5.0]])
    assert local_cell_distance(query, fmap, centre, radius=0)[0][0] > 0.1
    assert local_cell_distance(query, fmap, centre, radius=1)[0][0] == pytest.approx(0, abs=1e-6)


@pytest.mark.parametrize("radius", [0, 1])
def test_local_box_distance_matches_brute_force(rng: np.random.Generator, radius: int) -> None:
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
