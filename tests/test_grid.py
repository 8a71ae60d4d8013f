"""Grid cell edges are exact at the far image edge (issue 9), checked against brute force."""

from __future__ import annotations

from fractions import Fraction
from itertools import combinations

import numpy as np
import pytest

from objchange.core.grid import Grid, cell_edges

WIDTHS = range(200, 1301)
COLUMNS = range(3, 41)


def inexact_combinations() -> list[tuple[int, int]]:
    """(image width, grid width) pairs where ``n * (W / n) < W`` in float64 (820 of 41,838)."""
    return [(width, n) for width in WIDTHS for n in COLUMNS if n * (width / n) < width]


def oracle_fraction(boxes: list[list[float]], size: tuple[int, int],
                    shape: tuple[int, int]) -> np.ndarray:
    """(h, w) covered fraction per cell in exact rational arithmetic; the union of the boxes by
    inclusion-exclusion, cells ``[j W / w, (j + 1) W / w)``."""
    (width, height), (h, w) = size, shape
    exact = [[Fraction(v) for v in b] for b in boxes]

    def area(parts: list[list[Fraction]], cell: list[Fraction]) -> Fraction:
        x1 = max([cell[0]] + [p[0] for p in parts])
        y1 = max([cell[1]] + [p[1] for p in parts])
        x2 = min([cell[2]] + [p[2] for p in parts])
        y2 = min([cell[3]] + [p[3] for p in parts])
        return max(Fraction(0), x2 - x1) * max(Fraction(0), y2 - y1)

    subsets = [list(c) for r in range(1, len(exact) + 1)
               for c in combinations(range(len(exact)), r)]
    out = np.zeros((h, w))
    for i in range(h):
        for j in range(w):
            cell = [Fraction(j * width, w), Fraction(i * height, h),
                    Fraction((j + 1) * width, w), Fraction((i + 1) * height, h)]
            union = sum(((-1) ** (len(s) + 1) * area([exact[k] for k in s], cell) for s in subsets),
                        Fraction(0))
            out[i, j] = float(union / ((cell[2] - cell[0]) * (cell[3] - cell[1])))
    return out


def test_sweep_has_the_inexact_combinations_of_the_issue() -> None:
    assert len(inexact_combinations()) == 820


def test_last_edge_is_exactly_the_image_side_over_the_whole_sweep() -> None:
    for n in COLUMNS:
        for width in WIDTHS:
            edges = cell_edges(float(width), n)
            assert edges[0] == 0.0 and edges[-1] == width
            assert np.all(np.diff(edges) > 0)


@pytest.mark.parametrize(("width", "n"), [(253, 25), (201, 25), (204, 21)])
def test_box_at_far_edge_on_inexact_grid_matches_oracle(width: int, n: int) -> None:
    assert n * (width / n) < width
    boxes = [[width - 7.5, 3.0, float(width), float(width)], [0.0, 0.0, 11.25, 40.0]]
    got = Grid((float(width), float(width)), (n, n)).covered_fraction(boxes)
    np.testing.assert_allclose(got, oracle_fraction(boxes, (width, width), (n, n)), atol=1e-9)


def test_far_edge_box_on_every_inexact_combination() -> None:
    for width, n in inexact_combinations():
        grid = Grid((float(width), 64.0), (2, n))
        frac = grid.covered_fraction([[width - 0.5, 0.0, float(width), 64.0]])
        cell = width / n
        assert frac[0, -1] == pytest.approx(0.5 / cell, abs=1e-9)
        assert np.count_nonzero(frac) == 2
        # The same box paints (and intersects) only the last column.
        painted = grid.paint([[width - 0.5, 0.0, float(width), 64.0]], [1.0])
        assert painted[:, -1].tolist() == [1.0, 1.0] and painted[:, :-1].sum() == 0


def test_random_boxes_match_the_oracle_on_a_sample_of_the_sweep() -> None:
    rng = np.random.default_rng(9)
    combos = inexact_combinations()
    for k in rng.choice(len(combos), 25, replace=False):
        width, n = combos[int(k)]
        height, m = combos[int(rng.integers(len(combos)))]
        m = min(m, 12)
        boxes = []
        for _ in range(int(rng.integers(1, 4))):
            x = np.sort(rng.uniform(-5, width + 5, 2))
            y = np.sort(rng.uniform(-5, height + 5, 2))
            boxes.append([x[0], y[0], x[1], y[1]])
        got = Grid((float(width), float(height)), (m, n)).covered_fraction(boxes)
        clipped = [[max(0.0, b[0]), max(0.0, b[1]), min(width, b[2]), min(height, b[3])]
                   for b in boxes]
        want = oracle_fraction(clipped, (width, height), (m, n))
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_penn_fudan_query_grid_full_cover() -> None:
    # A 631 x 436 Penn-Fudan image, LOC grid 22 x 32 (working size 1024 x 704).
    grid = Grid((631.0, 436.0), (22, 32))
    np.testing.assert_allclose(grid.covered_fraction([[0, 0, 631, 436]]), np.ones((22, 32)))
    cells = grid.cell_boxes()
    assert cells[:, 2].max() == 631.0 and cells[:, 3].max() == 436.0
