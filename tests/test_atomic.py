from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from faults import private_folder, run_on_full_disk
from objchange.io import atomic


def test_atomic_files_get_normal_permissions(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    try:
        path = atomic.write_text(tmp_path / "a" / "x.txt", "hello")
    finally:
        os.umask(mask)
    assert path.read_text() == "hello" and (path.stat().st_mode & 0o777) == 0o644
    assert [p.name for p in path.parent.iterdir()] == ["x.txt"]


def test_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    path = atomic.write_npy(tmp_path / "a.npy", np.arange(3))
    with pytest.raises(ValueError, match="not JSON compliant"):
        atomic.write_json(path, {"bad": float("nan")})
    np.testing.assert_array_equal(np.load(path), np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["a.npy"]


# ------------------------------------------------------------------ folders as a set (issue 9)


def test_write_folder_replaces_the_set_and_keeps_other_entries(tmp_path: Path) -> None:
    out = tmp_path / "out"
    atomic.write_folder(out, {"a.txt": b"old a", "b.txt": b"old b"})
    (out / "notes.txt").write_text("mine")
    (out / ".notes.tmp").write_text("mine too")  # not a name this module gives its temporaries
    (out / "sub").mkdir()
    (out / "sub" / "x.txt").write_text("deep")
    (out / ".a.txt.1a2b3c4d.tmp").write_bytes(b"left by a killed writer")
    (tmp_path / ".out.abc.tmp").mkdir()  # someone else's: siblings are never touched
    paths = atomic.write_folder(out, {"a.txt": b"new a", "b.txt": b"new b"})
    assert paths == {"a.txt": out / "a.txt", "b.txt": out / "b.txt"}
    assert (out / "a.txt").read_bytes() == b"new a" and (out / "b.txt").read_bytes() == b"new b"
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "sub" / "x.txt").read_text() == "deep"
    assert sorted(p.name for p in out.iterdir()) == [".notes.tmp", "a.txt", "b.txt", "notes.txt",
                                                     "sub"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.abc.tmp", "out"]
    with pytest.raises(ValueError, match="plain file names"):
        atomic.write_folder(out, {"../x": b""})


def test_write_folder_refuses_entries_it_did_not_write(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "result.json").mkdir(parents=True)
    (out / "result.json" / "keep.txt").write_text("precious")
    (out / "elsewhere.txt").write_text("theirs")
    (out / "loc.npy").symlink_to(out / "elsewhere.txt")
    os.mkfifo(out / "mask.png")
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    for name, kind in (("result.json", "a folder"), ("loc.npy", "a symbolic link"),
                       ("mask.png", "a FIFO")):
        with pytest.raises(ValueError, match=f"{name} is {kind}, not a file .* nothing was "
                                             "written"):
            atomic.write_folder(out, {"z.txt": b"z", name: b"new"})
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
    assert (out / "result.json" / "keep.txt").read_text() == "precious"
    assert (out / "elsewhere.txt").read_text() == "theirs"


def test_write_folder_writes_into_the_folder_as_it_is(tmp_path: Path) -> None:
    """The folder itself is never replaced: its mode, group and inode stay, a symbolic link to
    it stays a link and the files reach its target; the current folder works too."""
    private = private_folder(tmp_path / "private")
    before = private.stat()
    atomic.write_folder(private, {"a.txt": b"a"})
    after = private.stat()
    assert (after.st_mode, after.st_gid, after.st_ino) == (before.st_mode, before.st_gid,
                                                           before.st_ino)
    link = tmp_path / "link"
    link.symlink_to(private)
    atomic.write_folder(link, {"b.txt": b"b"})
    assert link.is_symlink() and (private / "b.txt").read_bytes() == b"b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "private"]
    cwd = os.getcwd()
    os.chdir(private)
    try:
        atomic.write_folder(".", {"c.txt": b"c"})
    finally:
        os.chdir(cwd)
    assert sorted(p.name for p in private.iterdir()) == ["a.txt", "b.txt", "c.txt"]
    assert private.stat().st_ino == before.st_ino


def test_write_set_lists_its_files_and_drops_only_its_own_stale_ones(tmp_path: Path) -> None:
    out = tmp_path / "out"
    atomic.write_set(out, {"loc.npy": b"L1", "overlay.png": b"O1", "panel.png": b"P1"},
                     {"method": "m"})
    marker = json.loads((out / "result.json").read_text())
    assert marker["method"] == "m" and marker["files"]["loc.npy"] == {
        "bytes": 2, "sha256": hashlib.sha256(b"L1").hexdigest()}
    assert atomic.read_set(out) == {"result.json": (out / "result.json").read_bytes(),
                                    "loc.npy": b"L1", "overlay.png": b"O1", "panel.png": b"P1"}
    (out / "panel.png").write_bytes(b"edited by the user")
    atomic.write_set(out, {"loc.npy": b"L2"}, {"method": "m"})  # --no-pictures, say
    assert sorted(p.name for p in out.iterdir()) == ["loc.npy", "panel.png", "result.json"]
    assert (out / "panel.png").read_bytes() == b"edited by the user"
    assert set(atomic.read_set(out)) == {"result.json", "loc.npy"}
    (out / "loc.npy").write_bytes(b"L3")
    with pytest.raises(ValueError, match=r"holds no complete set .*loc\.npy differs"):
        atomic.read_set(out, attempts=2)


def test_a_journaled_set_is_read_through_and_then_finished(tmp_path: Path) -> None:
    """What a writer killed while renaming leaves: the journal, one file renamed, one still
    staged. read_set reads the new set; the next write (or remove_leftovers) finishes it."""
    out = tmp_path / "out"
    atomic.write_set(out, {"loc.npy": b"old"}, {"k": 1})
    new_marker = atomic.json_bytes({"k": 2, "files": {"loc.npy": {
        "bytes": 3, "sha256": hashlib.sha256(b"new").hexdigest()}}})
    (out / ".result.json.abcd1234.tmp").write_bytes(new_marker)
    (out / "loc.npy").write_bytes(b"new")  # renamed already
    (out / atomic.JOURNAL).write_text(json.dumps(
        {"rename": [[".loc.npy.0000aaaa.tmp", "loc.npy"],
                    [".result.json.abcd1234.tmp", "result.json"]], "remove": []}))
    assert json.loads((out / "result.json").read_text())["k"] == 1  # a mix, as files
    assert atomic.read_set(out) == {"result.json": new_marker, "loc.npy": b"new"}
    assert atomic.remove_leftovers(tmp_path) == 0
    assert sorted(p.name for p in out.iterdir()) == ["loc.npy", "result.json"]
    assert (out / "result.json").read_bytes() == new_marker


WRITER = """
import sys
from pathlib import Path
from objchange.io import atomic
out = Path(sys.argv[1])
k = 0
print("ready", flush=True)
while True:
    k += 1
    atomic.write_set(out, {n: bytes([k % 256]) * 2_000_000 for n in ("loc.npy", "mask.png")},
                     {"k": k})
"""


def test_killed_writer_leaves_the_old_or_the_new_set(tmp_path: Path) -> None:
    """A reader running beside the writer, and after it was killed at any moment, reads one
    whole set (the marker's k in every byte of the files), never a mix; the next write leaves
    nothing temporary."""
    import signal
    import subprocess
    import sys
    import time

    import objchange

    out = tmp_path / "out"
    atomic.write_set(out, {"loc.npy": b"\0" * 10, "mask.png": b"\0" * 10}, {"k": 0})

    def check() -> int:
        got = atomic.read_set(out)
        k = json.loads(got["result.json"])["k"]
        assert got["loc.npy"] == got["mask.png"] == bytes([k % 256]) * len(got["loc.npy"])
        return int(k)

    env = {**os.environ, "PYTHONPATH": str(Path(objchange.__file__).resolve().parents[1])}
    seen = set()
    for delay in (0.35, 0.6, 0.85):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(out)], env=env,
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        end = time.monotonic() + delay
        while time.monotonic() < end:
            seen.add(check())
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        seen.add(check())
    assert len(seen) > 3  # the reader saw the sets change
    atomic.write_set(out, {"loc.npy": b"1", "mask.png": b"1"}, {"k": 49})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert sorted(p.name for p in out.iterdir()) == ["loc.npy", "mask.png", "result.json"]


FULL_FOLDER_CODE = """
import json
from pathlib import Path
from objchange.io import atomic
from objchange.io.atomic import NoSpaceError
out = Path({folder!r}) / "result"
atomic.write_folder(out, {{"loc.npy": b"o" * 1000, "result.json": b"o" * 1000}})
try:
    atomic.write_folder(out, {{"loc.npy": b"n" * 100_000, "result.json": b"n" * 400_000}})
    error = None
except NoSpaceError as exc:
    error = str(exc)
root = Path({folder!r})
print(json.dumps({{"error": error, "loc": (out / "loc.npy").read_bytes()[:1].decode(),
                  "result": (out / "result.json").read_bytes()[:1].decode(),
                  "entries": sorted(str(p.relative_to(root)) for p in root.rglob("*"))}}))
"""


def test_full_disk_during_a_set_keeps_the_old_set(tmp_path: Path) -> None:
    folder = tmp_path / "full"
    done = run_on_full_disk(folder, FULL_FOLDER_CODE.format(folder=str(folder)), size_kib=256)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["error"] is not None and "no space left on the device" in out["error"]
    assert out["loc"] == out["result"] == "o"
    assert out["entries"] == ["result", "result/loc.npy", "result/result.json"]
