"""The object stage's own detector candidates, with the real YOLO network on real frames: the
``yolo`` component keeps boxes below its confidence (down to its candidate score), its confident
boxes are exactly those of the same network at the confidence threshold (what the methods
compare, so their grids do not move), and the object stage takes the faint ones as candidates
of the query; a small pedestrian pasted into a KITTI frame that YOLO misses in the whole image
is boxed by its sliced detections (enlarged tiles), so it is one of the pair's change objects
(main's object stage had no box of it)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from conftest import SHARED
from objchange.change_stage import collect_evidence, faint_detections, sliced_detections
from objchange.components.config import ComponentConfig
from objchange.components.yolo.component import candidate_confidence, confident
from objchange.components.yolo.detector import YoloDetector
from objchange.core.boxes import iou_matrix, source_code
from objchange.core.change_objects import ORIGINS
from objchange.detector import ChangeDetector
from objchange.methods.registry import MethodInputs
from pasting import cutout, paste

pytestmark = pytest.mark.models

KITTI = SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1/image_l/000002.png"
TRAFFIC = SHARED / "data/cdnet2014/cameraJitter/traffic/input"


@pytest.fixture(scope="module")
def detector() -> ChangeDetector:
    return ChangeDetector()


@pytest.mark.parametrize("path", [KITTI, TRAFFIC / "in001104.jpg"], ids=["kitti", "traffic"])
def test_confident_boxes_are_the_detector_at_its_threshold(detector: ChangeDetector,
                                                           path: object) -> None:
    image = detector.prepare(path)  # type: ignore[arg-type]
    yolo = detector.components["yolo"]
    options = detector.components.config.yolo
    boxes = yolo.compute(image)
    assert candidate_confidence(options) == 0.05 < options.confidence
    assert (boxes.scores >= 0.05).all() and (boxes.scores < options.confidence).any()
    # the oracle: the same network at the threshold, on the image the component gives it
    network = YoloDetector(confidence=options.confidence, backend=yolo.detector.backend)
    seen = image.rgb if image.rgb.shape[1] > image.working.shape[1] else image.working
    expected = network(seen).scaled(image.working_size[0] / seen.shape[1],
                                    image.working_size[1] / seen.shape[0])
    expected = expected[expected.areas > 0]
    kept = confident(boxes, options)
    np.testing.assert_array_equal(kept.xyxy, expected.xyxy)
    np.testing.assert_array_equal(kept.scores, expected.scores)
    assert kept.label_names() == expected.label_names()


def test_faint_query_boxes_are_candidates() -> None:
    detector = ChangeDetector(config=ComponentConfig(long_side=512))
    ref = detector.prepare(SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1/image_r/"
                           "000002.png", name="reference")
    qry = detector.prepare(KITTI, name="query")
    inputs = MethodInputs(detector.method, detector.components, detector.cache, ref, qry)
    output = detector.method.run(inputs, detector.options)
    faint = faint_detections(inputs)
    assert len(faint) and (faint.scores < 0.25).all()
    evidence = collect_evidence(inputs, output)
    c = evidence.candidates
    own = c.origin == ORIGINS.index("native")
    np.testing.assert_array_equal(c.xyxy[own], faint.xyxy)
    assert [c.labels[k] for k in np.flatnonzero(own)] == faint.label_names()
    # the method compared only the confident ones
    compared = output.objects[output.objects.sources == source_code("supervised")]
    assert (compared.scores >= 0.25).all()


K15 = SHARED / "data/kitti2015-stereo-pair/training"


def small_pedestrian() -> tuple[np.ndarray, list[float]]:
    """The KITTI 2015 right frame 46 with a 55 px Penn-Fudan pedestrian pasted in, and its box."""
    frame = np.asarray(Image.open(K15 / "image_3/000046_10.png").convert("RGB"))
    return paste(frame, cutout(SHARED, "FudanPed00001", 1), foot=(700, 260), height=55)


def test_small_pedestrian_found_in_slices(detector: ChangeDetector) -> None:
    query, box = small_pedestrian()
    image = detector.prepare(query)
    assert image.size[0] > image.working_size[0]  # not enlarged: sliced
    s = image.working_size[0] / image.size[0]
    truth = np.array([box]) * s
    yolo = detector.components["yolo"]
    whole = yolo.compute(image)  # every box down to the candidate score
    assert len(whole) == 0 or iou_matrix(whole.xyxy, truth).max() < 0.5
    sliced = sliced_detections(yolo.detector, image)
    width, height = image.working_size
    assert (sliced.xyxy >= 0).all() and (sliced.xyxy[:, [0, 2]] <= width).all()
    assert (sliced.xyxy[:, [1, 3]] <= height).all()
    overlap = iou_matrix(sliced.xyxy, truth)[:, 0]
    assert overlap.max() >= 0.5
    assert sliced.label_names()[int(overlap.argmax())] == "person"
    # an enlarged frame gets none (its detector boxes at its own size are native ones)
    small = detector.prepare(TRAFFIC / "in001104.jpg")
    assert len(sliced_detections(yolo.detector, small)) == 0


def test_small_pedestrian_is_a_change_object(detector: ChangeDetector) -> None:
    query, box = small_pedestrian()
    reference = np.asarray(Image.open(K15 / "image_2/000046_10.png").convert("RGB"))
    changes = detector.detect(reference, query).changes
    assert changes is not None
    found = [o for o in changes.objects
             if iou_matrix(np.array([o.box]), np.array([box]))[0, 0] >= 0.5]
    assert found and (found[0].kind, found[0].image, found[0].label) == ("appeared", "query",
                                                                         "person")
