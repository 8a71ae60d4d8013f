"""`objchange evaluate --methods`: the same metrics serially and with workers (Dask:
test_dask_cluster.py); a killed run resumes without recomputing; the report references real
pictures."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from conftest import SHARED
from objchange.cli import main
from objchange.io.manifest import load_manifest
from pasting import pasted_kitti_manifest

METHODS = "hybrid,pointwise,sift"


@pytest.fixture(scope="module")
def manifest(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pasted_kitti_manifest(SHARED, tmp_path_factory.mktemp("set"))


def metrics(out: Path) -> dict[str, object]:
    return json.loads((out / "metrics.json").read_text())["methods"]  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def serial(real_models: None, manifest: Path,
           tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("serial")
    assert main(["evaluate", str(manifest), "--methods", METHODS, "--out", str(out),
                 "--quiet"]) == 0
    return out


def test_serial_run_writes_metrics_report_and_pictures(serial: Path) -> None:
    m = metrics(serial)
    assert list(m) == ["hybrid", "pointwise", "sift"]
    for name, entry in m.items():
        assert entry["per_pair"]["nochange"] is None, name  # type: ignore[index]
        assert 0 < entry["mAP"] <= 1  # type: ignore[index, operator]
    loaded: dict[str, dict[str, Any]] = json.loads((serial / "metrics.json").read_text())[
        "methods"]
    pixels = {name: entry["pixel"] for name, entry in loaded.items()}
    for name, pixel in pixels.items():
        assert set(pixel) == {"F1", "precision", "recall", "IoU", "threshold"}, name
        assert 0 < pixel["F1"] <= 1, name
    assert m["hybrid"]["per_pair"]["colour"] > 0.3  # type: ignore[index]
    page = (serial / "report.html").read_text()
    assert "<th>F1/img</th>" in page
    assert f"<td>{100 * pixels['hybrid']['F1']:.1f}</td>" in page
    sources = re.findall(r'src="([^"]+)"', page)
    # per pair: the panel (reference | query | hybrid), the ground truth, the two other methods
    assert "pr_curves.png" in sources and len(sources) == 1 + 3 * (2 + 2)
    for src in sources:
        assert (serial / src).is_file(), src
    panels = [s for s in sources if s.endswith("/panel.jpg")]
    assert len(panels) == 3
    with Image.open(serial / panels[0]) as im:
        assert im.size[0] > 2.5 * im.size[1]
    assert "Best pairs" in page and "Proposed (H)" in page
    with Image.open(serial / "pr_curves.png") as im:
        assert im.size[0] > 300


def test_serial_run_writes_stage_timings(serial: Path) -> None:
    from objchange.core.timings import STAGES

    times = json.loads((serial / "timings.json").read_text())
    n_pairs = len(metrics(serial)["hybrid"]["per_pair"])  # type: ignore[arg-type]
    assert times["pairs"] == n_pairs and 0 < times["images"] <= 2 * n_pairs
    images, pairs = times["image_stages_s"], times["pair_stages_s"]
    for stages in (images, pairs):
        assert list(stages) == [*STAGES, "total"]
        assert stages["total"] == pytest.approx(sum(stages[s] for s in STAGES))
    # image tasks compute every component; pair tasks read them back and run the LOC stage
    assert all(images[s] > 0 for s in ("prepare", "lcf", "yolo", "bing", "keypoints"))
    assert images["loc"] == images["reference"] == 0
    assert images["write"] > 0  # the pictures' thumbnails
    assert all(pairs[s] > 0 for s in ("prepare", "lcf", "loc", "write", "reference"))
    assert times["wall_s"] > 0


def test_warm_run_without_pictures_decodes_no_image(manifest: Path, serial: Path, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """With the store filled (the serial run's) and --no-pictures, evaluate recalls every
    image's key from the store and reads its components; an image is decoded only for what
    needs its pixels (a spy that calls through to read_image): each query once, for its
    pixel-level map, and each reference once, for the detector boxes of its own size or its
    tiles that hybrid's change objects weigh (not stored). The metrics, grids and maps are the
    serial run's."""
    from objchange.core import prepare

    decoded: list[str] = []
    original = prepare.read_image

    def counting_read(image: Any, **kwargs: Any) -> Any:
        decoded.append(str(image))
        return original(image, **kwargs)

    monkeypatch.setattr(prepare, "read_image", counting_read)
    out = tmp_path / "warm"
    assert main(["evaluate", str(manifest), "--methods", METHODS, "--out", str(out), "--db",
                 str(serial / "store.sqlite"), "--no-pictures", "--quiet"]) == 0
    pairs = load_manifest(manifest).pairs
    queries = [Path(str(p.query)).name for p in pairs]
    references = {Path(str(p.reference)).name for p in pairs}
    assert sorted(Path(d).name for d in decoded) == sorted([*queries, *references])
    assert metrics(out) == metrics(serial)
    maps = sorted((serial / "pixels").rglob("*.npy"))
    assert len(maps) == len(queries) * len(METHODS.split(","))
    for grid in [*(serial / "predictions").rglob("*.npy"), *maps]:
        np.testing.assert_array_equal(np.load(grid), np.load(out / grid.relative_to(serial)))
    written = sorted(p.name for p in (out / "pairs").rglob("*") if p.is_file())
    assert written == ["info.json"] * 3
    assert re.findall(r'src="([^"]+)"', (out / "report.html").read_text()) == ["pr_curves.png"]


def test_damaged_entry_is_recomputed_and_replaced(manifest: Path, serial: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """A damaged store entry is found by the pair phase: the pair task recomputes it, the
    client replaces it (and says so), and the metrics stay the serial run's."""
    import shutil
    import sqlite3

    from objchange.io.store import ReferenceStore

    db = tmp_path / "store.sqlite"
    shutil.copy(serial / "store.sqlite", db)
    with sqlite3.connect(db) as con:
        con.execute("UPDATE entries SET payload = x'00' WHERE rowid = 1")
        (image, fp), = con.execute("SELECT image, fingerprint FROM entries WHERE rowid = 1")
    capsys.readouterr()
    assert main(["evaluate", str(manifest), "--methods", METHODS, "--out",
                 str(tmp_path / "out"), "--db", str(db), "--no-pictures", "--quiet"]) == 0
    said = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(said) == 1 and "recomputes it and it is replaced" in said[0], said
    assert metrics(tmp_path / "out") == metrics(serial)
    with ReferenceStore(db) as store:
        assert store.get(image, fp) is not None


def test_workers_give_identical_metrics(manifest: Path, serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "workers"
    assert main(["evaluate", str(manifest), "--methods", METHODS, "--out", str(out),
                 "--workers", "2", "--quiet"]) == 0
    assert metrics(out) == metrics(serial)
    for grid in (serial / "predictions").rglob("*.npy"):
        np.testing.assert_array_equal(np.load(grid), np.load(out / grid.relative_to(serial)))


def test_killed_run_resumes_without_recomputing(manifest: Path, serial: Path,
                                                tmp_path: Path) -> None:
    out = tmp_path / "resume"
    cmd = [sys.executable, "-m", "objchange", "evaluate", str(manifest), "--methods", METHODS,
           "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True)
    first = out / "predictions" / "sift" / "colour.npy"
    deadline = time.monotonic() + 300
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)
    assert first.exists() and not (out / "metrics.json").exists()
    done = {p: p.stat().st_mtime_ns for p in (out / "predictions").rglob("*.npy")}
    assert 0 < len(done) < 9
    # What kill -9 leaves of atomic writes (temporary siblings) goes on the resumed run.
    (out / "predictions" / "sift" / ".gray.npy.k1a2b3.tmp").write_bytes(b"partial")
    (out / "pairs").mkdir(exist_ok=True)
    (out / "pairs" / ".report.html.x9y8.tmp").write_bytes(b"partial")
    subprocess.run(cmd, check=True, timeout=600)
    assert metrics(out) == metrics(serial)
    assert not [p for p in out.rglob(".*.tmp")]
    assert all(p.stat().st_mtime_ns == t for p, t in done.items())
    # A third run has nothing left to compute.
    again = subprocess.run(cmd, check=True, timeout=600, capture_output=True, text=True)
    assert "(0 computed now, 3 already done)" in again.stdout
