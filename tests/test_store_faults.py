"""The store on a nearly full disk and on a read-only mount (issue 19, T3 / W1): ``index`` whose
components are all stored but whose reference map does not fit is exit code 3 with one line
(not SQLite's "cannot rollback" traceback), and the store stays whole, whatever the space left."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from faults import run_on_full_disk
from objchange.cli import main

FRAMES = "data/cdnet2014/baseline/pedestrians/input"


@pytest.fixture(scope="module")
def indexed(shared_dir: Path, tmp_path_factory: pytest.TempPathFactory
            ) -> tuple[Path, list[str]]:
    """A store holding both frames' components but no reference map, and the frames."""
    frames = [str(shared_dir / FRAMES / f"in{n:06d}.jpg") for n in (301, 302)]
    path = tmp_path_factory.mktemp("store") / "base.sqlite"
    assert main(["index", *frames, "--db", str(path), "--methods", "sift", "--long-side",
                 "256", "--quiet"]) == 0
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("DROP TABLE refmap_images")
    db.execute("DROP TABLE refmap_descriptors")
    db.execute("PRAGMA journal_mode = DELETE")
    db.execute("VACUUM")
    db.close()
    return path, frames


SWEEP = """
import contextlib, io, json, os, shutil, sqlite3
from pathlib import Path
from objchange.cli import main
folder, base, frames = Path({folder!r}), Path({base!r}), {frames!r}
store = folder / "s.sqlite"
for margin_kib in {margins!r}:
    for p in folder.iterdir():
        p.unlink()
    shutil.copy(base, store)
    st = os.statvfs(folder)
    with open(folder / "filler", "wb") as f:  # leaves margin_kib KiB free
        f.write(bytes(st.f_bavail * st.f_frsize - margin_kib * 1024))
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["index", *frames, "--db", str(store), "--methods", "sift",
                     "--long-side", "256", "--quiet"])
    (folder / "filler").unlink()
    db = sqlite3.connect(store)
    check = db.execute("PRAGMA integrity_check").fetchone()[0]
    entries = db.execute("SELECT COUNT(*) FROM entries").fetchone()[0]
    tables = {{r[0] for r in db.execute("SELECT name FROM sqlite_master")}}
    mapped = (db.execute("SELECT COUNT(*) FROM refmap_images").fetchone()[0],
              db.execute("SELECT COUNT(*) FROM refmap_descriptors").fetchone()[0]
              ) if "refmap_images" in tables else (0, 0)
    db.close()
    print(json.dumps({{"margin": margin_kib, "code": code, "err": err.getvalue(),
                      "check": check, "entries": entries, "mapped": mapped}}), flush=True)
"""


def test_index_on_a_nearly_full_disk_is_exit_3_and_keeps_the_store_whole(
        tmp_path: Path, indexed: tuple[Path, list[str]]) -> None:
    base, frames = indexed
    folder = tmp_path / "full"
    margins = list(range(0, 129, 8))
    done = run_on_full_disk(folder, SWEEP.format(folder=str(folder), base=str(base),
                                                 frames=frames, margins=margins),
                            size_kib=base.stat().st_size // 1024 + 1024)
    assert done.returncode == 0, done.stderr
    runs = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r["margin"] for r in runs] == margins
    for run in runs:
        assert run["code"] in (0, 3), run
        assert run["check"] == "ok" and run["entries"] == 4, run
        if run["code"] == 3:
            (line,) = run["err"].strip().splitlines()
            assert line.startswith("objchange index: error: --db: no space left on the device")
            assert "every entry stored before is kept" in line
            assert run["mapped"] in ([0, 0], [1, 1]), run  # whole images only
        else:
            assert run["err"] == "" and run["mapped"] == [2, 2], run
    codes = [r["code"] for r in runs]
    assert 3 in codes and codes[-1] == 0, runs  # the sweep spans full to enough
