"""The command line under bad input and faults (issue 9): one line and the documented exit code,
checked before any work; nothing written outside OUT; read-only and damaged stores; a full disk.

Methods here are ``sift`` (OpenCV only, fast) on synthetic frames (360 x 240, tests/synthetic.py).
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from faults import read_only, run_on_full_disk
from objchange.cli import main
from synthetic import frame_files


@pytest.fixture
def frames(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return frame_files(tmp_path_factory.mktemp("frames"), 4)


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def manifest(tmp_path: Path, frames: list[Path], ids: list[str]) -> Path:
    pairs = [{"id": pid, "reference": str(frames[0]), "query": str(frames[1 + k % 3]),
              "changes": [[10, 10, 60, 80]]} for k, pid in enumerate(ids)]
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"pairs": pairs}))
    return path


# ---------------------------------------------------------------- bad input, before any work


def test_bad_out_is_one_line_before_any_work(tmp_path: Path, frames: list[Path],
                                             capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    missing = str(tmp_path / "no-such.png")  # would fail later, if --out were not checked first
    for out, message in ((a_file, "--out: expected a folder, got the file"),
                         (a_file / "sub", "--out: cannot create the folder .* is a file")):
        assert main(["detect", missing, missing, "--out", str(out)]) == 2
        assert f"objchange detect: error: {message}"[:40] in one_error_line(capsys)
        assert main(["evaluate", missing, "--methods", "sift", "--out", str(out)]) == 2
        line = one_error_line(capsys)
        assert line.startswith("objchange evaluate: error: --out:"), line
    locked = tmp_path / "locked"
    locked.mkdir()
    with read_only(locked):
        assert main(["detect", str(frames[0]), str(frames[1]), "--method", "sift",
                     "--out", str(locked / "out")]) == 2
        assert "--out: cannot write into" in one_error_line(capsys)
        assert main(["dataset", "folder", str(tmp_path), "--out", str(locked / "m.json")]) == 2
        assert "--out: cannot write into" in one_error_line(capsys)


def test_flags_are_named_with_expected_and_actual_values(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    m = manifest(tmp_path, frames, ["a"])
    assert main(["evaluate", str(m), "--methods", "bogus", "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capsys)
    assert "--methods: expected a comma-separated list of ['hybrid'," in line
    assert "'sift'" in line and "got 'bogus'" in line
    # The flag, before the model is loaded (these weights do not exist).
    assert main(["detect", str(frames[0]), str(frames[1]), "--out", str(tmp_path / "o"),
                 "--yolo-confidence", "2", "--yolo-weights", str(tmp_path / "none")]) == 2
    assert "--yolo-confidence: expected a score in [0, 1], got 2" in one_error_line(capsys)
    assert main(["detect", str(tmp_path), str(frames[1]), "--out", str(tmp_path / "o")]) == 2
    assert f"reference: {tmp_path} is a folder, expected an image file" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_bad_prediction_files_and_metrics_file(tmp_path: Path, frames: list[Path],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    m = manifest(tmp_path, frames, ["a"])
    pred = tmp_path / "pred"
    pred.mkdir()
    (pred / "a.npy").write_text("0.1 0.2\n0.3 0.4\n")
    out = ["--out", str(tmp_path / "o")]
    assert main(["evaluate", str(m), "--predictions", str(pred), *out]) == 2
    assert "pair 'a': " in (line := one_error_line(capsys)) and "is not a .npy file" in line
    np.savez(pred / "a.npz", loc=np.zeros((3, 4)))
    (pred / "a.npz").rename(pred / "a.npy")
    assert main(["evaluate", str(m), "--predictions", str(pred), *out]) == 2
    assert "is a .npz archive (numpy.savez), expected one .npy array" in one_error_line(capsys)
    np.save(pred / "a.npy", np.zeros((3, 4)))
    (tmp_path / "o").mkdir()
    for damaged in ("[1, 2]", '{"methods": [1]}', "{not json", "\xff\xfe"):
        (tmp_path / "o" / "metrics.json").write_bytes(damaged.encode("latin-1"))
        assert main(["evaluate", str(m), "--predictions", str(pred), *out]) == 2
        assert "--out: " in (line := one_error_line(capsys)) and "is not a metrics file" in line
    (tmp_path / "o" / "metrics.json").unlink()
    assert main(["evaluate", str(m), "--predictions", str(pred), "--json", *out]) == 0


# ---------------------------------------------------------------- ids never escape OUT / DIR


def test_hostile_pair_ids_stay_inside_out_and_dir(tmp_path: Path, frames: list[Path],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    hostile = ["../../escape", str(tmp_path / "abs" / "x"), "Pair", "pair"]
    m = manifest(work, frames, hostile)
    out = work / "out"
    before = {p for p in tmp_path.rglob("*")}
    assert main(["evaluate", str(m), "--methods", "sift", "--long-side", "256", "--out",
                 str(out), "--quiet", "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)["methods"]["sift"]
    assert set(metrics["per_pair"]) == set(hostile)
    new = {p for p in tmp_path.rglob("*")} - before
    assert new and all(p == out or out in p.parents for p in new), sorted(new - {out})
    pair_folders = sorted(p.name for p in (out / "pairs").iterdir())
    assert len(pair_folders) == 4 and len({n.casefold() for n in pair_folders}) == 4
    page = (out / "report.html").read_text()
    for folder in pair_folders:
        assert f'src="pairs/{folder}/panel.jpg"' in page
    # --predictions reads DIR/<safe name>.npy, never the file the id points at outside DIR.
    pred = work / "pred"
    pred.mkdir()
    np.save(tmp_path / "a" / "escape.npy", np.ones((2, 2)))  # pred/../../escape.npy
    assert main(["evaluate", str(m), "--predictions", str(pred), "--out",
                 str(work / "o2")]) == 2
    line = one_error_line(capsys)
    assert "pair '../../escape': no LOC grid at" in line and str(pred / "_.._escape-") in line


# ---------------------------------------------------------------- stores: read-only, damaged

@pytest.mark.models

def test_read_only_store_detects_and_index_refuses(tmp_path: Path, frames: list[Path],
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "refs.sqlite"
    assert main(["index", str(frames[0]), "--db", str(db), "--methods", "sift", "--quiet"]) == 0
    with read_only(db, tmp_path):
        assert main(["detect", str(frames[0]), str(frames[1]), "--method", "sift", "--db",
                     str(db), "--out", str(tmp_path / "o"), "--quiet"]) == 2  # --out read-only
        assert "--out: cannot write into" in one_error_line(capsys)
    out = tmp_path / "writable"
    out.mkdir()
    with read_only(db, tmp_path):
        # the reference frames[1] is not in the store: its components cannot be added
        assert main(["detect", str(frames[1]), str(frames[0]), "--method", "sift", "--db",
                     str(db), "--out", str(out / "o"), "--quiet"]) == 0
        warning = one_error_line(capsys)
        assert warning.startswith("objchange detect: warning: --db:")
        assert "is read-only: what it lacks is computed but not stored" in warning
        assert main(["index", str(frames[1]), "--db", str(db), "--methods", "sift"]) == 2
        line = one_error_line(capsys)
        assert "--db: expected a store that can be written" in line
        assert "not a readable objchange store" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["refs.sqlite", "writable"]
    assert (out / "o" / "loc.npy").is_file()

@pytest.mark.models

def test_damaged_entry_is_recomputed_replaced_and_reported(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "refs.sqlite"
    args = ["--db", str(db), "--methods", "sift"]
    assert main(["index", str(frames[0]), str(frames[1]), *args, "--quiet"]) == 0
    with sqlite3.connect(db) as con:
        con.execute("UPDATE entries SET payload = substr(payload, 1, 200) WHERE rowid = 1")
    assert main(["detect", str(frames[0]), str(frames[1]), "--method", "sift", "--db", str(db),
                 "--out", str(tmp_path / "o"), "--quiet"]) == 0
    warning = one_error_line(capsys)
    assert "objchange detect: warning: --db: entry" in warning
    assert "is damaged" in warning and "recomputing and replacing it" in warning
    assert main(["index", str(frames[0]), str(frames[1]), *args, "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["added"] == 0 and captured.err == ""  # replaced by detect
    with sqlite3.connect(db) as con:
        con.execute("UPDATE entries SET payload = x'00' WHERE rowid = 2")
    assert main(["index", str(frames[0]), str(frames[1]), *args, "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["added"] == 1 and "recomputing and replacing" in captured.err

@pytest.mark.models

def test_concurrent_index_runs_report_what_each_added(tmp_path: Path,
                                                      frames: list[Path]) -> None:
    import objchange

    db = tmp_path / "refs.sqlite"
    env = {**os.environ, "PYTHONPATH": str(Path(objchange.__file__).resolve().parents[1])}
    cmd = [sys.executable, "-m", "objchange", "index", *map(str, frames), "--db", str(db),
           "--methods", "sift", "--json"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env)
             for _ in range(2)]
    outs = [json.loads(p.communicate(timeout=300)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    # Two entries per image: sift, and the lcf of the reference map's descriptors.
    assert sum(o["added"] for o in outs) == 2 * len(frames) == outs[0]["entries"]


# ---------------------------------------------------------------- a full disk


FULL_CLI = """
import json
from pathlib import Path
from objchange.cli import main
folder = Path({folder!r})
code = main({argv!r})
print(json.dumps({{"code": code, "files": sorted(str(p.relative_to(folder))
                                             for p in folder.rglob("*"))}}))
"""


@pytest.mark.parametrize(("command", "size_kib"), [
    pytest.param("index", 600, marks=pytest.mark.models), ("detect", 40)])
def test_full_disk_is_exit_3_with_one_line_and_nothing_half_written(
        tmp_path: Path, frames: list[Path], command: str, size_kib: int) -> None:
    folder = tmp_path / "full"
    a, b = str(frames[0]), str(frames[1])
    argv = {"index": ["index", a, b, "--db", str(folder / "s.sqlite"), "--methods", "sift",
                      "--quiet"],
            "detect": ["detect", a, b, "--method", "sift", "--quiet",
                       "--out", str(folder / "out")]}[command]
    done = run_on_full_disk(folder, FULL_CLI.format(folder=str(folder), argv=argv),
                            size_kib=size_kib)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["code"] == 3
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"objchange {command}: error: ")
    assert "no space left on the device" in line
    if command == "index":
        # Whole entries only (none fit): the store and, where SQLite could not fold its
        # write-ahead log back into it on a full disk (the images' remembered keys fit), its
        # own log files; nothing else.
        assert "every entry stored before is kept" in line
        assert "s.sqlite" in out["files"]
        assert set(out["files"]) <= {"s.sqlite", "s.sqlite-wal", "s.sqlite-shm"}
    else:
        assert "nothing was half-written" in line
        assert out["files"] == []  # no result folder, no temporary folder or file


# ---------------------------------------------------------------- a large photo


def test_large_jpeg_detect_keeps_photo_pixels_and_draws_at_decoded_size(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    from PIL import Image

    paths = []
    for k, src in enumerate(frames[:2]):
        with Image.open(src) as im:
            paths.append(tmp_path / f"{k}.jpg")
            im.convert("RGB").resize((2400, 1600)).save(paths[-1], quality=90)
    out = tmp_path / "o"
    assert main(["detect", *map(str, paths), "--method", "sift", "--out", str(out),
                 "--quiet"]) == 0
    info = json.loads((out / "result.json").read_text())
    assert info["image_size"] == [2400, 1600] and info["working_size"] == [1024, 672]
    assert max(b for o in info["objects"] for b in o["box"][2::2]) <= 2400
    with Image.open(out / "overlay.png") as im:
        assert im.size == (1200, 800)  # the 1/2 decode the query was read at
    with Image.open(out / "mask.png") as im:
        assert im.size == (2400, 1600)
