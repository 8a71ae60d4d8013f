"""The ``aligned`` method on a real pair where the paper's global nearest neighbour fails: a new
pedestrian in the query that looks like a pedestrian standing elsewhere in the reference."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.cli import main
from objchange.detector import ChangeDetector
from objchange.eval.protocol import change_cells, pair_scores
from objchange.methods.registry import get_method
from objchange.render.info import alignment_line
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

@pytest.mark.models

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
    assert not m.paper and m.components == ("lcf", "lcf_fine", "yolo", "bing")
    assert "homography" in m.description

@pytest.mark.models

def test_detect_prints_the_alignment(
        lookalike_pair: tuple[np.ndarray, np.ndarray, list[list[float]]], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    reference, query, _ = lookalike_pair
    paths = []
    for name, image in (("reference", reference), ("query", query)):
        paths.append(tmp_path / f"{name}.png")
        Image.fromarray(image).save(paths[-1])
    assert main(["detect", str(paths[0]), str(paths[1]), "--out", str(tmp_path / "out")]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("alignment:")]
    info = json.loads((tmp_path / "out" / "result.json").read_text())["info"]["alignment"]
    assert lines == [alignment_line({"alignment": info})]
    assert lines[0].startswith(f"alignment: homography found ({info['inliers']} inliers of "
                               f"{info['matches']} matches, median error ")


def test_alignment_line_by_hand() -> None:
    found = {"model": "homography", "found": True, "matches": 655, "inliers": 412,
             "error_px": 1.3149}
    missing = {"model": "similarity", "found": False, "matches": 3, "inliers": 0,
               "error_px": None}
    assert alignment_line({"alignment": found}) == (
        "alignment: homography found (412 inliers of 655 matches, median error 1.31 px)")
    assert alignment_line({"alignment": missing}) == (
        "alignment: similarity not found (3 matches); compared at the identity only")
    assert alignment_line({"window_radius": 1}) is None
