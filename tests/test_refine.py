"""The pixel-level change map: the guided filter against a brute-force reference, the map
following an image edge that cuts a cell, and the refinement's contract."""

from __future__ import annotations

import numpy as np
import pytest

from objchange.core.refine import (
    RefineOptions,
    box_mean,
    guided_filter,
    refine_loc,
    upsample_cells,
)


def brute_guided_filter(guide: np.ndarray, src: np.ndarray, radius: int,
                        eps: float) -> np.ndarray:
    """He et al.'s guided filter written out: a ridge fit per window (clipped to the image),
    then every pixel's output averaged over the windows that contain it."""
    g = guide[..., None] if guide.ndim == 2 else guide
    h, w, c = g.shape
    a = np.zeros((h, w, c))
    b = np.zeros((h, w))
    for y in range(h):
        for x in range(w):
            ys = slice(max(0, y - radius), min(h, y + radius + 1))
            xs = slice(max(0, x - radius), min(w, x + radius + 1))
            window = g[ys, xs].reshape(-1, c).astype(np.float64)
            target = src[ys, xs].reshape(-1).astype(np.float64)
            mu, pm = window.mean(0), target.mean()
            cov = (window - mu).T @ (window - mu) / len(window)
            a[y, x] = np.linalg.solve(cov + eps * np.eye(c), (window - mu).T @ (target - pm)
                                      / len(window))
            b[y, x] = pm - a[y, x] @ mu
    out = np.zeros((h, w))
    for y in range(h):
        for x in range(w):
            ys = slice(max(0, y - radius), min(h, y + radius + 1))
            xs = slice(max(0, x - radius), min(w, x + radius + 1))
            out[y, x] = a[ys, xs].reshape(-1, c).mean(0) @ g[y, x] + b[ys, xs].mean()
    return out


@pytest.mark.parametrize("channels", [1, 3])
def test_guided_filter_matches_brute_force(rng: np.random.Generator, channels: int) -> None:
    guide = rng.random((13, 17, channels)).astype(np.float32)
    guide = guide[..., 0] if channels == 1 else guide
    src = rng.random((13, 17)).astype(np.float32)
    got = guided_filter(guide, src, radius=3, eps=0.01)
    np.testing.assert_allclose(got, brute_guided_filter(guide, src, 3, 0.01), atol=2e-4)


def test_box_mean_is_the_clipped_window_mean(rng: np.random.Generator) -> None:
    values = rng.random((6, 9, 2)).astype(np.float32)
    got = box_mean(values, 2)
    assert got.shape == values.shape
    np.testing.assert_allclose(got[0, 0], values[:3, :3].reshape(-1, 2).mean(0), rtol=1e-5)
    np.testing.assert_allclose(got[3, 4], values[1:6, 2:7].reshape(-1, 2).mean(0), rtol=1e-5)


def test_flat_guide_makes_it_a_mean_of_box_means(rng: np.random.Generator) -> None:
    """Worked case: a constant guide has no variance, so a = 0 and every window's b is the mean
    of the source: the output is the box mean of the box mean."""
    src = rng.random((10, 12)).astype(np.float32)
    got = guided_filter(np.full((10, 12), 0.5, np.float32), src, radius=2, eps=1e-3)
    np.testing.assert_allclose(got, box_mean(box_mean(src, 2), 2), atol=1e-5)


def test_upsampled_cells_interpolate_between_cell_centres() -> None:
    rows, cols = np.mgrid[0:3, 0:4]
    loc = (3.0 * rows + cols).astype(np.float32)  # linear: bilinear interpolation is exact
    up = upsample_cells(loc, (128, 48))  # cells 32 x 16 px
    assert up.shape == (48, 128)
    r, c = np.mgrid[0:48, 0:128]
    # a pixel centre (c + 0.5, r + 0.5) in cell units, measured from the first cell's centre
    i, j = (r + 0.5) / 16 - 0.5, (c + 0.5) / 32 - 0.5
    inside = (i >= 0) & (i <= 2) & (j >= 0) & (j <= 3)
    np.testing.assert_allclose(up[inside], (3 * i + j)[inside], atol=1e-4)
    assert up[0, 0] == 0.0 and up[-1, -1] == 9.0  # beyond the outer centres: the corner cells


def test_refined_map_follows_an_edge_inside_a_cell() -> None:
    """A change whose boundary (an image edge at x = 40) cuts the second cell: the staircase
    mask of the cells is off by 8 columns, the refined map's is much closer."""
    image = np.zeros((64, 128, 3), np.uint8)
    image[:, 40:] = (200, 180, 160)
    loc = np.array([[0.0, 1.0, 1.0, 1.0]] * 2, np.float32)
    refined = refine_loc(loc, image, RefineOptions(detail=0))
    assert refined.shape == (64, 128) and refined.dtype == np.float32
    assert refined.min() >= 0.0 and refined.max() <= 1.0
    truth = np.zeros((64, 128), bool)
    truth[:, 40:] = True
    cells_wrong = (upsample_cells(loc, (128, 64)) >= 0.5) != truth
    refined_wrong = (refined >= 0.5) != truth
    assert cells_wrong.sum() >= 64 * 8
    assert refined_wrong.sum() <= cells_wrong.sum() / 4
    # the map is flat on each side away from the edge and steps up across it
    assert refined[:, :30].max() < 0.35 and refined[:, 48:].min() > 0.9


def test_refined_map_of_a_flat_grid_is_flat(rng: np.random.Generator) -> None:
    image = (rng.random((96, 160, 3)) * 255).astype(np.uint8)
    refined = refine_loc(np.full((3, 5), 0.25, np.float32), image)
    np.testing.assert_allclose(refined, 0.25, atol=1e-5)


def test_fast_filter_is_close_to_the_exact_one(rng: np.random.Generator) -> None:
    image = np.zeros((96, 192, 3), np.uint8)
    image[20:70, 50:130] = (90, 200, 40)
    image += (rng.random(image.shape) * 20).astype(np.uint8)
    loc = rng.random((3, 6)).astype(np.float32)
    exact = refine_loc(loc, image, RefineOptions(detail=0))
    fast = refine_loc(loc, image, RefineOptions(detail=8))
    assert np.abs(exact - fast).mean() < 0.05 * float(loc.max() - loc.min())


def test_bad_arguments_are_named() -> None:
    image = np.zeros((64, 64, 3), np.uint8)
    with pytest.raises(ValueError, match="radius"):
        RefineOptions(radius=0)
    with pytest.raises(ValueError, match="detail"):
        RefineOptions(detail=0.5)
    with pytest.raises(ValueError, match="eps"):
        RefineOptions(eps=float("nan"))
    with pytest.raises(ValueError, match="loc"):
        refine_loc(np.full((2, 2), np.nan, np.float32), image)
    with pytest.raises(ValueError, match="image"):
        refine_loc(np.zeros((2, 2), np.float32), image[..., 0])
    with pytest.raises(ValueError, match="guide, src"):
        guided_filter(np.zeros((4, 4)), np.zeros((4, 5)), radius=1, eps=0.1)
