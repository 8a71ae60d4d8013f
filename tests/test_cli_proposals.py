"""``objchange proposals``: JSON and table output on a real photograph, bad images, options."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.cli import main
from objchange.core.boxes import iou_matrix
from objchange.io.weights import resolve

pytestmark = pytest.mark.slow

KITTI2015_CAR = [611, 182, 840, 265]  # checked by eye; see tests/test_yolo.py


@pytest.fixture(scope="module")
def kitti_colour(shared_dir: Path) -> Path:
    return shared_dir / "data/kitti2015-stereo-pair/training/image_2/000046_10.png"


def test_json_output(kitti_colour: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["proposals", str(kitti_colour), "--source", "yolo", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["image"] == [1242, 375]
    assert set(doc) == {"image", "boxes"}
    scores = [b["score"] for b in doc["boxes"]]
    assert scores == sorted(scores, reverse=True) and min(scores) >= 0.25
    for b in doc["boxes"]:
        assert set(b) == {"xyxy", "score", "label", "source"}
        x1, y1, x2, y2 = b["xyxy"]
        assert 0 <= x1 <= x2 <= 1242 and 0 <= y1 <= y2 <= 375
        assert b["source"] == "supervised"
    cars = np.array([b["xyxy"] for b in doc["boxes"] if b["label"] == "car"], np.float32)
    assert iou_matrix(np.array([KITTI2015_CAR], np.float32), cars).max() >= 0.5


def test_table_output_and_thresholds(kitti_colour: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["proposals", str(kitti_colour), "--confidence", "0.6", "--nms", "0.3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("1242 x 375, 2 yolo proposals")
    assert lines[1].split() == ["#", "x1", "y1", "x2", "y2", "score", "label", "source"]
    rows = [ln.split() for ln in lines[2:]]
    assert [r[-1] for r in rows] == ["supervised", "supervised"]
    assert all(float(r[5]) >= 0.6 for r in rows)


def test_user_cfg_and_weights(kitti_colour: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg, weights = resolve("yolo", "cfg").path, resolve("yolo", "weights").path
    assert main(["proposals", str(kitti_colour), "--json", "--yolo-cfg", str(cfg),
                 "--yolo-weights", str(weights), "--yolo-input-long-side", "416"]) == 0
    assert json.loads(capsys.readouterr().out)["image"] == [1242, 375]
    assert main(["proposals", str(kitti_colour), "--yolo-cfg", str(cfg)]) == 2
    assert "--yolo-cfg, --yolo-weights: expected both or neither" in capsys.readouterr().err


def test_grayscale_image(tmp_path: Path, kitti_colour: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:
    gray = tmp_path / "gray.png"
    Image.open(kitti_colour).convert("L").save(gray)
    assert main(["proposals", str(gray), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["image"] == [1242, 375]
    assert any(b["label"] == "car" for b in doc["boxes"])


def _zero_width_png() -> bytes:
    """A PNG whose header says 0 x 5 pixels (PIL cannot write one)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 0, 5, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b""))


@pytest.mark.parametrize(("content", "message"), [
    (None, "IMAGE: no such image file"),
    (_zero_width_png(), "IMAGE: cannot read"),
    (b"", "IMAGE: cannot read"),
    (b"\x89PNG\r\n\x1a\n truncated", "IMAGE: cannot read"),
    (b"just text", "IMAGE: cannot read"),
])
def test_bad_images_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                           content: bytes | None, message: str) -> None:
    path = tmp_path / "bad.png"
    if content is not None:
        path.write_bytes(content)
    assert main(["proposals", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("objchange proposals: error: ") and message in err


def test_unknown_source_is_a_usage_error(kitti_colour: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["proposals", str(kitti_colour), "--source", "selective-search"])
    assert info.value.code == 2
    assert "invalid choice: 'selective-search'" in capsys.readouterr().err
