"""The object stage's pixel-difference candidates on a real pair: the car entering CDnet traffic
frame 1092 at its bottom border, which no detector box or LOC region boxes, is boxed by a
``difference`` candidate (its local LOC and contrast positive), and the pair's change objects
hold it."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SHARED
from objchange.change_stage import collect_evidence, detect_changes, pair_difference
from objchange.components.config import ComponentConfig
from objchange.core.boxes import iou_matrix
from objchange.core.change_objects import FEATURES, ORIGINS
from objchange.detector import ChangeDetector
from objchange.methods.registry import MethodInputs

TRAFFIC = SHARED / "data/cdnet2014/cameraJitter/traffic/input"
#: The car of frame 1092 (CDnet's motion mask: its bounding box, frame pixels).
CAR_1092 = (225.0, 216.0, 320.0, 240.0)

pytestmark = pytest.mark.models


@pytest.fixture(scope="module")
def pair() -> tuple[ChangeDetector, MethodInputs]:
    # a 512 px working size (still enlarging the 320 x 240 frame) keeps the LCF maps cheap
    detector = ChangeDetector(config=ComponentConfig(long_side=512))
    ref = detector.prepare(TRAFFIC / "in000900.jpg", name="reference")
    qry = detector.prepare(TRAFFIC / "in001092.jpg", name="query")
    return detector, MethodInputs(detector.method, detector.components, detector.cache, ref, qry)


def working_truth(inputs: MethodInputs) -> np.ndarray:
    q = inputs.query_image
    sx, sy = q.working_size[0] / q.image_size[0], q.working_size[1] / q.image_size[1]
    return np.array([CAR_1092]) * [sx, sy, sx, sy]


def test_the_entering_car_is_boxed_by_a_difference_region_only(
        pair: tuple[ChangeDetector, MethodInputs]) -> None:
    detector, inputs = pair
    output = detector.method.run(inputs, detector.options)
    truth = working_truth(inputs)
    evidence = collect_evidence(inputs, output, detector.components["yolo"].detector)
    c = evidence.candidates
    overlap = iou_matrix(c.xyxy, truth)[:, 0]
    difference = c.origin == ORIGINS.index("difference")
    assert overlap[difference].max() >= 0.7
    assert overlap[~difference].max() < 0.5  # no detector box, LOC region or reference box
    best = int(np.flatnonzero(difference)[overlap[difference].argmax()])
    features = dict(zip(FEATURES, evidence.features[best], strict=True))
    assert features["is_difference"] == 1.0
    assert features["difference_own_loc"] > 0 and features["difference_contrast"] > 0
    # the regions are those of the map at the query's working pixels
    pixels = pair_difference(inputs, output)
    regions = pixels.regions()
    np.testing.assert_array_equal(c.xyxy[difference], regions.xyxy)
    assert 0 < regions.spread < 1


def test_the_entering_car_is_a_change_object(pair: tuple[ChangeDetector, MethodInputs]) -> None:
    detector, inputs = pair
    output = detector.method.run(inputs, detector.options)
    changes = detect_changes(inputs, output)
    q = inputs.query_image
    boxes = np.array([o.box for o in changes.objects[:10] if o.image == "query"])
    assert len(boxes) and iou_matrix(boxes, np.array([CAR_1092])).max() >= 0.5
    assert changes.changed
    assert q.image_size == (320, 240)
