"""The pixel-level change map: the guided filter against a brute-force reference, the map
following an image edge that cuts a cell, and the refinement's contract."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.core.boxes import Boxes
from objchange.core.prepare import prepare_image
from objchange.core.refine import (
    RefineOptions,
    box_mean,
    guided_filter,
    refine_loc,
    upsample_cells,
)
from objchange.detector import query_pixel_map
from objchange.render.outputs import detection_files, write_detection
from objchange.result import ChangeResult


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


def _result(loc: np.ndarray, size: tuple[int, int], loc_pixels: np.ndarray | None
            ) -> ChangeResult:
    boxes = Boxes.create(np.zeros((0, 4), np.float32), source="grid").with_data(
        loc=np.zeros(0, np.float32))
    return ChangeResult("m", loc.astype(np.float32), boxes, size, size, size,
                        loc_pixels=loc_pixels)


def test_pixel_mask_cuts_the_map_at_the_top_cells_threshold() -> None:
    loc = np.array([[0.0, 0.2], [0.9, 0.5]], np.float32)
    values = np.zeros((4, 6), np.float32)
    values[0, 0], values[1, 4], values[3, 5] = 0.95, 0.9, 0.89
    result = _result(loc, (6, 4), values)
    # top 25 %: the one cell of LOC 0.9, so pixels >= 0.9
    mask = result.pixel_mask(top=0.25)
    assert mask is not None and mask.shape == (4, 6)
    assert np.argwhere(mask).tolist() == [[0, 0], [1, 4]]
    assert _result(loc, (6, 4), None).pixel_mask() is None
    none = _result(np.zeros((2, 2)), (6, 4), np.zeros((4, 6), np.float32)).pixel_mask(top=0.5)
    assert none is not None and not none.any()  # LOC 0 everywhere: no evidence, no change
    with pytest.raises(ValueError, match=r"loc_pixels: expected an \(H, W\) map of the query's "
                                         r"shape \(4, 6\), got \(6, 4\)"):
        _result(loc, (6, 4), np.zeros((6, 4), np.float32))


def test_detection_files_write_the_map_and_its_mask(tmp_path: Path) -> None:
    loc = np.array([[0.0, 0.2], [0.9, 0.5]], np.float32)
    values = np.zeros((4, 6), np.float32)
    values[3, 1:3] = 0.9
    result = _result(loc, (6, 4), values)
    files = detection_files(result, None, None, top=0.25)
    assert set(files) == {"loc.npy", "loc_pixels.npy", "mask.png"}
    np.testing.assert_array_equal(np.load(io.BytesIO(files["loc_pixels.npy"])), values)
    mask = np.asarray(Image.open(io.BytesIO(files["mask.png"])))
    assert np.argwhere(mask == 255).tolist() == [[3, 1], [3, 2]]  # not the cell's 2 x 3 block
    paths, _ = write_detection(result, None, None, tmp_path / "out", top=0.25)
    saved = json.loads(paths["result.json"].read_text())
    assert saved["loc_pixels"] == "loc_pixels.npy" and saved["mask"] == "loc_pixels"
    plain = detection_files(_result(loc, (6, 4), None), None, None, top=0.25)
    assert "loc_pixels.npy" not in plain
    block = np.asarray(Image.open(io.BytesIO(plain["mask.png"])))
    assert np.argwhere(block == 255).tolist() == [[2, 0], [2, 1], [2, 2], [3, 0], [3, 1], [3, 2]]


@pytest.mark.parametrize("size", [(100, 60), (1500, 600)])
def test_query_pixel_map_is_in_query_pixels(rng: np.random.Generator,
                                            size: tuple[int, int]) -> None:
    """A small query is refined at its own pixels, a large one at its working image; the map
    is in the query's pixels either way and follows the cells' LOC."""
    image = np.zeros((size[1], size[0], 3), np.uint8)
    image[:, size[0] // 2:] = 255
    query = prepare_image(image, long_side=256)
    loc = np.zeros((query.working_size[1] // 32, query.working_size[0] // 32), np.float32)
    loc[:, loc.shape[1] // 2:] = 1.0
    values = query_pixel_map(loc, query, RefineOptions())
    assert values.shape == (size[1], size[0]) and values.dtype == np.float32
    half = size[0] // 2
    assert values[:, : half - 2].max() < 0.5 < values[:, half + 2:].min()
    assert values[:, :5].max() < 0.02 and values[:, -5:].min() > 0.98
