from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from faults import run_on_full_disk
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
    (out / "sub").mkdir()
    (out / "sub" / "x.txt").write_text("deep")
    (out / ".a.txt.123.tmp").write_bytes(b"left by a killed writer")
    (tmp_path / ".out.abc.tmp").mkdir()  # a killed write_folder's temporary folder
    paths = atomic.write_folder(out, {"a.txt": b"new a", "b.txt": b"new b"})
    assert paths == {"a.txt": out / "a.txt", "b.txt": out / "b.txt"}
    assert (out / "a.txt").read_bytes() == b"new a" and (out / "b.txt").read_bytes() == b"new b"
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "sub" / "x.txt").read_text() == "deep"
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt", "notes.txt", "sub"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    with pytest.raises(ValueError, match="plain file names"):
        atomic.write_folder(out, {"../x": b""})


def test_write_folder_undoes_an_interrupted_swap(tmp_path: Path) -> None:
    out = tmp_path / "out"
    atomic.write_folder(out, {"a.txt": b"old"})
    out.rename(tmp_path / ".out.old.tmp")  # killed between the two renames of a swap
    (tmp_path / ".out.k3j.tmp").mkdir()
    (tmp_path / ".out.k3j.tmp" / "a.txt").write_bytes(b"half")
    assert atomic.remove_leftovers(tmp_path / "nothing") == 0
    atomic.write_folder(out, {"b.txt": b"new"})
    assert (out / "a.txt").read_bytes() == b"old" and (out / "b.txt").read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


WRITER = """
import sys
from pathlib import Path
from objchange.io import atomic
out = Path(sys.argv[1])
k = 0
print("ready", flush=True)
while True:
    k += 1
    atomic.write_folder(out, {n: bytes([k % 256]) * 2_000_000 for n in ("loc.npy", "result.json")})
"""


def test_killed_writer_leaves_the_old_or_the_new_set(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    import objchange

    out = tmp_path / "out"
    atomic.write_folder(out, {"loc.npy": b"\0" * 10, "result.json": b"\0" * 10})
    env = {**os.environ, "PYTHONPATH": str(Path(objchange.__file__).resolve().parents[1])}
    for delay in (0.35, 0.6, 0.85):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(out)], env=env,
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        a, b = (out / "loc.npy").read_bytes(), (out / "result.json").read_bytes()
        assert a == b  # one set, never a mix
    atomic.write_folder(out, {"loc.npy": b"1", "result.json": b"1"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert sorted(p.name for p in out.iterdir()) == ["loc.npy", "result.json"]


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
