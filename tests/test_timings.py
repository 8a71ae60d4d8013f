"""objchange.core.timings: stage names, timing logs and their scopes, sums and the summary line,
worked by hand; the stages the components declare, through a real component cache."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from objchange.components.base import ComponentSet, component_names
from objchange.components.cache import ComponentCache
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.core.timings import STAGES, TimingLogs, add_up, speed_line, with_total


def test_with_total_fills_every_stage_and_sums_them() -> None:
    t = with_total({"lcf": 0.5, "loc": 0.25})
    assert list(t) == [*STAGES, "total"]
    assert t["lcf"] == 0.5 and t["yolo"] == 0.0 and t["total"] == 0.75
    # A stage of a new component comes after the known ones, and counts in the total.
    t = with_total({"lcf": 0.5, "depth": 1.0, "total": 9.0})
    assert list(t) == [*STAGES, "depth", "total"] and t["total"] == 1.5


def test_components_declare_their_stages() -> None:
    components = ComponentSet()
    stages = {name: components[name].stage for name in component_names()}
    assert stages == {"lcf": "lcf", "lcf_fine": "lcf", "yolo": "yolo", "bing": "bing",
                      "sift": "keypoints", "opponentsift": "keypoints", "huesift": "keypoints",
                      "thumbnail": "write"}


def test_nested_scopes_each_see_what_was_spent_while_open() -> None:
    logs = TimingLogs()
    logs.record("q", "lcf", 5.0)  # no scope open: kept nowhere
    with logs.scope() as outer:
        logs.record("r", "lcf", 1.0)
        with logs.scope() as inner:
            logs.record("q", "lcf", 0.5)
            logs.record("q", "keypoints", 0.25)
        logs.record("q", "lcf", 2.0)
    logs.record("q", "lcf", 7.0)
    assert [e.seconds for e in inner.entries] == [0.5, 0.25] and inner.seconds() == 0.75
    assert [e.seconds for e in outer.entries] == [1.0, 0.5, 0.25, 2.0]
    assert outer.stages(query="q", start={"prepare": 0.125}) == {
        "prepare": 0.125, "reference": 1.0, "lcf": 2.5, "keypoints": 0.25}
    assert outer.stages() == {"lcf": 3.5, "keypoints": 0.25}
    with pytest.raises(ValueError, match=r"stage: expected a non-empty identifier, got ''"):
        logs.record("q", "", 1.0)


class DepthComponent:
    """A component of a stage no other has: a constant depth map, over plain arrays."""

    name = "depth"
    stage = "depth"

    def fingerprint(self) -> dict[str, Any]:
        return {"kind": "constant"}

    def compute(self, image: PreparedImage) -> NDArray[np.float32]:
        return np.ones(image.working.shape[:2], np.float32)

    def compute_many(self, images: Sequence[PreparedImage]) -> list[NDArray[np.float32]]:
        return [self.compute(image) for image in images]

    def to_arrays(self, value: NDArray[np.float32]) -> dict[str, NDArray[Any]]:
        return {"depth": value}

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> NDArray[np.float32]:
        return np.asarray(arrays["depth"], np.float32)


def test_a_new_component_is_timed_under_its_own_stage(rng: np.random.Generator) -> None:
    query, reference = (prepare_image(rng.integers(0, 256, (32, 48, 3), dtype=np.uint8))
                        for _ in range(2))
    cache = ComponentCache(ComponentSet())
    with cache.timed() as log:
        cache.get(query, DepthComponent())
        cache.get(reference, DepthComponent())
        cache.get(query, DepthComponent())  # a memory hit costs nothing
    assert [(e.image, e.stage) for e in log.entries] == [(query.key, "depth"),
                                                         (reference.key, "depth")]
    stages = with_total(log.stages(query=query.key))
    assert stages["keypoints"] == 0.0 and stages["depth"] > 0 and stages["reference"] > 0


def test_add_up_and_speed_line() -> None:
    total = add_up([with_total({"prepare": 0.01, "lcf": 0.4}),
                    with_total({"prepare": 0.03, "lcf": 0.6, "write": 0.2})])
    assert total["prepare"] == pytest.approx(0.04) and total["total"] == pytest.approx(1.24)
    line = speed_line(total, count=2, unit="image")
    assert line == ("Speed: 20.0 ms prepare, 500.0 ms lcf, 100.0 ms write per image "
                    "(total 0.620 s)")
    assert speed_line({"lcf": 0.5, "depth": 0.25}) == (
        "Speed: 500.0 ms lcf, 250.0 ms depth per query (total 0.750 s)")
