"""Tiles for sliced detection: a hand-worked case and, by brute force, that the tiles cover
every pixel and neighbours share the overlap; the tiles holding the highest LOC, hand-worked."""

from __future__ import annotations

import numpy as np
import pytest

from objchange.core.grid import Grid
from objchange.core.slices import busiest_windows, tile_windows


def test_hand_worked_windows() -> None:
    # 100 x 50, 2 x 2 tiles sharing 20 %: tiles ceil(100 / 1.8) = 56 by ceil(50 / 1.8) = 28
    np.testing.assert_array_equal(tile_windows(100, 50, (2, 2), 0.2),
                                  [[0, 0, 56, 28], [44, 0, 100, 28],
                                   [0, 22, 56, 50], [44, 22, 100, 50]])
    np.testing.assert_array_equal(tile_windows(7, 5, (1, 1), 0.0), [[0, 0, 7, 5]])
    # 2 rows x 3 columns: tiles ceil(100 / 2.6) = 39 wide, x0 = 0, round(31.2), round(62.4)
    np.testing.assert_array_equal(tile_windows(100, 50, (2, 3), 0.2),
                                  [[0, 0, 39, 28], [31, 0, 70, 28], [61, 0, 100, 28],
                                   [0, 22, 39, 50], [31, 22, 70, 50], [61, 22, 100, 50]])


@pytest.mark.parametrize(("width", "height", "tiles", "overlap"),
                         [(1024, 309, (2, 2), 0.2), (1024, 309, (2, 3), 0.2),
                          (1024, 320, (2, 4), 0.2), (1024, 768, (3, 3), 0.25),
                          (33, 17, (4, 4), 0.5)])
def test_tiles_cover_the_image(width: int, height: int, tiles: tuple[int, int],
                               overlap: float) -> None:
    windows = tile_windows(width, height, tiles, overlap)
    covered = np.zeros((height, width), int)
    for x0, y0, x1, y1 in windows.tolist():
        assert 0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height
        covered[y0:y1, x0:x1] += 1
    assert (covered >= 1).all()
    tw = windows[0, 2] - windows[0, 0]
    assert (windows[:, 2] - windows[:, 0] == tw).all()
    # horizontal neighbours share at least the overlap of a tile (rounded)
    shared = windows[0, 2] - windows[1, 0]
    assert shared >= np.floor(overlap * tw)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="tiles, overlap"):
        tile_windows(10, 10, (0, 2), 0.2)
    with pytest.raises(ValueError, match="tiles, overlap"):
        tile_windows(10, 10, (2, 2), 1.0)


def test_busiest_windows_hold_the_highest_cells() -> None:
    grid = Grid((100.0, 50.0), (5, 10))  # 10 x 10 px cells
    windows = tile_windows(100, 50, (2, 2), 0.2)  # [[0, 0, 56, 28], [44, 0, 100, 28], ...]
    loc = np.zeros((5, 10))
    loc[0, 0] = 0.3  # in the top-left tile only (centre 5, 5)
    loc[0, 9] = 0.5  # top-right only
    loc[4, 9] = 0.8  # bottom-right only
    np.testing.assert_array_equal(busiest_windows(windows, grid, loc, 2, 0.2), [3, 1])
    # then the top-left for (0, 0); the zero cells row by row: (3, 0) (centre 5, 35) is well
    # inside no chosen tile and chooses the bottom-left
    np.testing.assert_array_equal(busiest_windows(windows, grid, loc, 9, 0.2), [3, 1, 0, 2])
    # a cell of all four tiles (centre 55, 25) chooses the one it is deepest in: right of the
    # vertical overlap's middle, at the horizontal one's, so the top-right (first of the tie)
    loc[2, 5] = 0.8
    np.testing.assert_array_equal(busiest_windows(windows, grid, loc, 4, 0.2), [1, 3, 0, 2])
    outside = np.array([[200.0, 0.0, 300.0, 10.0], [0.0, 0.0, 10.0, 10.0]])
    np.testing.assert_array_equal(busiest_windows(outside, grid, loc, 2, 0.2), [1])
