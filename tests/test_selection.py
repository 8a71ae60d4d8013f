"""The paper's selection of unsupervised proposals and the proposals' detection rate, on
hand-worked cases."""

from __future__ import annotations

import numpy as np
import pytest

from objchange.components.bing.selection import select_indices, select_proposals
from objchange.core.boxes import Boxes
from recall import detection_rate


def boxes() -> Boxes:
    return Boxes.create(
        [
            [0, 0, 100, 100],    # 0: 10,000 px
            [0, 0, 50, 50],      # 1: 2,500 px, too small
            [5, 0, 105, 100],    # 2: IoU with 0 = 9,500 / 10,500 = 0.905 -> suppressed after 0
            [200, 0, 300, 150],  # 3: 15,000 px
            [0, 0, 200, 200],    # 4: 40,000 px, too large
            [50, 0, 150, 100],   # 5: IoU with 0 = 5,000 / 15,000 = 0.333 -> kept
        ],
        scores=[0.1, 0.9, 0.8, 0.2, 0.3, 0.4],
    )


def test_area_then_nms_in_the_given_order() -> None:
    assert select_indices(boxes()).tolist() == [0, 3, 5]
    # The order given decides, not the scores: box 2 first suppresses box 0.
    order = np.array([2, 0, 3, 5, 1, 4])
    assert order[select_indices(boxes()[order])].tolist() == [2, 3, 5]
    picked = select_proposals(boxes())
    assert picked.scores.tolist() == pytest.approx([0.1, 0.2, 0.4])


def test_bounds_and_threshold_are_options() -> None:
    b = boxes()
    assert select_indices(b, min_area=0, max_area=1e9).tolist() == [0, 1, 3, 4, 5]
    assert select_indices(b, iou_threshold=0.95).tolist() == [0, 2, 3, 5]
    assert select_indices(b, min_area=5_000, max_area=5_000).tolist() == []
    assert len(select_proposals(Boxes.empty())) == 0
    with pytest.raises(ValueError, match="min_area, max_area"):
        select_indices(b, min_area=10, max_area=5)


def test_detection_rate() -> None:
    truth = np.array([[0, 0, 10, 10], [20, 20, 30, 30]], np.float32)
    props = np.array([[100, 100, 110, 110], [0, 0, 10, 12], [20, 20, 40, 40]], np.float32)
    # IoU: box 1 vs truth 0 = 100 / 120 = 0.83; box 2 vs truth 1 = 100 / 400 = 0.25.
    assert detection_rate(props, truth) == (1, 2)
    assert detection_rate(props, truth, top=1) == (0, 2)
    assert detection_rate(props, truth, iou=0.2) == (2, 2)
    assert detection_rate(props, np.zeros((0, 4))) == (0, 0)
    assert detection_rate(np.zeros((0, 4)), truth) == (0, 2)
    with pytest.raises(ValueError, match="top"):
        detection_rate(props, truth, top=-1)
