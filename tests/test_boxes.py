from __future__ import annotations

import numpy as np
import pytest

import objchange.core.boxes as boxes_module
from objchange.core.boxes import (
    Boxes,
    batched_nms,
    concatenate,
    from_darknet_cxcywh,
    from_opencv_inclusive,
    iou_matrix,
    nms,
    soft_nms,
)


def brute_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU by counting pixels of boxes with integer corners."""
    canvas_a = np.zeros((60, 60), bool)
    canvas_b = np.zeros((60, 60), bool)
    canvas_a[int(a[1]) : int(a[3]), int(a[0]) : int(a[2])] = True
    canvas_b[int(b[1]) : int(b[3]), int(b[0]) : int(b[2])] = True
    union = (canvas_a | canvas_b).sum()
    return float((canvas_a & canvas_b).sum() / union) if union else 0.0


def test_create_defaults_and_fields() -> None:
    b = Boxes.create([[0, 0, 10, 20], [5, 5, 6, 6]], source="supervised")
    assert len(b) == 2
    assert b.xyxy.dtype == np.float32 and b.scores.tolist() == [1.0, 1.0]
    assert b.labels.tolist() == [-1, -1]
    assert b.source_names == ["supervised", "supervised"]
    assert b.areas.tolist() == [200.0, 1.0]
    assert b.label_names() == [None, None]


def test_empty_and_indexing() -> None:
    e = Boxes.empty()
    assert len(e) == 0 and e.xyxy.shape == (0, 4)
    b = Boxes.create([[0, 0, 1, 1], [0, 0, 2, 2], [0, 0, 3, 3]], scores=[0.1, 0.9, 0.5],
                     labels=[0, 1, 0], source=["supervised", "unsupervised", "grid"],
                     class_names=["car", "person"])
    assert b[np.array([True, False, True])].scores.tolist() == pytest.approx([0.1, 0.5])
    assert b[[2, 0]].labels.tolist() == [0, 0]
    assert b[1:].source_names == ["unsupervised", "grid"]
    assert len(b[np.zeros(3, bool)]) == 0
    assert b.sorted_by_score().scores.tolist() == pytest.approx([0.9, 0.5, 0.1])
    assert b.label_names() == ["car", "person", "car"]


def test_arrays_are_read_only() -> None:
    b = Boxes.create([[0, 0, 1, 1]])
    with pytest.raises(ValueError):
        b.xyxy[0, 0] = 5


@pytest.mark.parametrize(
    ("xyxy", "kwargs", "message"),
    [
        ([[0, 0, 1]], {}, r"xyxy: expected shape \(N, 4\), got \(1, 3\)"),
        ([[2, 0, 1, 1]], {}, r"x2 >= x1"),
        ([[0, 0, np.nan, 1]], {}, r"finite"),
        ([[0, 0, 1, 1]], {"source": "magic"}, r"source: expected one of"),
        ([[0, 0, 1, 1]], {"scores": [1, 2]}, r"scores: expected float32 \(1,\)"),
    ],
)
def test_bad_input_names_argument(xyxy: list[list[float]], kwargs: dict[str, object],
                                  message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Boxes.create(xyxy, **kwargs)  # type: ignore[arg-type]


def test_bad_mask_length() -> None:
    with pytest.raises(ValueError, match=r"bool mask \(2,\)"):
        Boxes.create([[0, 0, 1, 1], [0, 0, 2, 2]])[np.array([True])]


def test_iou_against_pixel_count(rng: np.random.Generator) -> None:
    corners = rng.integers(0, 50, size=(30, 4))
    boxes = np.stack([np.minimum(corners[:, 0], corners[:, 2]),
                      np.minimum(corners[:, 1], corners[:, 3]),
                      np.maximum(corners[:, 0], corners[:, 2]) + 1,
                      np.maximum(corners[:, 1], corners[:, 3]) + 1], axis=1).astype(float)
    got = iou_matrix(boxes[:10], boxes[10:])
    want = np.array([[brute_iou(a, b) for b in boxes[10:]] for a in boxes[:10]])
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_iou_touching_and_empty() -> None:
    assert iou_matrix([[0, 0, 10, 10]], [[10, 0, 20, 10]])[0, 0] == 0.0
    assert iou_matrix(np.zeros((0, 4)), [[0, 0, 1, 1]]).shape == (0, 1)
    assert iou_matrix([[0, 0, 0, 0]], [[0, 0, 0, 0]])[0, 0] == 0.0


def brute_nms(boxes: np.ndarray, priority: np.ndarray, thr: float) -> list[int]:
    order = sorted(range(len(boxes)), key=lambda i: (-priority[i], i))
    keep: list[int] = []
    for i in order:
        if all(brute_iou(boxes[i], boxes[k]) <= thr for k in keep):
            keep.append(i)
    return keep


def test_nms_against_brute_force(rng: np.random.Generator) -> None:
    xy = rng.integers(0, 40, size=(60, 2))
    wh = rng.integers(3, 15, size=(60, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1).astype(float)
    priority = rng.integers(0, 10, size=60).astype(float)  # many ties
    for thr in (0.0, 0.3, 0.5, 0.9):
        assert nms(boxes, priority, iou_threshold=thr).tolist() == brute_nms(boxes, priority, thr)


def exact_greedy_nms(quarters: np.ndarray, order: list[int], quarter_threshold: int) -> list[int]:
    """The greedy NMS of boxes given in whole quarter pixels ((N, 4) int64 xyxy), in ``order``,
    dropping a box whose IoU with a kept one exceeds ``quarter_threshold / 4``: decided in exact
    integer arithmetic (IoU > k / 4 exactly when 4 * intersection > k * union)."""
    area = (quarters[:, 2] - quarters[:, 0]) * (quarters[:, 3] - quarters[:, 1])
    keep: list[int] = []
    for i in order:
        kept = np.asarray(keep, dtype=np.intp)
        iw = (np.minimum(quarters[i, 2], quarters[kept, 2])
              - np.maximum(quarters[i, 0], quarters[kept, 0])).clip(min=0)
        ih = (np.minimum(quarters[i, 3], quarters[kept, 3])
              - np.maximum(quarters[i, 1], quarters[kept, 1])).clip(min=0)
        inter = iw * ih
        union = area[i] + area[kept] - inter
        if not np.any(4 * inter > quarter_threshold * union):
            keep.append(i)
    return keep


def test_exact_greedy_nms_by_hand() -> None:
    # In quarter pixels: A = [0, 0, 40, 40]; B inside A's left half (IoU 1/2); C apart.
    quarters = np.array([[0, 0, 40, 40], [0, 0, 20, 40], [80, 80, 100, 100]], np.int64)
    assert exact_greedy_nms(quarters, [0, 1, 2], 2) == [0, 1, 2]  # 1/2 is not above 1/2
    assert exact_greedy_nms(quarters, [0, 1, 2], 1) == [0, 2]
    assert exact_greedy_nms(quarters, [1, 0, 2], 0) == [1, 2]


@pytest.mark.parametrize("pairs", [1 << 20, 500, 1])
def test_nms_against_exact_oracle(rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch,
                                  pairs: int) -> None:
    """Quarter-pixel corners (so the oracle is exact in integers), clustered so that chains of
    suppression are long, with the candidate pairs tested all at once, in chunks, and one box at
    a time."""
    monkeypatch.setattr(boxes_module, "NMS_PAIRS", pairs)
    n = 569
    centres = rng.integers(0, 12, size=(n, 2)) * 64 + rng.integers(0, 8, size=(n, 2))
    half = rng.integers(4, 40, size=(n, 2)) + 16
    quarters = np.concatenate([centres - half, centres + half], axis=1).astype(np.int64)
    boxes = (quarters / 4).astype(np.float32)
    priority = rng.integers(0, 50, size=n).astype(float)
    order = sorted(range(n), key=lambda i: (-priority[i], i))
    for k in (0, 1, 2, 3):
        keep = exact_greedy_nms(quarters, order, k)
        assert nms(boxes, priority, iou_threshold=k / 4).tolist() == keep


def test_nms_keeps_an_iou_of_exactly_the_threshold() -> None:
    boxes = [[0, 0, 10, 10], [0, 0, 10, 5], [0, 5, 10, 10]]  # IoU 0.5 with the first; 0 apart
    assert nms(boxes, [3, 2, 1], iou_threshold=0.5).tolist() == [0, 1, 2]
    assert nms(boxes, [3, 2, 1], iou_threshold=0.4999).tolist() == [0]
    assert nms(boxes, [1, 3, 2], iou_threshold=0.4999).tolist() == [1, 2]


def test_nms_hand_case_and_empty() -> None:
    boxes = [[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30]]
    assert nms(boxes, [0.5, 0.9, 0.1]).tolist() == [1, 2]
    assert nms(np.zeros((0, 4)), []).tolist() == []
    with pytest.raises(ValueError, match="priority: expected"):
        nms(boxes, [1.0])


def test_batched_nms_keeps_other_groups() -> None:
    boxes = [[0, 0, 10, 10], [1, 0, 11, 10], [0, 0, 10, 10]]
    kept = batched_nms(boxes, [0.9, 0.8, 0.7], [0, 0, 1])
    assert kept.tolist() == [0, 2]


def brute_soft_nms(boxes: np.ndarray, scores: np.ndarray, sigma: float, max_kept: int
                   ) -> tuple[list[int], list[float]]:
    """Soft NMS from its definition: each round, every remaining box's score is its own times
    exp(-IoU^2 / sigma) for each box taken so far (IoU by counting pixels); the best is taken."""
    taken: list[int] = []
    kept: list[float] = []
    while len(taken) < min(max_kept, len(boxes)):
        now = {i: scores[i] * np.prod([np.exp(-brute_iou(boxes[i], boxes[t]) ** 2 / sigma)
                                       for t in taken])
               for i in range(len(boxes)) if i not in taken}
        best = max(now, key=lambda i: (now[i], -i))
        taken.append(best)
        kept.append(float(now[best]))
    return taken, kept


def test_soft_nms_against_its_definition(rng: np.random.Generator) -> None:
    xy = rng.integers(0, 40, size=(40, 2))
    wh = rng.integers(3, 15, size=(40, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1).astype(float)
    scores = rng.random(40)
    for sigma, max_kept in ((0.15, 20), (0.5, 40), (0.01, 5)):
        taken, kept = soft_nms(boxes, scores, sigma=sigma, max_kept=max_kept)
        want_taken, want_kept = brute_soft_nms(boxes, scores, sigma, max_kept)
        assert taken.tolist() == want_taken
        np.testing.assert_allclose(kept, want_kept, rtol=1e-12)
        assert np.all(np.diff(kept) <= 0)


def test_soft_nms_by_hand_and_errors() -> None:
    # B is A's upper half (IoU 1/2): after A, B's 0.8 decays to 0.8 e^(-1/4 / 1/2) = 0.485,
    # below C's 0.5 (apart from both).
    boxes = [[0, 0, 10, 10], [0, 0, 10, 5], [20, 20, 30, 30]]
    taken, kept = soft_nms(boxes, [0.9, 0.8, 0.5], sigma=0.5, max_kept=10)
    assert taken.tolist() == [0, 2, 1]
    np.testing.assert_allclose(kept, [0.9, 0.5, 0.8 * np.exp(-0.5)])
    taken, kept = soft_nms(boxes, [0.9, 0.8, 0.5], sigma=0.5, max_kept=1)
    assert taken.tolist() == [0] and kept.tolist() == [0.9]
    taken, kept = soft_nms(np.zeros((0, 4)), [], sigma=0.5, max_kept=3)
    assert taken.shape == (0,) and kept.shape == (0,)
    with pytest.raises(ValueError, match="scores: expected"):
        soft_nms(boxes, [1.0], sigma=0.5, max_kept=3)
    with pytest.raises(ValueError, match="sigma: expected a positive value, got 0"):
        soft_nms(boxes, [0.9, 0.8, 0.5], sigma=0.0, max_kept=3)
    with pytest.raises(ValueError, match="max_kept: expected a count >= 0, got -1"):
        soft_nms(boxes, [0.9, 0.8, 0.5], sigma=0.5, max_kept=-1)


def test_filter_area_inclusive_bounds() -> None:
    b = Boxes.create([[0, 0, 50, 100], [0, 0, 100, 200], [0, 0, 10, 10]])
    assert b.filter_area(min_area=5000, max_area=20000).areas.tolist() == [5000.0, 20000.0]


def test_clip_and_scale() -> None:
    b = Boxes.create([[-5, -5, 120, 50]]).clip(100, 40)
    assert b.xyxy.tolist() == [[0, 0, 100, 40]]
    assert b.scaled(2, 0.5).xyxy.tolist() == [[0, 0, 200, 20]]
    assert b.shifted(10, -5).xyxy.tolist() == [[10, -5, 110, 35]]


def test_concatenate_mixes_sources() -> None:
    a = Boxes.create([[0, 0, 1, 1]], labels=[1], source="supervised", class_names=["a", "b"])
    u = Boxes.create([[0, 0, 2, 2]], source="unsupervised")
    c = concatenate([a, u])
    assert c.source_names == ["supervised", "unsupervised"]
    assert c.class_names == ("a", "b") and c.label_names() == ["b", None]
    assert len(concatenate([])) == 0


def test_opencv_inclusive_conversion() -> None:
    # OpenCV's 1-based inclusive [1, 8] x [1, 8] is the 8 x 8 block of 0-based pixels 0..7.
    assert from_opencv_inclusive([[1, 1, 8, 8]]).tolist() == [[0, 0, 8, 8]]


def test_darknet_conversion() -> None:
    got = from_darknet_cxcywh([[0.5, 0.5, 0.2, 0.4]], width=200, height=100)
    np.testing.assert_allclose(got, [[80, 30, 120, 70]], atol=1e-5)


def test_data_columns_travel_with_the_boxes() -> None:
    boxes = Boxes.create([[0, 0, 10, 10], [5, 5, 20, 30], [1, 2, 3, 4]], scores=[0.9, 0.5, 0.7],
                         source="supervised", labels=[0, 1, 2], class_names=("a", "b", "c"))
    boxes = boxes.with_data(loc=np.array([0.1, 0.2, 0.3], np.float32))
    picked = boxes[np.array([2, 0])]
    np.testing.assert_array_equal(picked.data["loc"], np.array([0.3, 0.1], np.float32))
    np.testing.assert_array_equal(boxes.scaled(2, 2).clip(30, 30).data["loc"], boxes.data["loc"])
    both = concatenate([boxes, picked])
    np.testing.assert_array_equal(both.data["loc"], np.array([0.1, 0.2, 0.3, 0.3, 0.1],
                                                             np.float32))
    with pytest.raises(ValueError, match="same data columns"):
        concatenate([boxes, Boxes.empty()])
    with pytest.raises(ValueError, match=r"data\['loc'\]: expected an array of shape \(3, ...\)"):
        boxes.with_data(loc=np.zeros(2))
    with pytest.raises(ValueError, match="read-only"):
        boxes.data["loc"][0] = 5


def test_arrays_round_trip() -> None:
    boxes = Boxes.create([[0, 0, 10, 10], [5, 5, 20, 30]], scores=[0.9, 0.5], labels=[3, -1],
                         source=["supervised", "unsupervised"], class_names=("a", "b", "c", "d"))
    for b in (boxes, boxes.with_data(loc=np.array([1.0, 2.0], np.float32)), Boxes.empty()):
        back = Boxes.from_arrays(b.to_arrays())
        for name in ("xyxy", "scores", "labels", "sources"):
            np.testing.assert_array_equal(getattr(back, name), getattr(b, name))
            assert getattr(back, name).dtype == getattr(b, name).dtype
        assert back.class_names == b.class_names
        assert sorted(back.data) == sorted(b.data)


@pytest.fixture
def own_sources(monkeypatch: pytest.MonkeyPatch) -> None:
    """Sources added by a test are gone after it (the table is the process's)."""
    monkeypatch.setattr(boxes_module, "_CODES", dict(boxes_module._CODES))


@pytest.mark.usefixtures("own_sources")
def test_a_component_adds_a_source_of_its_own() -> None:
    assert boxes_module.add_source("depth") == "depth" and boxes_module.add_source("depth")
    assert boxes_module.all_sources() == (*boxes_module.SOURCES, "depth")
    b = Boxes.create([[0, 0, 1, 1], [0, 0, 2, 2]], source=["depth", "grid"])
    assert b.source_names == ["depth", "grid"]
    assert b.sources.tolist() == [4, boxes_module.source_code("grid")]
    for bad in ("", "Depth", "2d", "a-b", "../x", "a b"):
        with pytest.raises(ValueError, match=r"^source: expected a lower-case identifier"):
            boxes_module.add_source(bad)
    with pytest.raises(ValueError, match=r"^source: expected one of \['supervised', .*'depth'\], "
                                         r"got 'dept'$"):
        Boxes.create([[0, 0, 1, 1]], source="dept")


@pytest.mark.usefixtures("own_sources")
def test_added_sources_travel_by_name() -> None:
    """In another process (another table) an added source keeps its name: the arrays and the
    pickle carry the names; the built-in ones' arrays are those of before (no names)."""
    import pickle

    assert "source_names" not in Boxes.create([[0, 0, 1, 1]], source="grid").to_arrays()
    boxes_module.add_source("depth")
    b = Boxes.create([[0, 0, 1, 1], [0, 0, 2, 2]], source=["depth", "supervised"])
    arrays, pickled = b.to_arrays(), pickle.dumps(b)
    boxes_module._CODES = {name: code for code, name in enumerate(boxes_module.SOURCES)}
    boxes_module.add_source("thermal")  # this "process" gave code 4 to another source
    for back in (Boxes.from_arrays(arrays), pickle.loads(pickled)):
        assert back.source_names == ["depth", "supervised"]
        assert back.sources.tolist() == [5, 0]


@pytest.mark.usefixtures("own_sources")
def test_an_added_source_needs_a_grid_weight() -> None:
    from objchange.core.loc import SourceWeights

    boxes_module.add_source("depth")
    b = Boxes.create([[0, 0, 1, 1], [0, 0, 2, 2]], source=["depth", "unsupervised"])
    with pytest.raises(ValueError, match=r"got none for \['depth'\]"):
        SourceWeights().of(b)
    assert SourceWeights({"depth": 0.5}).of(b).tolist() == [0.5, 1 / 20]
