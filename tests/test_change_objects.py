"""The object stage's maths: box evidence against a pixel-level oracle, regions of a hand-made
grid, the calibration file, and the change objects made from hand-made evidence."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from objchange.calibration import (
    FEATURES,
    NO_OBJECT_LOGIT,
    PAIR_FEATURES,
    Calibration,
    calibration_for,
)
from objchange.change_stage import SOFT_NMS_SIGMA, Evidence, changes_of
from objchange.core.change_objects import (
    ORIGINS,
    Candidates,
    box_means,
    candidate_features,
    region_boxes,
    ring_means,
)
from objchange.core.grid import Grid
from objchange.methods.registry import method_names


def pixel_mean(grid: Grid, values: np.ndarray, box: np.ndarray) -> float:
    """Oracle: paint every cell's value on a 4x-supersampled pixel raster, average the box."""
    s = 4
    w, h = int(grid.image_size[0]), int(grid.image_size[1])
    ys = (np.arange(h * s) + 0.5) / s
    xs = (np.arange(w * s) + 0.5) / s
    rows = np.searchsorted(grid.y_edges, ys, side="right") - 1
    cols = np.searchsorted(grid.x_edges, xs, side="right") - 1
    raster = values[rows][:, cols]
    inside = ((ys[:, None] >= box[1]) & (ys[:, None] < box[3])
              & (xs[None, :] >= box[0]) & (xs[None, :] < box[2]))
    return float(raster[inside].mean()) if inside.any() else 0.0


def test_box_means_match_pixel_oracle(rng: np.random.Generator) -> None:
    grid = Grid((96.0, 64.0), (4, 6))
    values = rng.uniform(0, 1, grid.shape)
    corners = rng.integers(-8, 104, (40, 2, 2)).astype(float) / 2
    boxes = np.concatenate([corners.min(axis=1), corners.max(axis=1) + 0.5], axis=1)
    got = box_means(grid, values, boxes)
    want = [pixel_mean(grid, values, b) for b in boxes]
    np.testing.assert_allclose(got, want, atol=1e-9)
    with pytest.raises(ValueError, match=r"values: expected the grid's shape \(4, 6\)"):
        box_means(grid, values[:2], boxes)


def test_ring_mean_hand_worked() -> None:
    grid = Grid((40.0, 40.0), (4, 4))  # 10 px cells
    values = np.zeros((4, 4))
    values[1:3, 1:3] = 1.0  # a 2 x 2 block in the middle
    ring = ring_means(grid, values, np.array([[10.0, 10.0, 30.0, 30.0]]))
    assert ring.tolist() == [0.0]  # the ring around the block is all zero
    values[0, 0] = 12.0  # one ring cell of the 12 in the 4 x 4 grown box
    assert ring_means(grid, values, np.array([[10.0, 10.0, 30.0, 30.0]])).tolist() == [1.0]


def test_region_boxes_hand_worked() -> None:
    grid = Grid((60.0, 40.0), (4, 6))  # 10 px cells
    loc = np.zeros((4, 6))
    loc[0, 0] = 1.0
    loc[1, 1] = 0.7  # diagonal neighbour: one 8-connected region at level 0.5
    loc[3, 5] = 0.6
    boxes = region_boxes(grid, loc, levels=(0.5, 0.9))
    assert boxes.tolist() == [[0, 0, 20, 20], [50, 30, 60, 40], [0, 0, 10, 10]]
    assert region_boxes(grid, np.zeros((4, 6))).shape == (0, 4)


def test_shipped_calibration_covers_every_method() -> None:
    for name in method_names():
        cal = calibration_for(name)
        assert len(cal.objects) == len(FEATURES) and len(cal.pair) == len(PAIR_FEATURES)
        assert 0.0 <= cal.threshold <= 1.0
    assert Calibration.from_json(calibration_for("aligned").to_json(), name="x") == \
        calibration_for("aligned")
    with pytest.raises(ValueError, match=r"x: expected objects \['bias'"):
        Calibration.from_json({"objects": {}}, name="x")
    with pytest.raises(ValueError, match="threshold: expected a value in"):
        Calibration((0.0,) * len(FEATURES), (0.0,) * len(PAIR_FEATURES), 1.5)


def hand_evidence() -> tuple[Evidence, Calibration]:
    """Three candidates in a 100 x 100 working query: a detector 'cat', a region overlapping
    it, and a reference 'person' mapped to another place."""
    grid = Grid((100.0, 100.0), (4, 4))
    loc = np.zeros((4, 4))
    loc[0:2, 0:2] = 1.0
    xyxy = np.array([[0, 0, 50, 50], [0, 0, 50, 45], [50, 50, 100, 100]], float)
    candidates = Candidates(
        xyxy=xyxy, own_xyxy=np.array([[0, 0, 50, 50], [0, 0, 50, 45], [40, 40, 90, 90]], float),
        origin=np.array([ORIGINS.index(o) for o in ("detector", "region", "reference")]),
        labels=("cat", None, "person"), own_loc=np.array([1.2, 0.0, 0.9]),
        pixel_inside=np.zeros(3), pixel_ring=np.zeros(3), detector_score=np.array([0.9, 0.0, 0.8]),
        cross_iou=np.array([0.0, 0.0, 0.0]), detector_iou=np.array([1.0, 0.9, 1.0]))
    features = candidate_features(candidates, grid, loc, loc, spread=0.0)
    # score = sigmoid(own_loc + detector_score - 1): the detector box beats the region.
    weights = [0.0] * len(FEATURES)
    weights[FEATURES.index("bias")] = -1.0
    weights[FEATURES.index("own_loc")] = 1.0
    weights[FEATURES.index("detector_score")] = 1.0
    return Evidence(candidates, features, 1.0), Calibration(tuple(weights),
                                                            (0.0, 1.0, 0.0, 0.0))


def test_changes_of_hand_made_evidence() -> None:
    evidence, cal = hand_evidence()
    changes = changes_of(evidence, cal, query_sizes=((100, 100), (200, 400)),
                         reference_sizes=((100, 100), (1000, 1000)))
    cat, person, region = changes.objects
    assert (cat.kind, cat.image, cat.label) == ("appeared", "query", "cat")
    assert cat.box == (0.0, 0.0, 100.0, 200.0)  # scaled to the query's 200 x 400 pixels
    assert cat.score == pytest.approx(1 / (1 + np.exp(-1.1)))
    assert (person.kind, person.image, person.label) == ("disappeared", "reference", "person")
    assert person.box == (400.0, 400.0, 900.0, 900.0)  # the reference's own box, scaled
    assert person.score == pytest.approx(1 / (1 + np.exp(-0.7)))
    # The region overlaps the cat (IoU 0.9): soft NMS keeps it last, its score decayed.
    assert (region.kind, region.label) == ("appeared", None)
    assert region.score == pytest.approx(1 / (1 + np.exp(1.0)) * np.exp(-0.9**2 / SOFT_NMS_SIGMA))
    assert changes.score == pytest.approx(1 / (1 + np.exp(-1.1)))  # sigmoid(best logit)
    assert changes.changed


def test_candidate_features_columns() -> None:
    evidence, _ = hand_evidence()
    f = {name: evidence.features[:, k] for k, name in enumerate(FEATURES)}
    np.testing.assert_allclose(f["relative_inside"], [1.0, 1.0, 0.0])
    np.testing.assert_allclose(f["is_region"], [0, 1, 0])
    np.testing.assert_allclose(f["is_reference"], [0, 0, 1])
    np.testing.assert_allclose(f["log_area"], np.log([0.25, 0.225, 0.25]))
    np.testing.assert_allclose(f["region_detector_iou"], [0.0, 0.9, 0.0])
    np.testing.assert_allclose(f["reference_own_loc"], [0.0, 0.0, 0.9])
    assert f["relative_contrast"][0] == pytest.approx(1.0 - 4 / 12 * 0.0)


def test_native_candidates_carry_the_grid_inside_them() -> None:
    grid = Grid((100.0, 100.0), (4, 4))
    loc = np.zeros((4, 4))
    loc[0:2, 0:2] = 2.0  # the grid's maximum: relative LOC 1 there
    xyxy = np.array([[0, 0, 50, 50], [0, 0, 50, 100], [50, 50, 100, 100]], float)
    candidates = Candidates(
        xyxy=xyxy, own_xyxy=xyxy, origin=np.array([ORIGINS.index("native")] * 2
                                                  + [ORIGINS.index("detector")]),
        labels=("person", None, "car"), own_loc=np.array([0.5, 0.4, 0.3]),
        pixel_inside=np.zeros(3), pixel_ring=np.zeros(3),
        detector_score=np.array([0.1, 0.06, 0.9]), cross_iou=np.zeros(3),
        detector_iou=np.ones(3))
    f = candidate_features(candidates, grid, loc, loc, spread=0.0)
    column = {name: f[:, k] for k, name in enumerate(FEATURES)}
    # relative LOC inside: 1 over the top-left quarter, 0.5 over the left half, 0 elsewhere
    np.testing.assert_allclose(column["relative_inside"], [1.0, 0.5, 0.0])
    np.testing.assert_allclose(column["native_relative_inside"], [1.0, 0.5, 0.0])
    np.testing.assert_allclose(column["native_detector_score"], [0.1, 0.06, 0.0])
    candidates = replace(candidates, origin=np.array([ORIGINS.index("detector")] * 3))
    f = candidate_features(candidates, grid, loc, loc, spread=0.0)
    np.testing.assert_array_equal(f[:, FEATURES.index("native_relative_inside")], 0.0)


def test_difference_regions_carry_their_own_terms() -> None:
    grid = Grid((100.0, 100.0), (4, 4))
    loc = np.zeros((4, 4))
    loc[0:2, 0:2] = 2.0
    xyxy = np.array([[0, 0, 50, 50], [0, 0, 50, 100], [50, 50, 100, 100]], float)
    candidates = Candidates(
        xyxy=xyxy, own_xyxy=xyxy, origin=np.array([ORIGINS.index("difference")] * 2
                                                  + [ORIGINS.index("region")]),
        labels=(None, None, None), own_loc=np.array([0.3, 0.2, 0.0]),
        pixel_inside=np.array([0.3, 0.15, 0.2]), pixel_ring=np.array([0.05, 0.1, 0.05]),
        detector_score=np.zeros(3),
        cross_iou=np.zeros(3), detector_iou=np.array([0.7, 0.1, 0.4]))
    f = candidate_features(candidates, grid, loc, loc, spread=0.125)
    column = {name: f[:, k] for k, name in enumerate(FEATURES)}
    np.testing.assert_allclose(column["is_difference"], [1, 1, 0])
    np.testing.assert_allclose(column["difference_own_loc"], [0.3, 0.2, 0.0])
    np.testing.assert_allclose(column["difference_contrast"], [0.25, 0.05, 0.0])
    np.testing.assert_allclose(column["difference_detector_iou"], [0.7, 0.1, 0.0])
    np.testing.assert_allclose(column["difference_relative_inside"], [1.0, 0.5, 0.0])
    np.testing.assert_allclose(column["difference_spread"], [0.125, 0.125, 0.0])
    np.testing.assert_allclose(column["region_detector_iou"], [0.0, 0.0, 0.4])
    # every candidate, the region too, carries the pixel difference at its place
    np.testing.assert_allclose(column["pixel_inside"], [0.3, 0.15, 0.2])
    np.testing.assert_allclose(column["pixel_contrast"], [0.25, 0.05, 0.15])


def test_pair_score_reads_the_difference_regions_best_logit_apart() -> None:
    evidence, _ = hand_evidence()
    c = evidence.candidates
    # the region becomes a difference region: logits 1.1 (cat), -1.0 (region), 0.7 (person)
    regions = replace(evidence, candidates=replace(c, origin=np.array(
        [ORIGINS.index(o) for o in ("detector", "difference", "reference")])))
    weights = [0.0] * len(FEATURES)
    weights[FEATURES.index("bias")] = -1.0
    weights[FEATURES.index("own_loc")] = 1.0
    weights[FEATURES.index("detector_score")] = 1.0
    cal = Calibration(tuple(weights), (0.5, 1.0, 2.0, 0.25))
    sizes = ((100, 100), (100, 100))
    changes = changes_of(regions, cal, query_sizes=sizes, reference_sizes=sizes)
    # sigmoid(0.5 + 1.0 * 1.1 + 2.0 * (-1.0) + 0.25 * 1.0): the best of the others, the region
    assert changes.score == pytest.approx(1 / (1 + np.exp(-(0.5 + 1.1 - 2.0 + 0.25))))
    without = replace(evidence, candidates=replace(c, origin=np.array(
        [ORIGINS.index(o) for o in ("detector", "region", "reference")])))
    changes = changes_of(without, cal, query_sizes=sizes, reference_sizes=sizes)
    # no difference region: its logit is NO_OBJECT_LOGIT
    assert changes.score == pytest.approx(
        1 / (1 + np.exp(-(0.5 + 1.1 + 2.0 * NO_OBJECT_LOGIT + 0.25))))
