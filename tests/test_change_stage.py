"""The object stage on real pairs with the real models: the demo's cat is one labelled change
object, a KITTI stereo pair of one instant has no change, a pedestrian pasted into the reference
only is boxed in the reference as disappeared; the result and result.json carry them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import SHARED
from objchange.core.boxes import iou_matrix
from objchange.datasets.demo import CHANGE_BOX, demo_pair
from objchange.detector import ChangeDetector
from objchange.render.info import verdict_line
from pasting import cutout, paste


@pytest.fixture(scope="module")
def detector(real_models: None) -> ChangeDetector:
    return ChangeDetector()


def iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return float(iou_matrix(np.array([a]), np.array([b]))[0, 0])


def test_demo_cat_is_one_labelled_change_object(detector: ChangeDetector) -> None:
    pair = demo_pair()
    result = detector.detect(pair.reference, pair.query)
    changes = result.changes
    assert changes is not None and changes.changed
    best = changes.objects[0]
    assert (best.kind, best.image, best.label) == ("appeared", "query", "cat")
    assert iou(best.box, CHANGE_BOX) >= 0.5
    # one box around the cat: no other confident object overlaps it
    others = [o for o in changes.objects[1:] if o.score >= changes.threshold]
    assert all(iou(o.box, best.box) < 0.3 for o in others)
    assert result.to_json()["changes"] == changes.to_json()
    assert verdict_line(changes).startswith("changed: yes (score ")
    assert "new cat" in verdict_line(changes)


def test_kitti_stereo_pair_of_one_instant_has_no_change(detector: ChangeDetector) -> None:
    folder = SHARED / "data/kitti-odometry-stereo/KITTI_sequence_2"
    result = detector.detect(folder / "image_l/000022.png", folder / "image_r/000022.png")
    changes = result.changes
    assert changes is not None and not changes.changed
    assert changes.score < changes.threshold
    assert verdict_line(changes).startswith("changed: no (score ")


def test_pedestrian_in_the_reference_only_disappeared(detector: ChangeDetector,
                                                      tmp_path: Path) -> None:
    root = SHARED / "data/kitti2015-stereo-pair/training"
    reference = np.asarray(Image.open(root / "image_2/000046_10.png").convert("RGB"))
    query = np.asarray(Image.open(root / "image_3/000046_10.png").convert("RGB"))
    reference, box = paste(reference, cutout(SHARED, "FudanPed00001", 1), foot=(300, 300),
                           height=150)
    result = detector.detect(reference, query)
    changes = result.changes
    assert changes is not None and changes.changed
    gone = [o for o in changes.objects if o.kind == "disappeared"]
    assert gone and gone[0].image == "reference" and gone[0].label == "person"
    assert iou(gone[0].box, tuple(box)) >= 0.5
