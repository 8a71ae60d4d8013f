"""The store on a nearly full disk and on a read-only mount (issue 19, T3 / W1): ``index`` whose
components are all stored but whose reference map does not fit is exit code 3 with one line
(not SQLite's "cannot rollback" traceback), and the store stays whole, whatever the space left;
on a read-only mount, what a killed ``index`` left in the write-ahead log is read (``drive``
finds the references), or, without the log's ``-shm`` index, one line says exactly that."""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from faults import run_on_full_disk, run_on_read_only_mount
from objchange.cli import main
from objchange.drive.refmap import ReferenceMap
from objchange.io.store import ReferenceStore
from synthetic import frame_files


@pytest.fixture(scope="module")
def indexed(real_models: None,
            tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """A store holding both frames' components but no reference map, and the frames."""
    frames = [str(p) for p in frame_files(tmp_path_factory.mktemp("frames"), 2)]
    path = tmp_path_factory.mktemp("store") / "base.sqlite"
    assert main(["index", *frames, "--db", str(path), "--methods", "sift", "--long-side",
                 "256", "--quiet"]) == 0
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("DELETE FROM refmap_images")
    db.execute("DELETE FROM refmap_descriptors")
    db.execute("PRAGMA journal_mode = DELETE")
    db.execute("VACUUM")
    db.close()
    return path, frames


SWEEP = """
import contextlib, io, json, os, shutil, sqlite3
from pathlib import Path
from objchange.cli import main
from objchange.drive.refmap import ReferenceMap
from objchange.io.store import ReferenceStore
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


# An index run that ends as if killed with SIGKILL (os._exit: no close): a second connection,
# opened read-only before it and never closed, keeps its own close from folding the write-ahead
# log into the store, so what it added (the whole reference map: the components were stored)
# is in s.sqlite-wal only.
KILLED_INDEX = """
import os, sqlite3, sys
from objchange.cli import main
from objchange.io.store import ReferenceStore
db, frames = {db!r}, {frames!r}
ReferenceStore(db).close()  # the store in WAL mode
keep = sqlite3.connect(f"file:{{db}}?mode=ro", uri=True)
keep.execute("SELECT COUNT(*) FROM entries").fetchone()
os._exit(main(["index", *frames, "--db", db, "--methods", "sift", "--long-side", "256",
               "--quiet"]))
"""

READ_ONLY_DRIVE = """
import contextlib, io, json
from objchange.cli import main
from objchange.drive.refmap import ReferenceMap
from objchange.io.store import ReferenceStore
from objchange.drive.refmap import ReferenceMap
from objchange.io.store import ReferenceStore, StoreError
db, query, out = {db!r}, {query!r}, {out!r}
try:
    with ReferenceStore(db) as store:
        opened = {{"read_only": store.read_only, "entries": len(store),
                  "references": len(ReferenceMap(store))}}
except StoreError as exc:
    opened = {{"error": str(exc)}}
err = io.StringIO()
with contextlib.redirect_stderr(err):
    code = main(["drive", query, "--db", db, "--out", out, "--method", "sift", "--long-side",
                 "256", "--quiet"])
print(json.dumps({{"opened": opened, "code": code, "err": err.getvalue()}}))
"""


@pytest.fixture(scope="module")
def killed(indexed: tuple[Path, list[str]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store whose reference map is all in its write-ahead log (left by a killed index)."""
    import objchange

    base, frames = indexed
    db = tmp_path_factory.mktemp("killed") / "s.sqlite"
    shutil.copyfile(base, db)
    env = {**os.environ, "PYTHONPATH": str(Path(objchange.__file__).resolve().parents[1])}
    done = subprocess.run([sys.executable, "-c", KILLED_INDEX.format(db=str(db), frames=frames)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in db.parent.iterdir()) == ["s.sqlite", "s.sqlite-shm",
                                                           "s.sqlite-wal"]
    uri = f"file:{db}?mode=ro&immutable=1"  # the store file alone has no reference map
    with sqlite3.connect(uri, uri=True) as con:
        (images,) = con.execute("SELECT COUNT(*) FROM refmap_images").fetchone()
        (entries,) = con.execute("SELECT COUNT(*) FROM entries").fetchone()
    assert (images, entries) == (0, 4)
    return db


def test_read_only_mount_serves_what_is_still_in_the_write_ahead_log(
        tmp_path: Path, indexed: tuple[Path, list[str]], killed: Path) -> None:
    frames, db = indexed[1], killed
    before = {p.name: p.read_bytes() for p in db.parent.iterdir()}
    code = READ_ONLY_DRIVE.format(db=str(db), query=frames[1], out=str(tmp_path / "out"))
    done = run_on_read_only_mount(db.parent, code)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["opened"] == {"read_only": True, "entries": 4, "references": 2}
    assert result["code"] == 0, result["err"]
    frame = json.loads((tmp_path / "out" / "drive.json").read_text())["frames"][0]
    assert frame["reference"] == frames[1]  # the query is one of the references
    assert {p.name: p.read_bytes() for p in db.parent.iterdir()} == before


def test_read_only_mount_without_the_log_index_says_exactly_what_is_wrong(
        tmp_path: Path, indexed: tuple[Path, list[str]], killed: Path) -> None:
    frames, db = indexed[1], killed
    copied = tmp_path / "copied"  # the store and its log copied without the -shm file
    copied.mkdir()
    for name in ("s.sqlite", "s.sqlite-wal"):
        shutil.copyfile(db.parent / name, copied / name)
    code = READ_ONLY_DRIVE.format(db=str(copied / "s.sqlite"), query=frames[1],
                                  out=str(tmp_path / "out"))
    done = run_on_read_only_mount(copied, code)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    expected = (f"store: {copied / 's.sqlite'} cannot be written and its write-ahead log "
                "s.sqlite-wal (")
    assert result["opened"]["error"].startswith(expected), result
    assert "without s.sqlite-shm beside it" in result["opened"]["error"]
    assert result["code"] == 2
    (line,) = result["err"].strip().splitlines()
    # The library names its parameter (store), the command line the flag (--db).
    assert line == f"objchange drive: error: --db: {result['opened']['error'][len('store: '):]}"
    assert not (tmp_path / "out").exists()
    with ReferenceStore(copied / "s.sqlite") as store:  # writable again: the log folds in
        assert len(store) == 4 and len(ReferenceMap(store)) == 2
