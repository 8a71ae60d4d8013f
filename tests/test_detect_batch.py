"""Batch detection without ground truth (issue 20): ``detect --pairs FILE`` and ``detect
--references DIR --queries DIR`` in one process, against the single-pair command as the oracle;
the default output folder ``runs/detect/N``.

Detection is ``sift`` at a 320 px working size on synthetic frames (tests/synthetic.py).
"""

from __future__ import annotations

import csv
import json
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from faults import one_error_line
from objchange.cli import main
from objchange.io.paths import safe_name
from objchange.io.runs import next_run_folder
from synthetic import frame_files

FAST = ["--method", "sift", "--long-side", "320", "--no-pictures"]


@pytest.fixture
def frames(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return frame_files(tmp_path_factory.mktemp("frames"), 4)


def single(reference: Path, query: Path, out: Path) -> np.ndarray:
    assert main(["detect", str(reference), str(query), *FAST, "--quiet", "--out", str(out)]) == 0
    return np.load(out / "loc.npy")


def test_pairs_file_gives_each_pair_what_detect_gives_it(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    shutil.copy(frames[3], tmp_path / "local.jpg")
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("name,reference,query\n"
                     f"a,{frames[0]},{frames[1]}\n"
                     f",{frames[0]},{frames[2]}\n"            # no name: the query's stem
                     f"../evil,{frames[1]},local.jpg\n")      # relative to the CSV; made safe
    out = tmp_path / "out"
    assert main(["detect", "--pairs", str(pairs), *FAST, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "detect 3/3 [" in captured.err and "Speed: " in captured.err
    assert f"3 pairs: wrote {out}/<pair>/ and {out / 'detect.csv'}" in captured.out
    names = ["a", "in000303", safe_name("../evil")]
    assert sorted(p.name for p in out.iterdir()) == sorted([*names, "detect.csv"])
    assert names[2] != "../evil" and "/" not in names[2]
    truth = [(frames[0], frames[1]), (frames[0], frames[2]), (frames[1], tmp_path / "local.jpg")]
    with (out / "detect.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["name"] for r in rows] == names
    for k, (name, (ref, qry)) in enumerate(zip(names, truth, strict=True)):
        loc = np.load(out / name / "loc.npy")
        np.testing.assert_array_equal(loc, single(ref, qry, tmp_path / f"single{k}"))
        assert float(rows[k]["max_loc"]) == pytest.approx(float(loc.max()))
        assert rows[k]["reference"] == str(ref.resolve()) and rows[k]["query"] == str(qry.resolve())
        assert sorted(p.name for p in (out / name).iterdir()) == [
            "loc.npy", "loc_pixels.npy", "mask.png", "result.json"]
    # The shared reference was prepared and analysed once: nothing of it timed the second time.
    timings = [json.loads((out / n / "result.json").read_text())["timings_s"] for n in names]
    assert timings[0]["reference"] > 0 and timings[1]["reference"] == 0
    assert timings[2]["reference"] > 0
    assert main(["detect", "--pairs", str(pairs), *FAST, "--out", str(out), "--json",
                 "--quiet"]) == 0
    assert [r["name"] for r in json.loads(capsys.readouterr().out)] == names


def test_two_folders_matched_by_name_and_the_default_run_folder(
        tmp_path: Path, frames: list[Path], monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    refs, qrys = tmp_path / "refs", tmp_path / "qrys"
    refs.mkdir()
    qrys.mkdir()
    for name, src in (("a.jpg", frames[0]), ("b.jpg", frames[0]), ("c.jpg", frames[0])):
        shutil.copy(src, refs / name)
    with Image.open(frames[1]) as im:
        im.save(qrys / "a.png")  # another suffix: paired by the name without it
    shutil.copy(frames[2], qrys / "b.jpg")
    shutil.copy(frames[3], qrys / "d.jpg")
    work = tmp_path / "work"
    (work / "runs" / "detect" / "7").mkdir(parents=True)
    (work / "runs" / "detect" / "notes").write_text("not a run")
    monkeypatch.chdir(work)
    assert main(["detect", str(frames[0]), str(frames[1]), *FAST, "--quiet"]) == 0
    assert main(["detect", "--references", str(refs), "--queries", str(qrys), *FAST]) == 0
    captured = capsys.readouterr()
    assert ("objchange detect: warning: 2 images without a partner of the same name are left "
            f"out (first: {qrys / 'd.jpg'})") in captured.err
    runs = work / "runs" / "detect"
    assert sorted(p.name for p in runs.iterdir()) == ["7", "8", "9", "notes"]
    assert sorted(p.name for p in (runs / "9").iterdir()) == ["a", "b", "detect.csv"]
    assert "wrote runs/detect/9/<pair>/ and runs/detect/9/detect.csv" in captured.out
    np.testing.assert_array_equal(np.load(runs / "9" / "a" / "loc.npy"),
                                  np.load(runs / "8" / "loc.npy"))
    np.testing.assert_array_equal(np.load(runs / "9" / "b" / "loc.npy"),
                                  single(frames[0], frames[2], tmp_path / "single"))
    # A failure before any writing leaves no empty run folder behind.
    assert main(["detect", str(tmp_path / "no.png"), str(frames[1]), *FAST]) == 2
    assert sorted(p.name for p in runs.iterdir()) == ["7", "8", "9", "notes"]


def test_next_run_folder_is_race_safe(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    (root / "3").mkdir(parents=True)
    (root / "x12").mkdir()
    got: list[Path] = []
    barrier = threading.Barrier(12)

    def take() -> None:
        barrier.wait()
        got.append(next_run_folder(root))

    threads = [threading.Thread(target=take) for _ in range(12)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(int(p.name) for p in got) == list(range(4, 16))
    assert all(p.is_dir() and p.parent == root for p in got)


def test_batch_input_errors_are_one_line_before_any_work(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    pairs = tmp_path / "pairs.csv"
    pairs.write_text(f"reference,query\n{frames[0]},{frames[1]}\n")
    out = str(tmp_path / "out")
    modes = "expected one of REFERENCE QUERY, --pairs FILE, or --references DIR with --queries DIR"
    for argv, message in (
            ([str(frames[0]), str(frames[1]), "--pairs", str(pairs)],
             f"REFERENCE QUERY: {modes}, got REFERENCE QUERY --pairs"),
            ([str(frames[0])], f"REFERENCE QUERY: {modes}, got REFERENCE"),
            (["--references", str(tmp_path)], f"REFERENCE QUERY: {modes}, got --references"),
            ([], f"REFERENCE QUERY: {modes}, got none of them"),
            (["--pairs", str(tmp_path / "no.csv")], f"--pairs: no such file: {tmp_path}/no.csv"),
    ):
        assert main(["detect", *argv, *FAST, "--out", out]) == 2
        assert one_error_line(capsys) == f"objchange detect: error: {message}"
    pairs.write_text(f"ref,query\n{frames[0]},{frames[1]}\n")
    assert main(["detect", "--pairs", str(pairs), *FAST, "--out", out]) == 2
    assert "--pairs: expected a CSV header with the columns reference,query" in one_error_line(
        capsys)
    pairs.write_text(f"name,reference,query\nx,{frames[0]},{frames[1]}\nx,{frames[0]},"
                     f"{frames[2]}\n")
    assert main(["detect", "--pairs", str(pairs), *FAST, "--out", out]) == 2
    assert "expected distinct pair names, got 'x' twice" in one_error_line(capsys)
    pairs.write_text(f"reference,query\n{frames[0]},{tmp_path / 'missing.jpg'}\n")
    assert main(["detect", "--pairs", str(pairs), *FAST, "--out", out]) == 2
    assert "pair 'missing' query" in one_error_line(capsys)
    assert not (tmp_path / "out").exists()
