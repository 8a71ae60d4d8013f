"""The method registry, the component cache and ChangeResult as plain data."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from objchange.cli import main
from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.components.config import ComponentConfig
from objchange.core.boxes import Boxes, concatenate
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.io.store import ReferenceStore
from objchange.methods.options import LocOptions
from objchange.methods.registry import (
    Method,
    MethodInputs,
    MethodOutput,
    all_methods,
    default_method,
    get_method,
    method_names,
)
from objchange.result import ChangeResult

PAPER = ("hybrid", "supervised", "unsupervised", "pointwise", "sift", "opponentsift", "huesift")


def test_registry_lists_the_paper_methods_and_one_default() -> None:
    names = method_names()
    assert names[:7] == PAPER
    assert all(get_method(n).paper for n in PAPER)
    assert sum(m.default for m in all_methods()) == 1
    # The default is ours, measured best on the development data (benchmarks/README.md).
    assert default_method().name == "aligned" and not default_method().paper
    with pytest.raises(ValueError, match=r"method: expected one of \['hybrid', "):
        get_method("bogus")


def test_methods_command_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["methods", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["methods"]
    assert [m["name"] for m in listed] == list(method_names())
    assert set(listed[0]) == {"name", "label", "description", "strategy", "components", "paper",
                              "default"}
    hybrid = next(m for m in listed if m["name"] == "hybrid")
    assert hybrid["components"] == ["lcf", "yolo", "bing"] and hybrid["paper"] is True
    assert main(["methods"]) == 0
    assert "hybrid" in capsys.readouterr().out


class CountingComponent:
    """A real component interface over plain arrays, counting its computations."""

    name = "counting"
    stage = "counting"

    def __init__(self) -> None:
        self.computed = 0
        self.batches: list[int] = []

    def fingerprint(self) -> dict[str, Any]:
        return {"kind": "mean colour"}

    def compute(self, image: PreparedImage) -> NDArray[np.float64]:
        self.computed += 1
        return np.asarray(image.working.mean(axis=(0, 1)))

    def compute_many(self, images: Sequence[PreparedImage]) -> list[NDArray[np.float64]]:
        self.batches.append(len(images))
        return [self.compute(image) for image in images]

    def to_arrays(self, value: NDArray[np.float64]) -> dict[str, NDArray[Any]]:
        return {"mean": value}

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> NDArray[np.float64]:
        return np.asarray(arrays["mean"])


def test_cache_order_is_memory_then_store_then_compute(tmp_path: Path,
                                                       rng: np.random.Generator) -> None:
    image = prepare_image(rng.integers(0, 256, (64, 96, 3), dtype=np.uint8))
    comp = CountingComponent()
    with ReferenceStore(tmp_path / "s.sqlite") as store:
        cache = ComponentCache(ComponentSet(), store)
        first = cache.get(image, comp)
        assert comp.computed == 1 and len(store) == 1
        assert cache.get(image, comp) is first  # memory
        cache.forget(image)
        again = cache.get(image, comp)  # store
        assert comp.computed == 1
        np.testing.assert_array_equal(again, first)
        assert cache.ensure(image, [comp]) == 0
    # A new cache without the store computes again; with it, ensure computes nothing.
    assert ComponentCache(ComponentSet()).ensure(image, [comp]) == 1 and comp.computed == 2
    with ReferenceStore(tmp_path / "s.sqlite") as store:
        assert ComponentCache(ComponentSet(), store).ensure(image, [comp]) == 0
        # Another working size is another fingerprint.
        small = ComponentSet(ComponentConfig(long_side=512))
        assert ComponentCache(small, store).key(image, comp) != \
            ComponentCache(ComponentSet(), store).key(image, comp)


def test_ensure_many_computes_only_the_missing_images_in_one_batch(
        tmp_path: Path, rng: np.random.Generator) -> None:
    images = [prepare_image(rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)) for _ in range(4)]
    comp = CountingComponent()
    with ReferenceStore(tmp_path / "s.sqlite") as store:
        cache = ComponentCache(ComponentSet(), store)
        with cache.timed() as log:
            cache.get(images[1], comp)  # one already known
            assert cache.ensure_many([*images, images[0]], [comp]) == 3  # a repeat is one image
        assert comp.batches == [3] and len(store) == 4
        assert [e.image for e in log.entries] == [images[k].key for k in (1, 0, 2, 3)]
        assert {e.stage for e in log.entries} == {"counting"}
        assert ComponentCache(ComponentSet(), store).ensure_many(images, [comp]) == 0
    for image in images:
        np.testing.assert_array_equal(cache.get(image, comp), image.working.mean(axis=(0, 1)))


def test_a_method_cannot_use_an_undeclared_component(rng: np.random.Generator) -> None:
    image = prepare_image(rng.integers(0, 256, (64, 64, 3), dtype=np.uint8))

    def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
        inputs.query("yolo")
        raise AssertionError("unreachable")

    method = Method(name="sneaky", label="s", description="d", strategy="x", paper=False,
                    components=("lcf",), run=run, rank=999)
    components = ComponentSet()
    inputs = MethodInputs(method, components, ComponentCache(components), image, image)
    with pytest.raises(ValueError, match=r"does not declare \(it declares \['lcf'\]\)"):
        method.run(inputs, LocOptions())


def _output(loc: list[float], xyxy: list[list[float]]) -> MethodOutput:
    boxes = Boxes.create(xyxy, source="supervised").with_data(loc=np.array(loc, np.float32))
    return MethodOutput(np.array([[0.5, 0.0], [0.0, 0.0]], np.float32), boxes, {"note": 1})


def test_result_factory_sorts_by_loc_stably_and_scales_once(rng: np.random.Generator) -> None:
    query = prepare_image(rng.integers(0, 256, (128, 128, 3), dtype=np.uint8), long_side=64)
    reference = prepare_image(rng.integers(0, 256, (100, 90, 3), dtype=np.uint8))
    out = _output([0.2, 0.7, 0.2, 0.9], [[0, 0, 8, 8], [8, 8, 16, 16], [16, 0, 32, 8],
                                         [0, 40, 70, 64]])
    result = ChangeResult.from_output("m", out, query=query, reference=reference)
    # Highest LOC first; the tie (0.2, 0.2) keeps the method's order.
    np.testing.assert_array_equal(result.object_loc, np.array([0.9, 0.7, 0.2, 0.2], np.float32))
    np.testing.assert_array_equal(result.objects.xyxy[2:], [[0, 0, 16, 16], [32, 0, 64, 16]])
    # Scaled by 2 (64 working -> 128 query px) and clipped to the query image.
    np.testing.assert_array_equal(result.objects.xyxy[0], [0, 80, 128, 128])
    # Rebuilding from the result's own fields scales nothing again.
    again = ChangeResult(result.method, result.loc, result.objects, result.image_size,
                         result.working_size, result.reference_size, result.info)
    np.testing.assert_array_equal(again.objects.xyxy, result.objects.xyxy)
    summary = result.to_json()
    assert summary["info"] == {"note": 1} and summary["objects_total"] == 4
    assert summary["reference_size"] == [90, 100]
    assert [o["loc"] for o in summary["objects"]] == pytest.approx([0.9, 0.7, 0.2, 0.2])
    assert summary["ranked_cells"][0] == {"row": 0, "col": 0, "loc": 0.5,
                                          "box": [0.0, 0.0, 64.0, 64.0]}
    with pytest.raises(ValueError, match=r"data\['loc'\]"):
        ChangeResult("m", result.loc, Boxes.empty(), (1, 1), (1, 1), (1, 1))


def test_top_objects_rank_by_grid_evidence_and_suppress_overlaps(
        rng: np.random.Generator) -> None:
    image = prepare_image(rng.integers(0, 256, (64, 64, 3), dtype=np.uint8), long_side=64)
    # Cell (0, 0) has evidence 0.5; the other cells 0.
    out = _output([0.9, 0.3, 0.29], [[32, 32, 64, 64], [0, 0, 32, 32], [1, 1, 32, 32]])
    result = ChangeResult.from_output("m", out, query=image, reference=image)
    top = result.top_objects(5)
    # The box over the 0.5 cell ranks first despite its lower LOC; its near-copy is suppressed.
    np.testing.assert_array_equal(top.data["loc"], np.array([0.3, 0.9], np.float32))
    assert len(result.top_objects(1)) == 1


def test_plain_data_pickles_for_worker_processes(rng: np.random.Generator) -> None:
    import pickle

    from objchange.core.loc import SourceWeights
    from objchange.eval.metrics import MeanAP

    options = LocOptions(weights=SourceWeights({"unsupervised": 0.1}))
    assert pickle.loads(pickle.dumps(options)) == options
    boxes = Boxes.create([[0, 0, 4, 4]], source="grid").with_data(loc=np.ones(1, np.float32))
    back = pickle.loads(pickle.dumps(boxes))
    np.testing.assert_array_equal(back.data["loc"], boxes.data["loc"])
    acc = MeanAP()
    acc.update("p", rng.random((2, 3)), rng.random((2, 3)) > 0.5)
    assert pickle.loads(pickle.dumps(acc.compute())) == acc.compute()


def test_top_objects_prefer_proposals_over_grid_cells(rng: np.random.Generator) -> None:
    image = prepare_image(rng.integers(0, 256, (64, 64, 3), dtype=np.uint8), long_side=64)
    cells = Boxes.create([[0, 0, 32, 32]], source="grid").with_data(loc=np.ones(1, np.float32))
    bing = Boxes.create([[30, 30, 64, 64]], source="unsupervised").with_data(
        loc=np.full(1, 0.1, np.float32))
    grid = np.array([[0.5, 0.0], [0.0, 0.0]], np.float32)
    mixed = ChangeResult.from_output("m", MethodOutput(grid, concatenate([cells, bing])),
                                     query=image, reference=image)
    assert mixed.top_objects(5).source_names == ["unsupervised"]
    only_cells = ChangeResult.from_output("m", MethodOutput(grid, cells), query=image,
                                          reference=image)
    assert only_cells.top_objects(5).source_names == ["grid"]


def test_a_detector_of_its_own_keeps_only_the_reference(rng: np.random.Generator) -> None:
    from objchange.detector import ChangeDetector

    images = [rng.integers(0, 256, (64, 96, 3), dtype=np.uint8) for _ in range(3)]
    detector = ChangeDetector("sift", config=ComponentConfig(long_side=256))
    held = []
    for query in images[1:]:
        result = detector.detect(images[0], query)
        assert result.timings["keypoints"] > 0 and result.timings["reference"] > 0
        held.append(len(detector.cache))
    assert held == [1, 1]  # the reference's keypoints
