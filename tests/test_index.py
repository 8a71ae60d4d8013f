"""`objchange index`: killed midway it loses nothing already stored; a rerun adds only the rest."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from objchange.cli import main
from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.core.prepare import prepare_image
from objchange.io.store import ReferenceStore

FRAMES = 8


def created(db: Path) -> dict[tuple[str, str], float]:
    with sqlite3.connect(db, timeout=5) as con:
        rows = con.execute("SELECT image, fingerprint, created FROM entries").fetchall()
    return {(r[0], r[1]): r[2] for r in rows}


def stored(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=5) as con:
            return int(con.execute("SELECT COUNT(*) FROM entries").fetchone()[0])
    except sqlite3.OperationalError:
        return 0

@pytest.mark.models

def test_killed_index_loses_nothing_and_resumes(tmp_path: Path, shared_dir: Path) -> None:
    frames = sorted((shared_dir / "data/kitti-odometry-stereo/KITTI_sequence_2/image_l")
                    .glob("*.png"))[:FRAMES]
    db = tmp_path / "refs.sqlite"
    cmd = [sys.executable, "-m", "objchange", "index", *map(str, frames), "--db", str(db),
           "--methods", "pointwise", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.monotonic() + 300
    while stored(db) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)
    partial = stored(db)
    assert 2 <= partial < FRAMES, f"expected to kill the run midway, it had stored {partial}"

    # What was stored is intact and equals a fresh computation.
    lcf = ComponentSet()["lcf"]
    with ReferenceStore(db) as store:
        assert len(store) == partial
        _, fp = ComponentCache(ComponentSet()).key(prepare_image(frames[0]), lcf)
        done = [f for f in frames if (prepare_image(f).key, fp) in store]
        assert len(done) == partial
        arrays = store.get(prepare_image(done[0]).key, fp)
        assert arrays is not None
        fresh = lcf.compute(prepare_image(done[0]))
        np.testing.assert_allclose(arrays["data"], fresh.data, atol=1e-5)

    # A rerun computes only what is missing: entries stored before the kill stay as they were.
    before = created(db)
    subprocess.run(cmd, check=True, timeout=600)
    after = created(db)
    assert len(after) == FRAMES
    assert all(after[key] == t for key, t in before.items())

@pytest.mark.models

def test_index_json_summary(tmp_path: Path, shared_dir: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    frame = shared_dir / "data/kitti-odometry-stereo/KITTI_sequence_1/image_l/000000.png"
    db = tmp_path / "refs.sqlite"
    args = ["index", str(frame), str(frame), "--db", str(db), "--methods", "pointwise,sift",
            "--json"]
    assert main(args) == 0
    # The same image twice: its two components (lcf, sift) are stored once, and it enters the
    # reference map once.
    assert json.loads(capsys.readouterr().out) == {"images": 2, "added": 2, "entries": 2,
                                                    "mapped": 1, "reference_map": 1,
                                                    "db": str(db)}
    assert main(args) == 0
    again = json.loads(capsys.readouterr().out)
    assert (again["added"], again["mapped"], again["reference_map"]) == (0, 0, 1)
