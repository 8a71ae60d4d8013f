from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from objchange.core.grid import Grid
from objchange.eval.metrics import MeanAP, Metrics, summarize
from objchange.eval.protocol import (
    PairScores,
    change_cells,
    change_cells_from_mask,
    interpolated_ap,
    mask_fractions,
    pair_scores,
    precision_recall,
    valid_cells,
)


def voc07_ap(rec: np.ndarray, prec: np.ndarray) -> float:
    """The classic PASCAL VOC devkit ``voc_ap(rec, prec, use_07_metric=True)``, as published."""
    ap = 0.0
    for t in np.arange(0.0, 1.1, 0.1):
        p = 0.0 if np.sum(rec >= t) == 0 else float(np.max(prec[rec >= t]))
        ap += p / 11.0
    return ap


def test_perfect_grid_has_ap_one() -> None:
    truth = np.array([[True, False, False], [False, True, False]])
    loc = np.where(truth, 1.5, 0.2) + np.arange(6).reshape(2, 3) * 0.01
    assert interpolated_ap(precision_recall(loc, truth)) == 1.0


def test_ties_enter_together_hand_worked() -> None:
    loc = np.array([[0.9, 0.5], [0.5, 0.1]])
    truth = np.array([[True, False], [True, False]])
    curve = precision_recall(loc, truth)
    assert curve.thresholds.tolist() == [0.9, 0.5, 0.1]
    assert curve.true_positives.tolist() == [1, 2, 2]
    assert curve.predicted.tolist() == [1, 3, 4]
    np.testing.assert_allclose(curve.precision, [1, 2 / 3, 0.5])
    np.testing.assert_allclose(curve.recall, [0.5, 1, 1])
    # Levels 0..0.5 reach precision 1, levels 0.6..1.0 reach 2/3.
    scores = pair_scores(loc, truth)
    assert scores.ap == pytest.approx((6 * 1 + 5 * 2 / 3) / 11)
    assert scores.ap_at[100] == scores.ap
    assert scores.ap_at[10] == 1.0 and scores.ap_at[20] == 1.0 and scores.ap_at[50] == 1.0


def test_all_equal_grid_is_one_point() -> None:
    truth = np.zeros((2, 2), bool)
    truth[0, 1] = True
    curve = precision_recall(np.full((2, 2), 0.3), truth)
    assert curve.predicted.tolist() == [4] and curve.true_positives.tolist() == [1]
    assert interpolated_ap(curve) == pytest.approx(0.25)


def test_no_change_cells_is_undefined_and_excluded() -> None:
    assert interpolated_ap(precision_recall(np.ones((2, 2)), np.zeros((2, 2), bool))) is None
    acc = MeanAP()
    acc.update("none", np.ones((2, 2)), np.zeros((2, 2), bool))
    acc.update("half", np.array([[1.0, 0.0]]), np.array([[True, False]]))
    metrics = acc.compute()
    assert metrics.mean_ap == 1.0
    assert metrics.per_pair == {"none": None, "half": 1.0}
    acc.reset()
    assert acc.compute().mean_ap is None


def test_merge_equals_one_accumulator_and_json_round_trips(rng: np.random.Generator) -> None:
    pairs = [(f"p{k}", rng.random((3, 4)), rng.random((3, 4)) > 0.6) for k in range(6)]
    whole, left, right = MeanAP(), MeanAP(), MeanAP()
    for k, (pid, loc, truth) in enumerate(pairs):
        whole.update(pid, loc, truth)
        (left if k % 2 else right).update(pid, loc, truth)
    left.merge(right)
    assert left.compute().columns() == pytest.approx(whole.compute().columns())
    assert left.compute().per_pair == pytest.approx(whole.compute().per_pair)
    with pytest.raises(ValueError, match="new pair ids"):
        left.merge(right)
    metrics = whole.compute()
    assert Metrics.from_json(metrics.to_json()) == metrics
    assert list(metrics.to_json()) == ["mAP", "mAP@10", "mAP@20", "mAP@50", "mAP@100", "per_pair",
                                       "pixel", "F1_per_image", "pixel_source"]
    with pytest.raises(ValueError, match=r"m\['mAP'\]: expected a number"):
        Metrics.from_json({**metrics.to_json(), "mAP": "0.5"}, name="m")


def test_exact_recall_levels_differ_from_voc07_hand_worked() -> None:
    # 20 cells, 10 change cells: 3 changes first (P 1, R 0.3), 3 non-changes, then 7 changes.
    gt = np.array([1, 1, 1, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0], bool)
    loc = np.linspace(1.0, 0.0, 20)
    curve = precision_recall(loc.reshape(4, 5), gt.reshape(4, 5))
    ours = interpolated_ap(curve)
    voc = voc07_ap(curve.recall, curve.precision)
    # Ours: levels 0, .1, .2, .3 reach precision 1 (recall exactly 0.3 counts), the other 7
    # reach 10/13. VOC07's level 0.30000000000000004 misses recall 0.3, so only 3 levels reach 1.
    assert ours == pytest.approx((4 * 1 + 7 * 10 / 13) / 11)
    assert voc == pytest.approx((3 * 1 + 8 * 10 / 13) / 11)
    assert ours - voc == pytest.approx((1 - 10 / 13) / 11)


@pytest.mark.parametrize("n_pos", [1, 3, 7, 9])
def test_agrees_with_voc07_when_no_recall_hits_a_float_level(rng: np.random.Generator,
                                                             n_pos: int) -> None:
    # With n_pos in {1, 3, 7, 9}, no recall j / n_pos equals 0.3, 0.6 or 0.7, the three levels
    # np.arange(0, 1.1, 0.1) gets wrong, so both computations must agree.
    for _ in range(20):
        truth = np.zeros(30, bool)
        truth[rng.choice(30, n_pos, replace=False)] = True
        loc = rng.integers(0, 8, 30).astype(float)  # many ties
        curve = precision_recall(loc.reshape(5, 6), truth.reshape(5, 6))
        assert interpolated_ap(curve) == pytest.approx(voc07_ap(curve.recall, curve.precision))


def test_recall_limited_ap_hand_worked() -> None:
    # Change cell ranked 2nd of 4 (1 change): single point after the first 2 cells has P 1/2.
    truth = np.array([[False, True, False, False]])
    loc = np.array([[0.9, 0.8, 0.2, 0.1]])
    scores = pair_scores(loc, truth)
    assert scores.ap == pytest.approx(0.5)
    assert scores.ap_at[10] == pytest.approx(0.5)


def test_summarize_means_over_defined_pairs() -> None:
    per_pair = {
        "a": PairScores(0.5, {10: 1.0, 20: 1.0, 50: 0.8, 100: 0.5}),
        "b": PairScores(None, {10: None, 20: None, 50: None, 100: None}),
        "c": PairScores(0.25, {10: 0.5, 20: 0.5, 50: 0.4, 100: 0.25}),
    }
    m = summarize(per_pair).columns()
    assert m["mAP"] == pytest.approx(0.375) and m["mAP@10"] == pytest.approx(0.75)
    assert m["mAP@50"] == pytest.approx(0.6) and m["mAP@100"] == pytest.approx(0.375)


def test_bad_inputs_name_the_argument() -> None:
    with pytest.raises(ValueError, match=r"loc: expected the ground-truth shape \(2, 2\)"):
        precision_recall(np.ones((2, 3)), np.zeros((2, 2), bool))
    with pytest.raises(TypeError, match="truth: expected a bool array"):
        precision_recall(np.ones((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        precision_recall(np.full((1, 1), np.nan), np.ones((1, 1), bool))
    with pytest.raises(ValueError, match="pair_id"):
        acc = MeanAP()
        acc.update("x", np.ones((1, 1)), np.ones((1, 1), bool))
        acc.update("x", np.ones((1, 1)), np.ones((1, 1), bool))


def test_change_cells_touching_edges_do_not_count() -> None:
    grid = Grid((128.0, 64.0), (2, 4))
    cells = change_cells([[32, 0, 64, 32]], grid)
    want = np.zeros((2, 4), bool)
    want[0, 1] = True
    np.testing.assert_array_equal(cells, want)
    # A sliver of positive area counts.
    assert change_cells([[63.5, 31.5, 64.5, 32.5]], grid).sum() == 4
    assert not change_cells(np.zeros((0, 4)), grid).any()


def test_change_cells_any_grid_shape_and_min_fraction() -> None:
    # A 100 x 50 image on a 3 x 4 grid: cells are 25 wide and 50/3 tall.
    grid = Grid((100.0, 50.0), (3, 4))
    box = [[0, 0, 30, 10]]
    np.testing.assert_array_equal(
        change_cells(box, grid),
        [[True, True, False, False], [False] * 4, [False] * 4],
    )
    # Cell (0, 1) is covered 5 x 10 of 25 x 50/3: 12 %.
    frac = 50 / (25 * 50 / 3)
    assert change_cells(box, grid, min_fraction=frac - 1e-9)[0, 1]
    assert not change_cells(box, grid, min_fraction=frac + 1e-9)[0, 1]
    with pytest.raises(ValueError, match="min_fraction"):
        change_cells(box, grid, min_fraction=1.0)


def test_mask_ground_truth_equals_boxes_for_pixel_aligned_boxes(rng: np.random.Generator) -> None:
    height, width = 50, 100
    boxes = []
    mask = np.zeros((height, width), bool)
    for _ in range(3):
        x1, y1 = rng.integers(0, 80), rng.integers(0, 40)
        x2, y2 = x1 + rng.integers(1, 20), y1 + rng.integers(1, 10)
        boxes.append([x1, y1, x2, y2])
        mask[y1:y2, x1:x2] = True
    for shape in [(3, 4), (5, 7), (2, 3)]:
        grid = Grid((float(width), float(height)), shape)
        for frac in (0.0, 0.1, 0.3):
            np.testing.assert_array_equal(
                change_cells_from_mask(mask, shape, min_fraction=frac),
                change_cells(boxes, grid, min_fraction=frac),
            )


# ---------------------------------------------------------------- don't care


def brute_ap(loc: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> float | None:
    """11-point AP from scratch over the valid cells: every threshold by counting, recall
    levels compared as fractions."""
    from fractions import Fraction

    n_pos = int((truth & valid).sum())
    if n_pos == 0:
        return None
    points = []
    for t in set(loc[valid].tolist()):
        predicted = valid & (loc >= t)
        tp = int((predicted & truth).sum())
        points.append((Fraction(tp, n_pos), Fraction(tp, int(predicted.sum()))))
    levels = [Fraction(k, 10) for k in range(11)]
    return float(sum(max([p for r, p in points if r >= lv], default=Fraction(0))
                     for lv in levels) / 11)


def test_valid_cells_hand_worked() -> None:
    # A 2 x 2 grid over a 4 x 4 image: the don't-care pixels cover cell (0, 1) fully, cell
    # (1, 0) exactly half, cell (1, 1) a quarter and cell (0, 0), a change cell, fully.
    dont_care = np.zeros((4, 4), bool)
    dont_care[0:2, 0:4] = True
    dont_care[2:4, 0] = True
    dont_care[2, 2] = True
    fractions = mask_fractions(dont_care, (2, 2))
    assert fractions.tolist() == [[1.0, 1.0], [0.5, 0.25]]
    truth = np.array([[True, False], [False, False]])
    assert valid_cells(truth, fractions).tolist() == [[True, False], [False, True]]
    with pytest.raises(ValueError, match="dont_care: expected the ground-truth shape"):
        valid_cells(truth, np.zeros((3, 3)))


def test_dont_care_cells_leave_the_pr_curve_hand_worked() -> None:
    loc = np.array([[0.2, 0.9], [0.8, 0.1]])
    truth = np.array([[True, False], [False, False]])
    # All cells: the change cell comes third (precision 1/3 at every recall level).
    assert pair_scores(loc, truth).ap == pytest.approx(1 / 3)
    # Cells (0, 1) and (1, 0) don't care: the change cell ranks first.
    valid = np.array([[True, False], [False, True]])
    curve = precision_recall(loc, truth, valid)
    assert curve.thresholds.tolist() == [0.2, 0.1]
    assert curve.true_positives.tolist() == [1, 1] and curve.predicted.tolist() == [1, 2]
    assert pair_scores(loc, truth, valid).ap == 1.0
    # Nothing valid but negatives: no AP.
    assert pair_scores(loc, truth, ~truth).ap is None
    with pytest.raises(ValueError, match="valid: expected a bool array"):
        precision_recall(loc, truth, np.ones((2, 2)))


def test_ap_with_valid_cells_matches_brute_force(rng: np.random.Generator) -> None:
    for _ in range(40):
        shape = (int(rng.integers(1, 6)), int(rng.integers(1, 7)))
        loc = np.round(rng.random(shape), 1)          # ties
        truth = rng.random(shape) < 0.3
        valid = truth | (rng.random(shape) < 0.7)
        got = pair_scores(loc, truth, valid).ap
        want = brute_ap(loc, truth, valid)
        assert (got is None and want is None) or got == pytest.approx(want)


def test_mask_ground_truth_has_no_round_off_cells(shared_dir: Path) -> None:
    """A real CDnet mask on a grid whose cell edges are fractional (360 px over 32 columns):
    exactly the cells some change pixel overlaps with positive area are change cells (the old
    integral-image lookup left ~1e-17 residues that made 64 far-away cells "change")."""
    from PIL import Image

    gt = shared_dir / "data" / "cdnet2014" / "baseline" / "pedestrians" / "groundtruth"
    mask = np.asarray(Image.open(gt / "gt000482.png")) == 255
    shape = (21, 32)
    truth = change_cells_from_mask(mask, shape)
    grid = Grid((360.0, 240.0), shape)
    xe, ye = grid.x_edges, grid.y_edges
    oracle = np.zeros(shape, bool)
    rows, cols = np.nonzero(mask)
    for i in range(shape[0]):
        for j in range(shape[1]):
            # pixel [c, c + 1) meets [xe[j], xe[j + 1]) with positive length iff these hold
            hit = (cols + 1 > xe[j]) & (cols < xe[j + 1]) & (rows + 1 > ye[i]) & (rows < ye[i + 1])
            oracle[i, j] = hit.any()
    np.testing.assert_array_equal(truth, oracle)
    assert 30 < oracle.sum() < 60
