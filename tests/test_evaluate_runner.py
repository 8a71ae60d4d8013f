"""`objchange evaluate` end to end without models or ../shared: the ``sift`` method on a synthetic
manifest, serially and with worker processes; each pair's AP against a brute-force AP of the
grid the run wrote, over change cells worked out by hand."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from objchange.cli import main
from objchange.io.manifest import pair_record, write_manifest
from synthetic import scene
from test_evaluate import brute_ap

#: 512 x 384 images at working long side 256: an 8 x 6 grid of 64 px cells in image pixels.
SIZE, LONG_SIDE, GRID = (512, 384), "256", (6, 8)
#: Each changed pair's new object, on whole cells (rows 2-4 x columns 2-3; rows 0-1 x column 6),
#: and its change box: the left one's takes in an unchanged column of cells too (4), so that
#: its AP is below 1.
OBJECTS = {"left": (128, 128, 256, 320), "right": (384, 0, 448, 128)}
BOXES = {"left": (128, 128, 320, 320), "right": (384, 0, 448, 128)}
TRUTH = {"left": (slice(2, 5), slice(2, 5)), "right": (slice(0, 2), slice(6, 7))}


def manifest(folder: Path) -> Path:
    """Three pairs over one scene: a new striped object in two places, and no change."""
    reference = scene(SIZE)
    Image.fromarray(reference).save(folder / "reference.png")
    records = [pair_record("same", folder / "reference.png", folder / "reference.png", [],
                           base=folder)]
    for name, (x1, y1, x2, y2) in OBJECTS.items():
        query = reference.copy()
        query[y1:y2, x1:x2] = 20
        query[y1:y2:8, x1:x2] = 230
        Image.fromarray(query).save(folder / f"{name}.png")
        records.append(pair_record(name, folder / "reference.png", folder / f"{name}.png",
                                   [BOXES[name]], base=folder))
    return write_manifest(folder / "manifest.json", records)


def evaluate(path: Path, out: Path, *extra: str) -> dict[str, Any]:
    assert main(["evaluate", str(path), "--methods", "sift", "--long-side", LONG_SIDE,
                 "--no-pictures", "--quiet", "--out", str(out), *extra]) == 0
    methods: dict[str, Any] = json.loads((out / "metrics.json").read_text())["methods"]
    return methods


def test_sift_evaluation_scores_each_pair_as_brute_force_and_workers_agree(
        tmp_path: Path) -> None:
    (tmp_path / "set").mkdir()
    path = manifest(tmp_path / "set")
    serial = evaluate(path, tmp_path / "serial")
    assert list(serial) == ["sift"]
    per_pair = serial["sift"]["per_pair"]
    assert per_pair["same"] is None  # no change cells: no AP, left out of the mean
    for name, cells in TRUTH.items():
        grid = np.load(tmp_path / "serial" / "predictions" / "sift" / f"{name}.npy")
        assert grid.shape == GRID
        truth = np.zeros(GRID, bool)
        truth[cells] = True
        assert per_pair[name] == pytest.approx(brute_ap(grid, truth, np.ones(GRID, bool)))
        # The new object's cells are the most changed: its AP is well above chance.
        assert per_pair[name] > 0.5
    assert per_pair["left"] < 1 and per_pair["right"] == 1
    assert serial["sift"]["mAP"] == pytest.approx((per_pair["left"] + per_pair["right"]) / 2)
    workers = evaluate(path, tmp_path / "workers", "--workers", "2")
    assert workers["sift"]["per_pair"] == per_pair
    assert workers["sift"]["mAP"] == serial["sift"]["mAP"]
    for name in ("same", *OBJECTS):
        np.testing.assert_array_equal(
            np.load(tmp_path / "workers" / "predictions" / "sift" / f"{name}.npy"),
            np.load(tmp_path / "serial" / "predictions" / "sift" / f"{name}.npy"))
