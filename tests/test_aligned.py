"""The ``aligned`` method on a real pair where the paper's global nearest neighbour fails: a new
pedestrian in the query that looks like a pedestrian standing elsewhere in the reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.detector import ChangeDetector
from objchange.eval.protocol import change_cells, pair_scores
from objchange.methods.registry import get_method
from pasting import cutout, paste


@pytest.fixture(scope="module")
def lookalike_pair(shared_dir: Path) -> tuple[np.ndarray, np.ndarray, list[list[float]]]:
    """KITTI 2015 stereo pair (left: reference, right: query); the same Penn-Fudan pedestrian
    stands on the left of the reference and, new, on the right of the query."""
    root = shared_dir / "data/kitti2015-stereo-pair/training"
    reference = np.asarray(Image.open(root / "image_2/000046_10.png").convert("RGB"))
    query = np.asarray(Image.open(root / "image_3/000046_10.png").convert("RGB"))
    person = cutout(shared_dir, "FudanPed00001", 1)
    reference, _ = paste(reference, person, foot=(250, 330), height=170)
    query, _ = paste(query, person, foot=(250, 330), height=170)  # in both: no change
    query, new = paste(query, person, foot=(900, 330), height=170)  # the change
    return reference, query, [new]


def test_aligned_ranks_a_lookalike_new_object_above_hybrid(
        lookalike_pair: tuple[np.ndarray, np.ndarray, list[list[float]]]) -> None:
    reference, query, changes = lookalike_pair
    hybrid = ChangeDetector("hybrid")
    aligned = hybrid.for_method("aligned")
    h = hybrid.detect(reference, query)
    a = aligned.detect(reference, query)
    truth = change_cells(np.array(changes), a.grid)
    ap_h, ap_a = pair_scores(h.loc, truth).ap, pair_scores(a.loc, truth).ap
    assert ap_h is not None and ap_a is not None
    assert ap_a > ap_h + 0.1, (ap_a, ap_h)
    assert a.info["alignment"]["found"] is True and a.info["alignment"]["inliers"] >= 50


def test_aligned_is_registered_as_ours() -> None:
    m = get_method("aligned")
    assert not m.paper and m.components == ("lcf", "yolo", "bing")
    assert "homography" in m.description
