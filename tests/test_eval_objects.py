"""Object metrics of change objects and the verdict's metrics: a hand-worked case, brute-force
oracles, the protocol's edge cases and error cases."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.stats import mannwhitneyu

from objchange.changes import ChangeObject, Changes, changes_from_json
from objchange.core.boxes import iou_matrix
from objchange.eval.metrics import Metrics
from objchange.eval.objects import (
    IOU_THRESHOLDS,
    ObjectScores,
    Unit,
    auroc,
    box_ap,
    coco_ap,
    recall_at,
    split_truth,
)
from objchange.eval.scoring import score_predictions
from objchange.io.manifest import load_manifest

SIZE = (1000, 1000)


def obj(box: tuple[float, float, float, float], score: float, image: str = "query"
        ) -> ChangeObject:
    return ChangeObject(box, "disappeared" if image == "reference" else "appeared",
                        image, None, score)  # type: ignore[arg-type]


def test_hand_worked_ap() -> None:
    # Two ground-truth boxes in one pair; predictions by score: TP, FP, TP (a duplicate of
    # the first box is a false positive: one match per ground-truth box).
    truth = [[0, 0, 100, 100], [200, 200, 300, 300]]
    changes = Changes((obj((0, 0, 100, 100), 0.9), obj((0, 0, 100, 100), 0.8),
                       obj((200, 200, 300, 310), 0.7)), 0.9, 0.5)
    scores = ObjectScores()
    scores.update("a", changes, query_truth=truth, reference_truth=[], has_change=True,
                  query_size=SIZE, reference_size=SIZE)
    m = scores.objects()
    # precision 1, 1/2, 2/3 at recall 1/2, 1/2, 1: envelope 1 up to recall 0.5, 2/3 after;
    # 101 levels: 51 at precision 1 (0 .. 0.5), 50 at 2/3.
    assert pytest.approx((51 + 50 * 2 / 3) / 101) == m.AP50
    assert m.recall_at_10 == 1.0
    # IoU of the last box with its truth is 100*100 / (100*110) = 0.909: a TP up to t = 0.9.
    expected = [(51 + 50 * 2 / 3) / 101 if t <= 0.9 else 51 / 101 for t in IOU_THRESHOLDS]
    assert pytest.approx(np.mean(expected)) == m.AP


def brute_ap(units: list[Unit], threshold: float) -> float | None:
    """Pooled AP by the definition: predictions in score order, each matched to the unmatched
    box of highest IoU >= t in its unit; precision at every prefix; for every recall level,
    the best precision among prefixes that reach it."""
    preds = sorted(((s, k, i) for k, u in enumerate(units) for i, s in enumerate(u.scores)),
                   key=lambda t: -t[0])
    n = sum(len(u.truth) for u in units)
    if n == 0:
        return None
    used: set[tuple[int, int]] = set()
    tp, fp, points = 0, 0, []
    for _, k, i in preds:
        best, best_j = -1.0, -1
        for j in range(len(units[k].truth)):
            if (k, j) in used:
                continue
            v = iou_matrix(units[k].boxes[i:i + 1], units[k].truth[j:j + 1])[0, 0]
            if v > best:
                best, best_j = v, j
        if best >= threshold:
            used.add((k, best_j))
            tp += 1
        else:
            fp += 1
        points.append((tp / n, tp / (tp + fp)))
    total = 0.0
    for r in np.linspace(0, 1, 101):
        reach = [p for rec, p in points if rec >= r]
        total += max(reach) if reach else 0.0
    return total / 101


def random_units(rng: np.random.Generator, count: int) -> list[Unit]:
    units = []
    for _ in range(count):
        n_t, n_p = int(rng.integers(0, 4)), int(rng.integers(0, 6))
        truth = rng.uniform(0, 80, (n_t, 2))
        truth = np.concatenate([truth, truth + rng.uniform(10, 40, (n_t, 2))], axis=1)
        base = truth[rng.integers(0, n_t, n_p)] if n_t else rng.uniform(0, 80, (n_p, 4))
        boxes = base + rng.normal(0, 4, (n_p, 4))
        boxes = np.concatenate([np.minimum(boxes[:, :2], boxes[:, 2:]),
                                np.maximum(boxes[:, :2], boxes[:, 2:]) + 1], axis=1)
        units.append(Unit(boxes, rng.uniform(0, 1, n_p), truth))
    return units


def test_box_ap_matches_brute_force(rng: np.random.Generator) -> None:
    for _ in range(30):
        units = random_units(rng, int(rng.integers(1, 6)))
        for t in (0.5, 0.75):
            got, want = box_ap(units, t), brute_ap(units, t)
            assert (got is None) == (want is None)
            if got is not None:
                assert got == pytest.approx(want)


def test_recall_at_counts_only_the_best_boxes() -> None:
    truth = np.array([[0, 0, 10, 10], [20, 0, 30, 10]], float)
    boxes = np.array([[50, 50, 60, 60]] * 10 + [[0, 0, 10, 10], [20, 0, 30, 10]], float)
    scores = np.linspace(1, 0.1, 12)
    assert recall_at([[Unit(boxes, scores, truth)]], 10) == 0.0
    assert recall_at([[Unit(boxes, scores, truth)]], 12) == 1.0
    assert recall_at([[Unit(boxes[:0], scores[:0], truth[:0])]]) is None


def test_sides_match_their_own_truth() -> None:
    # A box in the reference matches a disappeared box, never a change box at the same place.
    box = (10.0, 10.0, 50.0, 50.0)
    scores = ObjectScores()
    scores.update("a", Changes((obj(box, 0.9, "reference"),), 0.9, 0.5), query_truth=[box],
                  reference_truth=[], has_change=True, query_size=SIZE, reference_size=SIZE)
    assert scores.objects().AP50 == 0.0
    scores = ObjectScores()
    scores.update("a", Changes((obj(box, 0.9, "reference"),), 0.9, 0.5), query_truth=[],
                  reference_truth=[box], has_change=True, query_size=SIZE, reference_size=SIZE)
    assert scores.objects().AP50 == 1.0


def test_small_truth_is_dont_care() -> None:
    speck, person = (0.0, 0.0, 5.0, 5.0), (100.0, 100.0, 140.0, 200.0)
    counted, ignored = split_truth([speck, person], SIZE)
    assert counted.tolist() == [list(person)] and ignored.tolist() == [list(speck)]
    scores = ObjectScores()
    # the speck's prediction ranks first: neither TP nor FP, so AP stays 1
    scores.update("a", Changes((obj(speck, 0.9), obj(person, 0.8)), 0.9, 0.5),
                  query_truth=[speck, person], reference_truth=[], has_change=True,
                  query_size=SIZE, reference_size=SIZE)
    assert scores.objects().AP50 == 1.0
    strict = ObjectScores(min_fraction=0.0)
    strict.update("a", Changes((obj(person, 0.8),), 0.9, 0.5), query_truth=[speck, person],
                  reference_truth=[], has_change=True, query_size=SIZE, reference_size=SIZE)
    assert strict.objects().recall_at_10 == 0.5


def test_auroc_matches_mann_whitney(rng: np.random.Generator) -> None:
    for _ in range(20):
        scores = rng.integers(0, 5, 17).astype(float)  # ties on purpose
        labels = rng.integers(0, 2, 17).astype(bool)
        if labels.all() or not labels.any():
            continue
        u = mannwhitneyu(scores[labels], scores[~labels]).statistic
        assert auroc(scores, labels) == pytest.approx(u / (labels.sum() * (~labels).sum()))
    assert auroc([0.1, 0.2], [True, True]) is None


def test_verdict_metrics() -> None:
    scores = ObjectScores()
    for k, (score, label) in enumerate([(0.9, True), (0.6, False), (0.4, True), (0.1, False)]):
        scores.update(f"p{k}", Changes((), score, 0.5), query_truth=[], reference_truth=[],
                      has_change=label, query_size=SIZE, reference_size=SIZE)
    v = scores.verdict()
    assert pytest.approx(0.75) == v.AUROC and v.accuracy == 0.5 and v.threshold == 0.5
    assert scores.objects().AP50 is None
    with pytest.raises(ValueError, match="pair_id: expected a new pair id"):
        scores.update("p0", Changes((), 0.1, 0.5), query_truth=[], reference_truth=[],
                      has_change=False, query_size=SIZE, reference_size=SIZE)


def test_coco_ap_edges() -> None:
    assert coco_ap([], 0) is None
    assert coco_ap([], 3) == 0.0
    assert coco_ap([True, True], 2) == 1.0
    assert coco_ap([False, True], 1) == pytest.approx(0.5)


def test_metrics_json_round_trip_with_objects() -> None:
    scores = ObjectScores()
    scores.update("a", Changes((obj((0, 0, 10, 10), 0.8),), 0.8, 0.5),
                  query_truth=[[0, 0, 10, 10]], reference_truth=[], has_change=True,
                  query_size=(100, 100), reference_size=(100, 100))
    m = Metrics(0.5, {10: 0.5, 20: 0.5, 50: 0.5, 100: 0.5}, {"a": 0.5}).with_objects(
        scores.objects(), scores.verdict())
    entry = m.to_json()
    assert entry["objects"] == {"AP50": 1.0, "AP": 1.0, "recall_at_10": 1.0}
    assert entry["verdict"] == {"AUROC": None, "accuracy": 1.0, "threshold": 0.5}
    back = Metrics.from_json(entry)
    assert back.objects == m.objects and back.verdict == m.verdict
    assert back.table_row()["AP50"] == 1.0
    with pytest.raises(ValueError, match=r"metrics\['objects'\]\['AP'\]: expected a number"):
        Metrics.from_json({**entry, "objects": {"AP50": 1, "AP": "x", "recall_at_10": 1}})


def test_changes_from_json_round_trip_and_errors() -> None:
    changes = Changes((obj((1.5, 2.0, 30.0, 40.0), 0.75, "reference"),), 0.8, 0.5)
    assert changes_from_json(changes.to_json(), name="c") == changes
    for bad in ({"score": 0.5}, {"score": 2.0, "threshold": 0.5, "objects": []},
                {"score": 0.5, "threshold": 0.5, "objects": [{"box": [0, 0, 1]}]}):
        with pytest.raises(ValueError, match=r"c: expected changes as result\.json writes them"):
            changes_from_json(bad, name="c")


def test_greedy_matching_prefers_highest_iou() -> None:
    # one prediction overlapping two truths: it takes the better one, the other stays free
    truth = np.array([[0, 0, 10, 10], [0, 0, 10, 12]], float)
    boxes = np.array([[0, 0, 10, 11.9], [0, 0, 10, 10]], float)
    for order in itertools.permutations(range(2)):
        idx = list(order)
        got = box_ap([Unit(boxes[idx], np.array([0.9, 0.8])[idx], truth)], 0.5)
        assert got == 1.0


def test_predictions_folder_with_result_json(tmp_path: Path) -> None:
    for name in ("ref.png", "qry.png"):
        Image.fromarray(np.zeros((64, 96, 3), np.uint8)).save(tmp_path / name)
    pairs = [{"id": "new", "reference": "ref.png", "query": "qry.png",
              "changes": [[10, 10, 40, 50]]},
             {"id": "gone", "reference": "ref.png", "query": "qry.png", "changes": [],
              "disappeared": [[50, 10, 90, 60]]},
             {"id": "same", "reference": "ref.png", "query": "qry.png", "changes": []}]
    (tmp_path / "m.json").write_text(json.dumps({"pairs": pairs}))
    manifest = load_manifest(tmp_path / "m.json")
    folder = tmp_path / "pred"
    folder.mkdir()
    found = {"new": Changes((obj((10, 10, 40, 50), 0.9),), 0.9, 0.5),
             "gone": Changes((obj((50, 10, 90, 60), 0.8, "reference"),), 0.8, 0.5),
             "same": Changes((obj((0, 0, 20, 20), 0.3),), 0.3, 0.5)}
    for pid in found:
        np.save(folder / f"{pid}.npy", np.ones((2, 3), np.float32))
    metrics = score_predictions(manifest, folder)
    assert metrics.objects is None and metrics.verdict is None  # grids only
    for pid, changes in found.items():
        (folder / f"{pid}.json").write_text(json.dumps({"method": "x",
                                                        "changes": changes.to_json()}))
    metrics = score_predictions(manifest, folder)
    assert metrics.objects is not None and metrics.verdict is not None
    assert metrics.objects.AP50 == 1.0 and metrics.objects.recall_at_10 == 1.0
    assert metrics.verdict.AUROC == 1.0 and metrics.verdict.accuracy == 1.0
    (folder / "same.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"pair 'same': no change objects at"):
        score_predictions(manifest, folder)
    (folder / "same.json").write_text(json.dumps({"changes": None}))
    with pytest.raises(ValueError, match=r"pair 'same': expected .* to hold a 'changes' object"):
        score_predictions(manifest, folder)
