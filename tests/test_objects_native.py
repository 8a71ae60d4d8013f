"""The object stage's detector boxes at an image's own size (``native_detections``) with the real
YOLO network: a car filling a 320 x 240 CDnet traffic frame that YOLO misses in the enlarged
1024 x 768 working image it finds at the frame's own size, boxed where the CDnet ground truth
has it (in working pixels); a KITTI frame larger than its working image gets none; the
candidates of a pair carry them as the ``native`` origin, and the car is the pair's best change
object, labelled ``car``."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SHARED
from objchange.change_stage import collect_evidence, faint_detections, native_detections
from objchange.components.config import ComponentConfig
from objchange.components.yolo.component import confident
from objchange.core.boxes import concatenate, iou_matrix
from objchange.core.change_objects import FEATURES, ORIGINS
from objchange.detector import ChangeDetector
from objchange.methods.registry import MethodInputs

TRAFFIC = SHARED / "data/cdnet2014/cameraJitter/traffic/input"
#: The car of frame 1104 (CDnet's motion mask: its bounding box, frame pixels).
CAR_1104 = (76.0, 50.0, 221.0, 163.0)


pytestmark = pytest.mark.models


@pytest.fixture(scope="module")
def detector() -> ChangeDetector:
    return ChangeDetector()


def working_box(box: tuple[float, ...], size: tuple[int, int], working: tuple[int, int]
                ) -> np.ndarray:
    sx, sy = working[0] / size[0], working[1] / size[1]
    return np.array([box]) * [sx, sy, sx, sy]


def test_car_of_a_small_frame_found_at_its_own_size(detector: ChangeDetector) -> None:
    image = detector.prepare(TRAFFIC / "in001104.jpg")
    assert image.size == (320, 240) and image.working_size == (1024, 768)
    truth = working_box(CAR_1104, image.size, image.working_size)
    yolo = detector.components["yolo"]
    enlarged = confident(yolo.compute(image), detector.components.config.yolo)
    assert len(enlarged) == 0 or iou_matrix(enlarged.xyxy, truth).max() < 0.5
    found = native_detections(yolo.detector, image)
    overlap = iou_matrix(found.xyxy, truth)[:, 0]
    assert overlap.size and overlap.max() >= 0.5
    assert found.label_names()[int(overlap.argmax())] == "car"
    # the same boxes as the network on the frame itself, scaled by the working size's factor
    own = yolo.detector(image.rgb)
    np.testing.assert_allclose(found.xyxy, own.xyxy * np.array([3.2, 3.2, 3.2, 3.2]),
                               rtol=1e-5)


def test_frame_larger_than_its_working_image_gets_none(detector: ChangeDetector) -> None:
    image = detector.prepare(SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1/image_l/"
                             "000002.png")
    assert image.rgb.shape[1] > image.working_size[0]
    assert len(native_detections(detector.components["yolo"].detector, image)) == 0


def test_pair_candidates_carry_the_native_boxes() -> None:
    # a 512 px working size (still enlarging the frame) keeps the LCF maps cheap
    detector = ChangeDetector(config=ComponentConfig(long_side=512))
    ref = detector.prepare(TRAFFIC / "in000900.jpg", name="reference")
    qry = detector.prepare(TRAFFIC / "in001104.jpg", name="query")
    inputs = MethodInputs(detector.method, detector.components, detector.cache, ref, qry)
    output = detector.method.run(inputs, detector.options)
    network = detector.components["yolo"].detector
    without = collect_evidence(inputs, output)
    evidence = collect_evidence(inputs, output, network)
    native = evidence.candidates.origin == ORIGINS.index("native")
    # without the network, the native origin holds the query's faint boxes only
    faint = faint_detections(inputs)
    np.testing.assert_array_equal(
        without.candidates.xyxy[without.candidates.origin == ORIGINS.index("native")],
        faint.xyxy)
    expected = concatenate([faint, native_detections(network, qry)])
    np.testing.assert_allclose(evidence.candidates.xyxy[native], expected.xyxy, rtol=1e-6)
    assert [evidence.candidates.labels[k] for k in np.flatnonzero(native)] == \
        expected.label_names()
    flag = evidence.features[:, FEATURES.index("is_native")]
    np.testing.assert_array_equal(flag, native.astype(float))
    truth = working_box(CAR_1104, qry.size, qry.working_size)
    assert (iou_matrix(evidence.candidates.xyxy[native], truth) >= 0.5).any()
    assert (evidence.candidates.own_loc[native] > 0).all()


def test_traffic_car_is_the_best_change_object(detector: ChangeDetector) -> None:
    result = detector.detect(TRAFFIC / "in000900.jpg", TRAFFIC / "in001104.jpg")
    changes = result.changes
    assert changes is not None and changes.changed
    best = changes.objects[0]
    assert (best.kind, best.image, best.label) == ("appeared", "query", "car")
    assert iou_matrix(np.array([best.box]), np.array([CAR_1104]))[0, 0] >= 0.5
