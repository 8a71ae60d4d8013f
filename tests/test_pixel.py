"""Pixel-level metrics and pair ground truth: hand-worked cases and a brute-force oracle on real
CDnet labels."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.core.grid import Grid
from objchange.eval.ground_truth import box_pixels, cell_truth, pixel_truth
from objchange.eval.metrics import MeanAP, Metrics
from objchange.eval.pixel import (
    CellPixels,
    PixelF1,
    PixelMetrics,
    best_f1,
    merge,
    pixel_cells,
    pixel_counts,
)
from objchange.eval.protocol import change_cells_from_mask
from objchange.io.manifest import load_manifest, pair_record, write_manifest


def test_pixel_cells_by_centre_on_fractional_edges() -> None:
    # 5 px wide, 2 cells: edges 0, 2.5, 5. Centres 0.5, 1.5 -> cell 0; 2.5 (on the edge,
    # half-open cells), 3.5, 4.5 -> cell 1. 3 px high, 3 cells: one row each.
    cells = pixel_cells((5, 3), (3, 2))
    assert cells.tolist() == [[0, 0, 1, 1, 1], [2, 2, 3, 3, 3], [4, 4, 5, 5, 5]]


def test_best_f1_hand_worked() -> None:
    # 4 x 4 image, 2 x 2 grid of 2 x 2 cells.
    loc = np.array([[0.9, 0.1], [0.5, 0.5]])
    change = np.zeros((4, 4), bool)
    change[0:2, 0:2] = True         # cell (0, 0): 4 change pixels
    change[2, 0] = True             # cell (1, 0): 1 change pixel, 3 not
    valid = np.ones((4, 4), bool)
    valid[3, 2:4] = False           # two don't-care pixels in cell (1, 1): 2 valid no-change
    counts = pixel_counts(loc, change, valid)
    assert counts.values.tolist() == [0.1, 0.5, 0.9]
    assert counts.positives.tolist() == [0, 1, 4] and counts.negatives.tolist() == [4, 5, 0]
    # t = 0.9: TP 4, FP 0, FN 1 -> F1 8/9; t = 0.5: TP 5, FP 5 -> 10/15; t = 0.1: 10/19.
    s = best_f1(counts)
    assert s is not None
    assert (s.F1, s.precision, s.recall, s.IoU, s.threshold) == pytest.approx(
        (8 / 9, 1.0, 4 / 5, 4 / 5, 0.9))
    # Ties in F1 go to the highest threshold: one change pixel, LOC flat -> a single point.
    one = np.zeros((4, 4), bool)
    one[0, 0] = True
    s1 = best_f1(pixel_counts(np.array([[0.3, 0.3], [0.3, 0.3]]), one))
    assert s1 is not None and s1.threshold == 0.3 and pytest.approx(2 / 17) == s1.F1
    assert best_f1(pixel_counts(loc, np.zeros((4, 4), bool))) is None
    # Equal F1 at two thresholds: cell (0, 0) holds 1 change pixel (t = 0.9: TP 1, FN 1 ->
    # 2/3), cell (0, 1) 1 change and 2 no-change (t = 0.5: TP 2, FP 2 -> 4/6); the rest is
    # don't care. The higher threshold wins.
    tie_change = np.zeros((4, 4), bool)
    tie_change[0, 0] = tie_change[0, 2] = True
    tie_valid = np.zeros((4, 4), bool)
    tie_valid[0, 0] = True
    tie_valid[0:2, 2] = tie_valid[0, 3] = True
    tied = best_f1(pixel_counts(np.array([[0.9, 0.5], [0.1, 0.1]]), tie_change, tie_valid))
    assert tied is not None and tied.threshold == 0.9 and pytest.approx(2 / 3) == tied.F1


def test_bad_inputs_name_the_argument() -> None:
    with pytest.raises(TypeError, match="change: expected an"):
        pixel_counts(np.zeros((2, 2)), np.zeros((4, 4)))
    with pytest.raises(ValueError, match="valid: expected a bool array"):
        pixel_counts(np.zeros((2, 2)), np.zeros((4, 4), bool), np.ones((3, 4), bool))
    with pytest.raises(ValueError, match="loc: expected finite"):
        pixel_counts(np.full((2, 2), np.nan), np.zeros((4, 4), bool))
    acc = PixelF1()
    acc.update("a", np.zeros((2, 2)), np.zeros((4, 4), bool))
    with pytest.raises(ValueError, match="pair_id"):
        acc.update("a", np.zeros((2, 2)), np.zeros((4, 4), bool))


# ---------------------------------------------------------------- brute force, real labels


def loc_image(loc: np.ndarray, height: int, width: int) -> np.ndarray:
    """Per-pixel LOC, cell by cell: a pixel takes the cell whose box holds its centre."""
    grid = Grid((float(width), float(height)), loc.shape)
    out = np.full((height, width), np.nan)
    xs, ys = np.arange(width) + 0.5, np.arange(height) + 0.5
    for k, (x1, y1, x2, y2) in enumerate(grid.cell_boxes()):
        out[np.ix_((ys >= y1) & (ys < y2), (xs >= x1) & (xs < x2))] = loc.flat[k]
    assert not np.isnan(out).any()
    return out


def brute_scores(pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[dict[str, float],
                                                                                  float]:
    """Set-level best F1 over every candidate threshold by thresholding every pixel, and the
    mean of each pair's own best F1."""
    images = [(loc_image(loc, *c.shape), c, v) for loc, c, v in pairs]

    def f1_at(items: list[tuple[np.ndarray, np.ndarray, np.ndarray]], t: float) -> tuple[
            float, int, int, int]:
        tp = fp = fn = 0
        for img, c, v in items:
            pred = img >= t
            tp += int((pred & c & v).sum())
            fp += int((pred & ~c & v).sum())
            fn += int((~pred & c & v).sum())
        return 2 * tp / (2 * tp + fp + fn), tp, fp, fn

    def best(items: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[float, float]:
        candidates = sorted({float(x) for img, _, v in items for x in img[v]}, reverse=True)
        scored = [(f1_at(items, t)[0], t) for t in candidates]
        top = max(f for f, _ in scored)
        return top, next(t for f, t in scored if f == top)     # highest threshold among ties

    f1, threshold = best(images)
    _, tp, fp, fn = f1_at(images, threshold)
    overall = {"F1": f1, "precision": tp / (tp + fp), "recall": tp / (tp + fn),
               "IoU": tp / (tp + fp + fn), "threshold": threshold}
    own = [best([item])[0] for item in images if (item[1] & item[2]).any()]
    return overall, float(np.mean(own))


def test_pixel_metrics_match_brute_force_on_real_cdnet_labels(
    shared_dir: Path, rng: np.random.Generator
) -> None:
    folder = shared_dir / "data/cdnet2014/baseline/pedestrians/groundtruth"
    pairs = []
    for frame, shape in ((480, (7, 11)), (700, (5, 5)), (900, (8, 12)), (1090, (3, 4)),
                         (320, (6, 9))):
        labels = np.asarray(Image.open(folder / f"gt{frame:06d}.png"))
        change, valid = labels == 255, ~np.isin(labels, (85, 170))
        # An informative LOC: each cell's change fraction plus noise, rounded (ties).
        cell = pixel_cells((labels.shape[1], labels.shape[0]), shape)
        frac = np.bincount(cell.ravel(), weights=change.ravel(), minlength=shape[0] * shape[1])
        frac /= np.bincount(cell.ravel(), minlength=shape[0] * shape[1])
        loc = np.round(frac.reshape(shape) + rng.normal(0, 0.15, shape), 1)
        pairs.append((loc, change, valid))
    assert sum(int((c & v).sum()) for _, c, v in pairs) > 1000
    assert any(int((c & v).sum()) == 0 for _, c, v in pairs)   # a pair without change counts
    assert sum(int((~v).sum()) for _, _, v in pairs) > 100     # real don't-care pixels
    acc = PixelF1()
    for k, (loc, change, valid) in enumerate(pairs):
        acc.update(f"p{k}", loc, change, valid)
    got = acc.compute()
    want, per_image = brute_scores(pairs)
    assert got.best is not None and got.best.as_dict() == pytest.approx(want)
    assert got.f1_per_image == pytest.approx(per_image)
    # Merging two accumulators gives exactly the same counts and metrics.
    first, second = PixelF1(), PixelF1()
    for k, (loc, change, valid) in enumerate(pairs):
        (first if k < 2 else second).update(f"p{k}", loc, change, valid)
    first.merge(second)
    assert first.compute() == got
    merged = merge(acc.per_pair.values())
    assert merged.positives.sum() == sum(int((c & v).sum()) for _, c, v in pairs)
    assert merged.negatives.sum() == sum(int((~c & v).sum()) for _, c, v in pairs)


def test_no_change_anywhere_is_undefined() -> None:
    acc = PixelF1()
    acc.update("a", np.ones((2, 2)), np.zeros((4, 4), bool))
    assert acc.compute() == PixelMetrics(None, None)
    assert acc.compute().to_json() == {"pixel": None, "F1_per_image": None,
                                       "pixel_source": "loc"}


def test_metrics_json_round_trip_with_pixel_metrics(rng: np.random.Generator) -> None:
    cells, pixels = MeanAP(), PixelF1()
    for k in range(3):
        change = rng.random((8, 12)) < 0.3
        loc = np.round(rng.random((2, 3)), 1)
        cells.update(f"p{k}", loc, change_cells_from_mask(change, (2, 3)))
        pixels.update(f"p{k}", loc, change)
    metrics = cells.compute().with_pixel(pixels.compute())
    entry = metrics.to_json()
    assert set(entry["pixel"]) == {"F1", "precision", "recall", "IoU", "threshold"}
    assert Metrics.from_json(entry) == metrics
    assert pickle.loads(pickle.dumps(metrics)) == metrics       # worker processes
    assert metrics.table_row()["F1"] == entry["pixel"]["F1"]
    assert metrics.table_row()["F1/img"] == entry["F1_per_image"]
    old = {k: v for k, v in entry.items() if k not in ("pixel", "F1_per_image")}
    assert Metrics.from_json(old).pixel == PixelMetrics()        # files from before
    with pytest.raises(ValueError, match=r"m\['pixel'\]: expected null or an object"):
        Metrics.from_json({**entry, "pixel": {"F1": 1}}, name="m")
    with pytest.raises(ValueError, match=r"m\['pixel.IoU'\]: expected a number"):
        Metrics.from_json({**entry, "pixel": {**entry["pixel"], "IoU": None}}, name="m")


# ---------------------------------------------------------------- pair ground truth


def test_pixel_and_cell_truth_of_a_pair_with_dont_care(tmp_path: Path) -> None:
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(tmp_path / "img.png")
    change = np.zeros((4, 4), np.uint8)
    change[0:2, 0:2] = 255
    change[3, 3] = 255                                  # also don't care: don't care wins
    dont_care = np.zeros((4, 4), np.uint8)
    dont_care[0:2, 2:4] = 1                             # cell (0, 1): all don't care
    dont_care[2:4, 0] = 1                               # cell (1, 0): half
    dont_care[3, 3] = 1                                 # cell (1, 1): a quarter
    Image.fromarray(change).save(tmp_path / "change.png")
    Image.fromarray(dont_care).save(tmp_path / "ignore.png")
    img = tmp_path / "img.png"
    write_manifest(tmp_path / "m.json", [
        pair_record("m", img, img, [], base=tmp_path, change_mask=tmp_path / "change.png",
                    ignore_mask=tmp_path / "ignore.png"),
        pair_record("b", img, img, [[0.6, 0, 2, 1.5]], base=tmp_path),
    ])
    masked, boxed = load_manifest(tmp_path / "m.json").pairs
    truth = pixel_truth(masked)
    assert truth.dont_care is not None and truth.valid is not None
    assert truth.change.sum() == 4 and not truth.change[3, 3]
    assert (truth.valid == (dont_care == 0)).all()
    cells, valid = cell_truth(masked, truth, (2, 2))
    assert cells.tolist() == [[True, False], [False, False]]
    assert valid is not None and valid.tolist() == [[True, False], [False, True]]
    # A box pair: pixels whose centre is inside the half-open box (centre x 0.5 < 0.6 is out,
    # centre y 1.5 = y2 is out); cells from the exact box coverage.
    btruth = pixel_truth(boxed)
    assert btruth.dont_care is None and btruth.valid is None
    assert btruth.change.astype(int).tolist() == [[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0],
                                                  [0, 0, 0, 0]]
    assert (box_pixels(boxed.changes, 4, 4) == btruth.change).all()
    bcells, bvalid = cell_truth(boxed, btruth, (2, 2))
    assert bcells.tolist() == [[True, False], [False, False]] and bvalid is None


def test_cell_pixels_counted_once_serve_every_grid_of_that_shape(
        rng: np.random.Generator) -> None:
    change = rng.random((37, 53)) > 0.7
    valid = rng.random((37, 53)) > 0.1
    cells = CellPixels.of(change, valid, (5, 7))
    for _ in range(3):  # the methods of a pair: other LOC values, the same truth
        loc = rng.integers(0, 4, (5, 7)).astype(np.float64)
        got, want = cells.counts(loc), pixel_counts(loc, change, valid)
        for name in ("values", "positives", "negatives"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    with pytest.raises(ValueError, match=r"loc: expected a grid of shape \(5, 7\), got \(5, 6\)"):
        cells.counts(np.zeros((5, 6)))


def test_pixel_level_maps_match_brute_force_and_score_from_their_folder(
        tmp_path: Path, rng: np.random.Generator) -> None:
    """A pixel-level map: every pixel its own value (brute force over thresholds), don't-care
    pixels excluded; scoring a folder of maps beside the grids gives those metrics, says so,
    and leaves the cell metrics alone."""
    from objchange.eval.pixel import map_counts
    from objchange.eval.scoring import score_prediction_sets

    shape = (24, 40)
    img = tmp_path / "img.png"
    Image.fromarray(np.zeros((*shape, 3), np.uint8)).save(img)
    records, pairs = [], []
    for k in range(3):
        change = np.zeros(shape, bool)
        change[4 + k:15, 6:20 + 3 * k] = True
        valid = rng.random(shape) > 0.1
        values = np.round(change + rng.normal(0, 0.4, shape), 1).astype(np.float16)
        Image.fromarray(change.astype(np.uint8) * 255).save(tmp_path / f"c{k}.png")
        Image.fromarray((~valid).astype(np.uint8)).save(tmp_path / f"i{k}.png")
        records.append(pair_record(f"p{k}", img, img, [], base=tmp_path,
                                   change_mask=tmp_path / f"c{k}.png",
                                   ignore_mask=tmp_path / f"i{k}.png"))
        pairs.append((values.astype(np.float64), change & valid, valid))
        for folder, array in (("grids", rng.random((3, 5)).astype(np.float32)),
                              ("maps", values)):
            (tmp_path / folder).mkdir(exist_ok=True)
            np.save(tmp_path / folder / f"p{k}.npy", array)
    acc = PixelF1(source="loc_pixels")
    for k, (values, change, valid) in enumerate(pairs):
        acc.update_counts(f"p{k}", map_counts(values, change, valid))
    want, per_image = brute_scores(pairs)
    got = acc.compute()
    assert got.best is not None and got.best.as_dict() == pytest.approx(want)
    assert got.f1_per_image == pytest.approx(per_image)
    manifest = load_manifest(write_manifest(tmp_path / "m.json", records))
    plain = score_prediction_sets(manifest, {"m": tmp_path / "grids"})["m"]
    scored = score_prediction_sets(manifest, {"m": tmp_path / "grids"},
                                   pixel_folders={"m": tmp_path / "maps"})["m"]
    assert scored.pixel == got and scored.to_json()["pixel_source"] == "loc_pixels"
    assert plain.pixel.source == "loc" and plain.pixel != scored.pixel
    assert scored.mean_ap == plain.mean_ap and scored.per_pair == plain.per_pair
    assert Metrics.from_json(scored.to_json()).pixel == scored.pixel
    np.save(tmp_path / "maps" / "p1.npy", np.zeros((3, 5), np.float16))
    with pytest.raises(ValueError, match=r"pair 'p1': expected a pixel-level map of the "
                                         r"query's shape \(24, 40\), got \(3, 5\)"):
        score_prediction_sets(manifest, {"m": tmp_path / "grids"},
                              pixel_folders={"m": tmp_path / "maps"})
    with pytest.raises(ValueError, match="pixel_folders: expected names among"):
        score_prediction_sets(manifest, {"m": tmp_path / "grids"},
                              pixel_folders={"x": tmp_path / "maps"})
    with pytest.raises(ValueError, match="change: expected a bool mask of the map's shape"):
        map_counts(np.zeros(shape), np.zeros((3, 5), bool))
