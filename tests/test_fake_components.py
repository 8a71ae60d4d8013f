"""The detector and a drive end to end on fake components (no model): the paper's ``hybrid``
method run by :class:`objchange.detector.ChangeDetector` through the component cache and a
reference store, its objects' LOC against a brute-force oracle (per-pixel features, every pair of
boxes), the result in query pixels, each reference component computed once; every object method
on the same fakes; a drive choosing its reference by a descriptor worked out by hand."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from objchange.components.base import ComponentSet
from objchange.components.config import ComponentConfig
from objchange.core.boxes import Boxes
from objchange.core.integral import FeatureMap
from objchange.core.prepare import PreparedImage
from objchange.detector import ChangeDetector
from objchange.io.store import ReferenceStore
from synthetic import scene

STRIDE = 32
#: Working size 256 x 192 (long side 256) of 512 x 384 images: query pixels are twice working ones.
LONG_SIDE, IMAGE_SIZE = 256, (512, 384)
#: Working-pixel boxes: where the new object stands, and a background box.
OBJECT, BACKGROUND = (64, 64, 128, 160), (160, 0, 256, 64)
#: BING proposals (working pixels, not overlapping): the paper's selection keeps areas from
#: 5,000 to 20,000 px², so it drops the last one (3,840 px²) on both images.
PROPOSALS = ((48, 48, 144, 144), (160, 96, 256, 192), (0, 96, 40, 192))
SELECTED = PROPOSALS[:2]


class FakeComponent:
    """A component over plain arrays (the interface of :mod:`objchange.components.base`),
    counting the images it computed."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.stage = name  # timed under its own name (the interface's declared stage)
        self.computed: list[tuple[int, int]] = []

    def fingerprint(self) -> dict[str, Any]:
        return {"fake": self.name}

    def compute(self, image: PreparedImage) -> Any:
        self.computed.append(image.working_size)
        return self.value(image.working)

    def value(self, working: NDArray[np.uint8]) -> Any:
        raise NotImplementedError

    def compute_many(self, images: Sequence[PreparedImage]) -> list[Any]:
        return [self.compute(image) for image in images]


class MeanColourCells(FakeComponent):
    """"lcf": each 32 px cell's mean RGB / 255 (a (3, h, w) feature map); "lcf_fine" the same
    over 16 px cells."""

    def __init__(self, name: str, stride: int = STRIDE) -> None:
        super().__init__(name)
        self.stride = stride

    def value(self, working: NDArray[np.uint8]) -> FeatureMap:
        s = self.stride
        h, w = working.shape[0] // s, working.shape[1] // s
        cells = working[:h * s, :w * s].reshape(h, s, w, s, 3)
        data = cells.mean(axis=(1, 3)).transpose(2, 0, 1) / 255.0
        return FeatureMap(np.ascontiguousarray(data, dtype=np.float32), float(s))

    def to_arrays(self, value: FeatureMap) -> dict[str, NDArray[Any]]:
        return {"data": value.data}

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> FeatureMap:
        return FeatureMap(arrays["data"].astype(np.float32), float(self.stride))


class FixedBoxes(FakeComponent):
    """"yolo" / "bing": the same boxes on every image."""

    def __init__(self, name: str, xyxy: Sequence[tuple[int, int, int, int]], source: str) -> None:
        super().__init__(name)
        self.xyxy, self.source = xyxy, source

    def value(self, working: NDArray[np.uint8]) -> Boxes:
        scores = np.linspace(1.0, 0.5, len(self.xyxy))
        return Boxes.create(list(self.xyxy), scores=scores, source=self.source)  # type: ignore[arg-type]

    def detector(self, image: NDArray[np.uint8]) -> Boxes:
        """The labelling network of the object stage: it recognises nothing."""
        return Boxes.empty()

    def to_arrays(self, value: Boxes) -> dict[str, NDArray[Any]]:
        return value.to_arrays()

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> Boxes:
        return Boxes.from_arrays(arrays)


class FakeComponents(ComponentSet):
    """A component set whose "lcf", "lcf_fine", "yolo" and "bing" are the fakes (models never
    load)."""

    def __init__(self) -> None:
        super().__init__(ComponentConfig(long_side=LONG_SIDE))
        self.fakes: dict[str, FakeComponent] = {
            "lcf": MeanColourCells("lcf"),
            "lcf_fine": MeanColourCells("lcf_fine", STRIDE // 2),
            "yolo": FixedBoxes("yolo", (OBJECT, BACKGROUND), "supervised"),
            "bing": FixedBoxes("bing", PROPOSALS, "unsupervised"),
        }

    def __getitem__(self, name: str) -> Any:
        return self.fakes[name]


def scene_pair() -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A 512 x 384 textured reference (tests/synthetic.py) and the query with a new object (a
    saturated block) over :data:`OBJECT` (in working pixels; twice that in image pixels)."""
    reference = scene(IMAGE_SIZE)
    query = reference.copy()
    x1, y1, x2, y2 = (2 * v for v in OBJECT)
    query[y1:y2, x1:x2] = (250, 20, 250)
    return reference, query


def pixel_features(working: NDArray[np.uint8]) -> NDArray[np.float64]:
    """(H, W, 3) each working pixel's cell feature (the brute-force map)."""
    cells = MeanColourCells("oracle").value(working).data.astype(np.float64)
    return np.repeat(np.repeat(cells.transpose(1, 2, 0), STRIDE, axis=0), STRIDE, axis=1)


def box_mean(features: NDArray[np.float64], box: Sequence[float]) -> NDArray[np.float64]:
    x1, y1, x2, y2 = (int(v) for v in box)
    return np.asarray(features[y1:y2, x1:x2].mean(axis=(0, 1)))


def brute_force_loc(query: NDArray[np.uint8], reference: NDArray[np.uint8],
                    boxes: Sequence[tuple[int, int, int, int]]) -> list[float]:
    """Each query box's smallest Euclidean distance of mean features to any reference box."""
    q, r = pixel_features(query), pixel_features(reference)
    return [min(float(np.linalg.norm(box_mean(q, b) - box_mean(r, o))) for o in boxes)
            for b in boxes]


def test_hybrid_on_fake_components_matches_the_brute_force_oracle(
        tmp_path: Path) -> None:
    reference, query = scene_pair()
    components = FakeComponents()
    with ReferenceStore(tmp_path / "refs.sqlite") as store:
        detector = ChangeDetector("hybrid", components=components, store=store)
        result = detector.detect(reference, query)
    working = [detector.prepare(image).working for image in (query, reference)]
    expected = {("supervised", b): d for b, d in
                zip((OBJECT, BACKGROUND), brute_force_loc(*working, (OBJECT, BACKGROUND)),
                    strict=True)}
    expected.update({("unsupervised", b): d for b, d in
                     zip(SELECTED, brute_force_loc(*working, SELECTED), strict=True)})
    # Every object, in query pixels (twice the working ones), highest LOC first.
    found = {(source, tuple(int(v) // 2 for v in box)): float(loc) for source, box, loc in
             zip(result.objects.source_names, result.objects.xyxy, result.object_loc,
                 strict=True)}
    assert found.keys() == expected.keys()
    for key, loc in expected.items():
        assert found[key] == pytest.approx(loc, abs=1e-5), key
    assert np.all(np.diff(result.object_loc) <= 0)
    assert result.image_size == IMAGE_SIZE and result.working_size == (256, 192)
    # The new object is the most changed YOLO box; the unchanged background box is at 0.
    assert expected[("supervised", OBJECT)] > 0.5
    assert found[("supervised", BACKGROUND)] == pytest.approx(0.0, abs=1e-6)
    # The LOC grid's most changed cell lies inside the object.
    row, col = np.unravel_index(int(np.argmax(result.loc)), result.loc.shape)
    assert OBJECT[0] <= col * STRIDE < OBJECT[2] and OBJECT[1] <= row * STRIDE < OBJECT[3]
    assert result.loc_pixels is not None and result.loc_pixels.shape == (384, 512)


def test_reference_components_are_computed_once_then_read_from_the_store(
        tmp_path: Path) -> None:
    reference, query = scene_pair()
    first = FakeComponents()
    with ReferenceStore(tmp_path / "refs.sqlite") as store:
        detector = ChangeDetector("hybrid", components=first, store=store)
        one = detector.detect(reference, query)
        detector.detect(reference, query[::-1].copy())
        # The reference once per component, each query once: three images of each kind (and
        # none of the component hybrid does not declare).
        assert {n: len(c.computed) for n, c in first.fakes.items()} == {
            "lcf": 3, "lcf_fine": 0, "yolo": 3, "bing": 3}
        assert len(store) == 3  # the reference's three entries (queries are not stored)
    second = FakeComponents()
    with ReferenceStore(tmp_path / "refs.sqlite") as store:
        detector = ChangeDetector("hybrid", components=second, store=store)
        again = detector.detect(reference, query)
    assert {n: len(c.computed) for n, c in second.fakes.items()} == {
        "lcf": 1, "lcf_fine": 0, "yolo": 1, "bing": 1}  # the query's only
    np.testing.assert_array_equal(again.loc, one.loc)
    np.testing.assert_array_equal(again.object_loc, one.object_loc)


def test_every_object_method_runs_on_fake_components() -> None:
    reference, query = scene_pair()
    components = FakeComponents()
    hybrid = ChangeDetector("hybrid", components=components)
    results = {name: hybrid.for_method(name).detect(reference, query) for name in
               ("hybrid", "supervised", "unsupervised", "pointwise", "aligned")}

    def by_source(name: str, source: str) -> list[tuple[list[float], float]]:
        r = results[name]
        return sorted((box.tolist(), float(loc)) for box, loc, s in
                      zip(r.objects.xyxy, r.object_loc, r.objects.source_names, strict=True)
                      if s == source)

    # hybrid's YOLO boxes are supervised's, its BING boxes unsupervised's.
    assert by_source("hybrid", "supervised") == by_source("supervised", "supervised")
    assert by_source("hybrid", "unsupervised") == by_source("unsupervised", "unsupervised")
    assert by_source("supervised", "unsupervised") == []
    # pointwise: each cell's LOC is its feature's distance to the nearest reference cell.
    q_cells, r_cells = (MeanColourCells("oracle").value(hybrid.prepare(image).working)
                        .cell_vectors().astype(np.float64) for image in (query, reference))
    nearest = np.linalg.norm(q_cells[:, None] - r_cells[None], axis=2).min(axis=1)
    pointwise = results["pointwise"]
    assert pointwise.objects.source_names == ["grid"] * len(nearest)
    cells = np.asarray(pointwise.objects.xyxy) / 2 // STRIDE  # query pixels -> cell (col, row)
    order = (cells[:, 1] * 8 + cells[:, 0]).astype(int)
    np.testing.assert_allclose(pointwise.object_loc, nearest[order], atol=1e-5)
    # aligned: the pair is already aligned (the same scene), so the alignment is found and
    # the new object is still its most changed YOLO box.
    assert results["aligned"].info["alignment"]["found"] is True
    top = by_source("aligned", "supervised")
    assert max(top, key=lambda t: t[1])[0] == [2 * v for v in OBJECT]
    for result in results.values():
        assert result.loc.shape == (6, 8) and np.isfinite(result.loc).all()


def quadrant_descriptor(working: NDArray[np.uint8]) -> NDArray[np.float64]:
    """The drive's global descriptor by hand: the unit means of the fake map's four quadrants
    (its 6 x 8 cells split 3 + 3 rows, 4 + 4 columns), concatenated, made unit."""
    cells = MeanColourCells("oracle").value(working).data.astype(np.float64)
    parts = [cells[:, r:r + 3, c:c + 4].mean(axis=(1, 2)) for r in (0, 3) for c in (0, 4)]
    joined = np.concatenate([p / np.linalg.norm(p) for p in parts])
    return np.asarray(joined / np.linalg.norm(joined))


def test_a_drive_on_fake_components_chooses_the_most_similar_reference(tmp_path: Path) -> None:
    from objchange.drive.indexing import descriptor_digest, index_reference
    from objchange.drive.refmap import ReferenceMap
    from objchange.drive.session import Drive

    tints = ((1.0, 0.6, 0.6), (0.6, 1.0, 0.6), (0.6, 0.6, 1.0))
    paths = []
    for k, tint in enumerate(tints):
        image = (scene(IMAGE_SIZE, seed=k) * np.array(tint)).astype(np.uint8)
        paths.append(tmp_path / f"reference{k}.png")
        Image.fromarray(image).save(paths[-1])
    query = np.asarray(Image.open(paths[1])).copy()
    x1, y1, x2, y2 = (2 * v for v in OBJECT)
    query[y1:y2, x1:x2] = (250, 20, 250)
    with ReferenceStore(tmp_path / "refs.sqlite") as store:
        detector = ChangeDetector("hybrid", components=FakeComponents(), store=store)
        lcf = detector.components["lcf"]
        digest = descriptor_digest(detector.cache, lcf)
        for path in paths[:2]:
            assert index_reference(ReferenceMap(store), detector.cache, lcf,
                                   detector.prepare(path), path=str(path), digest=digest)
        drive = Drive(store, detector=detector)
        frame = drive.process(query)
        assert frame.match.reference == str(paths[1]) and frame.match.candidates == 2
        q = quadrant_descriptor(detector.prepare(query).working)
        similarity = [float(q @ quadrant_descriptor(detector.prepare(p).working))
                      for p in paths]
        assert int(np.argmax(similarity[:2])) == 1
        assert frame.match.similarity == pytest.approx(similarity[1], abs=1e-5)
        assert frame.result is not None
        top = frame.result.objects[:1]
        assert top.source_names == ["supervised"]
        assert top.xyxy[0].tolist() == [2 * v for v in OBJECT]
        # A reference added while driving is matched from then on.
        assert drive.add_reference(paths[2])
        third = np.asarray(Image.open(paths[2]))
        assert drive.match(third).reference == str(paths[2])
        assert drive.match(third).similarity == pytest.approx(1.0, abs=1e-5)


def test_aligned_without_a_homography_compares_cells_on_the_finer_map() -> None:
    """A reference without texture (ORB finds nothing to match): ``aligned`` compares its cells
    on ``lcf_fine``'s 16 px cells, each 32 px cell's LOC the mean over its four of the nearest
    reference 16 px cell within two (the brute-force oracle over the fake's mean colours)."""
    yy, xx = np.mgrid[0:IMAGE_SIZE[1], 0:IMAGE_SIZE[0]]
    reference = np.stack([xx * 255 // IMAGE_SIZE[0], yy * 255 // IMAGE_SIZE[1],
                          np.full_like(xx, 90)], axis=-1).astype(np.uint8)
    query = reference.copy()
    x1, y1, x2, y2 = (2 * v for v in OBJECT)
    query[y1:y2, x1:x2] = (250, 20, 250)
    components = FakeComponents()
    detector = ChangeDetector("aligned", components=components)
    result = detector.detect(reference, query)
    assert result.info["alignment"]["found"] is False
    assert result.info["cells_compared_on"] == "lcf_fine"
    assert len(components.fakes["lcf_fine"].computed) == 2
    q, r = (MeanColourCells("oracle", STRIDE // 2).value(detector.prepare(image).working).data
            .astype(np.float64) for image in (query, reference))
    _, fh, fw = q.shape
    fine = np.array([[min(np.linalg.norm(q[:, i, j] - r[:, a, b])
                          for a in range(max(0, i - 2), min(fh, i + 3))
                          for b in range(max(0, j - 2), min(fw, j + 3)))
                      for j in range(fw)] for i in range(fh)])
    expected = fine.reshape(fh // 2, 2, fw // 2, 2).mean(axis=(1, 3))
    grid = [(box, loc) for box, loc, source in zip(result.objects.xyxy, result.object_loc,
                                                   result.objects.source_names, strict=True)
            if source == "grid"]
    assert len(grid) == expected.size
    for box, loc in grid:
        col, row = int(box[0]) // 2 // STRIDE, int(box[1]) // 2 // STRIDE
        assert loc == pytest.approx(expected[row, col], abs=1e-5), (row, col)
