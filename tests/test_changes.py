"""objchange.changes: the plain-data change objects and verdict (hand-worked cases)."""

from __future__ import annotations

import pytest

from objchange.changes import ChangeObject, Changes

CAT = ChangeObject((40.0, 300.0, 250.0, 440.0), "appeared", "query", "cat", 0.91)
CAR = ChangeObject((1.0, 2.0, 30.0, 40.0), "disappeared", "reference", "car", 0.6)
SPECK = ChangeObject((5.0, 5.0, 9.0, 9.0), "appeared", "query", None, 0.2)


def test_shown_objects_reach_the_threshold() -> None:
    assert Changes((CAT, CAR, SPECK), 0.95, 0.5).shown() == (CAT, CAR)
    assert Changes((CAT, CAR, SPECK), 0.95, 0.5).shown(limit=1) == (CAT,)
    # A yes without a confident object shows its best one; a no shows none.
    assert Changes((SPECK,), 0.7, 0.5).shown() == (SPECK,)
    assert Changes((CAT, SPECK), 0.3, 0.5).shown() == ()
    assert Changes((), 0.9, 0.5).shown() == ()
    with pytest.raises(ValueError, match="limit: expected a positive integer, got 0"):
        Changes((CAT,), 0.9, 0.5).shown(limit=0)


def test_captions_and_json() -> None:
    assert CAT.caption == "new cat 0.91"
    assert CAR.caption == "gone car 0.60"
    assert SPECK.caption == "new object 0.20"
    changes = Changes((CAT,), 0.95, 0.5)
    assert changes.changed and not Changes((CAT,), 0.49, 0.5).changed
    assert changes.to_json() == {"changed": True, "score": 0.95, "threshold": 0.5, "objects": [
        {"box": [40.0, 300.0, 250.0, 440.0], "kind": "appeared", "image": "query",
         "label": "cat", "score": 0.91}]}


def test_json_keeps_the_order_of_small_scores() -> None:
    """Scores far down a pair's list (soft NMS decays them) stay distinct in result.json, so a
    metric read back from it ranks them as the pair did."""
    scores = (0.00123, 0.00118, 0.0001234, 0.00012)
    objects = tuple(ChangeObject((0.0, 0.0, 1.0, 1.0), "appeared", "query", None, s)
                    for s in scores)
    written = Changes(objects, 0.00004321, 0.5).to_json()
    assert [o["score"] for o in written["objects"]] == [0.00123, 0.00118, 0.0001234, 0.00012]
    assert written["score"] == 0.00004321
    assert Changes((CAT,), 0.123456, 0.5).to_json()["score"] == 0.1235


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"box": (0.0, 0.0, 1.0)}, r"box: expected 4 finite numbers"),
    ({"box": (0.0, 0.0, float("nan"), 1.0)}, r"box: expected 4 finite numbers"),
    ({"box": (5.0, 0.0, 1.0, 1.0)}, r"box: expected x2 >= x1 and y2 >= y1"),
    ({"kind": "moved"}, r"kind: expected one of \['appeared', 'disappeared', 'changed'\]"),
    ({"image": "left"}, r"image: expected one of \['query', 'reference'\], got 'left'"),
    ({"score": 1.5}, r"score: expected a number in \[0, 1\], got 1.5"),
])
def test_bad_objects_are_named(kwargs: dict[str, object], message: str) -> None:
    fields: dict[str, object] = {"box": (0.0, 0.0, 1.0, 1.0), "kind": "appeared",
                                 "image": "query", "label": None, "score": 0.5, **kwargs}
    with pytest.raises(ValueError, match=message):
        ChangeObject(**fields)  # type: ignore[arg-type]
