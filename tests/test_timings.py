"""objchange.run.timings: stage names, sums and the summary line, worked by hand."""

from __future__ import annotations

import pytest

from objchange.run.timings import STAGES, add_up, speed_line, stage_of, with_total


def test_with_total_fills_every_stage_and_sums_them() -> None:
    t = with_total({"lcf": 0.5, "loc": 0.25})
    assert list(t) == [*STAGES, "total"]
    assert t["lcf"] == 0.5 and t["yolo"] == 0.0 and t["total"] == 0.75
    with pytest.raises(ValueError, match=r"expected names among .* got \['gpu'\]"):
        with_total({"gpu": 1.0})


def test_stage_of_components() -> None:
    assert [stage_of(c) for c in ("lcf", "yolo", "bing", "sift", "huesift", "thumbnail")] == [
        "lcf", "yolo", "bing", "keypoints", "keypoints", "write"]


def test_add_up_and_speed_line() -> None:
    total = add_up([with_total({"prepare": 0.01, "lcf": 0.4}),
                    with_total({"prepare": 0.03, "lcf": 0.6, "write": 0.2})])
    assert total["prepare"] == pytest.approx(0.04) and total["total"] == pytest.approx(1.24)
    line = speed_line(total, count=2, unit="image")
    assert line == ("Speed: 20.0 ms prepare, 500.0 ms lcf, 100.0 ms write per image "
                    "(total 0.620 s)")
