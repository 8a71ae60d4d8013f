"""``objchange bing train`` and ``objchange proposals --source bing`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from objchange.cli import main
from objchange.components.bing.detect import load_bing
from objchange.components.bing.model import available_colors, load_model
from objchange.components.bing.train import TrainingImage, write_training_list
from objchange.core.image import read_image
from objchange.datasets.pennfudan_annotations import read_annotations

KITTI = "data/kitti2015-stereo-pair/training/image_2/000046_10.png"


def test_bing_train_writes_an_opencv_model(
    shared_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    annotations = read_annotations(shared_dir / "data" / "PennFudanPed")[1:40:4]
    listing = write_training_list(tmp_path / "list.json",
                                  [TrainingImage(a.image, a.xyxy) for a in annotations])
    out = tmp_path / "model"
    code = main(["bing", "train", str(listing), "--out", str(out), "--color", "i",
                 "--long-sides", "256,128", "--min-positives", "4", "--stage2-per-size", "30"])
    assert code == 0
    assert available_colors(out) == ("i",)
    printed = capsys.readouterr().out
    assert "trained on 10 images" in printed and "ObjNessB2W8I.wS2.yml.gz" in printed
    model = load_model(out, "i")
    assert model.size_indices.size >= 2 and np.abs(model.filter).sum() > 0


def test_bing_train_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"pairs": []}')
    assert main(["bing", "train", str(bad), "--out", str(tmp_path / "m")]) == 2
    assert "expected a JSON list" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["bing", "train", str(bad), "--out", str(tmp_path), "--long-sides", "100"])
    assert "multiples of 32" in capsys.readouterr().err


@pytest.mark.models
def test_proposals_source_bing_json(
    shared_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    voc = shared_dir / "models" / "bing-voc2007"
    image = shared_dir / KITTI
    code = main(["proposals", str(image), "--source", "bing", "--bing-model", str(voc),
                 "--color", "hsv", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    expected = load_bing(voc, color="hsv")(read_image(image))
    assert doc["image"] == [1242, 375]
    assert len(doc["boxes"]) == len(expected)
    np.testing.assert_array_equal(np.array([b["xyxy"] for b in doc["boxes"]], np.float32),
                                  expected.xyxy)
    assert doc["boxes"][0]["source"] == "unsupervised"
    assert doc["boxes"][0]["score"] == pytest.approx(float(expected.scores[0]))

@pytest.mark.models

def test_proposals_source_bing_default_model_and_errors(
    shared_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    image = str(shared_dir / KITTI)
    assert main(["proposals", image, "--source", "bing", "--bing-per-size", "5"]) == 0
    assert "bing proposals" in capsys.readouterr().out
    assert main(["proposals", image, "--source", "bing", "--confidence", "0.5"]) == 2
    assert "--confidence: not an option of --source bing" in capsys.readouterr().err
    assert main(["proposals", image, "--source", "bing", "--bing-model", "/nonexistent"]) == 2
    assert "model_dir" in capsys.readouterr().err
