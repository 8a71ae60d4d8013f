"""Bad input files and flags (issue 19): one line, exit 2, naming the file, the pair or the flag
the user typed; checked before any work and nothing left behind.

Images are synthetic frames (360 x 240, tests/synthetic.py); the methods run is ``sift``
(OpenCV only, fast).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from faults import one_error_line
from objchange.cli import main
from synthetic import frame_files

#: A JSON integer longer than a float's range, and one longer than Python's int parsing limit.
DIGITS_400, DIGITS_4400 = "1" + "0" * 399, "1" + "0" * 4399


@pytest.fixture
def frames(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return frame_files(tmp_path_factory.mktemp("frames"), 2)


def manifest_text(frames: list[Path], changes: str, pid: str = '"a"') -> str:
    return (f'{{"pairs": [{{"id": {pid}, "reference": {json.dumps(str(frames[0]))}, '
            f'"query": {json.dumps(str(frames[1]))}, "changes": {changes}}}]}}')


def predictions(tmp_path: Path, shape: tuple[int, int] = (6, 9)) -> Path:
    folder = tmp_path / "pred"
    folder.mkdir(exist_ok=True)
    np.save(folder / "a.npy", np.zeros(shape))
    return folder


@pytest.mark.parametrize(("changes", "shown"), [
    (f"[[{DIGITS_400}, 1, 2, 3]]", "[inf, 1.0, 2.0, 3.0]"),
    (f"[[1, 1, 2, 3], [-{DIGITS_4400}, 1, 2, 3]]", "box 1 = [-inf, 1.0, 2.0, 3.0]"),
    ("[[NaN, 1, 2, 3]]", "[nan, 1.0, 2.0, 3.0]"),
    ("[[1, 1, 1e400, 3]]", "[1.0, 1.0, inf, 3.0]"),
    ("[[1, 1, 2, 1e39]]", "[1.0, 1.0, 2.0, inf]"),
])
def test_huge_and_non_finite_manifest_numbers_name_the_pair_and_box(
        tmp_path: Path, frames: list[Path], changes: str, shown: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    m = tmp_path / "m.json"
    m.write_text(manifest_text(frames, changes))
    assert main(["evaluate", str(m), "--predictions", str(predictions(tmp_path)),
                 "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capsys)
    assert line.startswith("objchange evaluate: error: pair 'a': expected finite change "
                           "boxes"), line
    assert shown in line and len(line) < 200, line
    assert not (tmp_path / "o").exists()


@pytest.fixture
def folder_set(tmp_path: Path, frames: list[Path]) -> Path:
    root = tmp_path / "set"
    for sub, frame in (("reference", frames[0]), ("query", frames[1])):
        (root / sub).mkdir(parents=True)
        (root / sub / "a.jpg").write_bytes(frame.read_bytes())
    return root


@pytest.mark.parametrize(("name", "text", "message"), [
    ("b.json", f'{{"a": [[{DIGITS_400}, 1, 2, 3]]}}', "'a' box 0 = [inf, 1.0, 2.0, 3.0]"),
    ("b.json", f'{{"a": [[1, 1, 5, 5], [{DIGITS_4400}, 1, 2, 3]]}}', "'a' box 1 = [inf,"),
    ("b.json", '{"a": [[NaN, 1, 2, 3]]}', "'a' box 0 = [nan, 1.0, 2.0, 3.0]"),
    ("b.json", '{"a": [[1, 1, 1e400, 3]]}', "'a' box 0 = [1.0, 1.0, inf, 3.0]"),
    ("b.json", '{"a": [[5, 1, 2, 3]]}', "x2 > x1 and y2 > y1, got 'a' box 0 = [5.0, 1.0,"),
    ("b.csv", "name,x1,y1,x2,y2\na,1,1,5,5\na,nan,1,2,3\n",
     "line 3: expected finite boxes, got the box of 'a' = [nan, 1.0, 2.0, 3.0]"),
    ("b.csv", "name,x1,y1,x2,y2\na.jpg,1,1,1e400,3\n", "line 2: expected finite"),
    ("b.csv", "name,x1,y1,x2,y2\na,5,1,2,3\n", "line 2: expected boxes with x2 > x1"),
    ("b.csv", "name,x1,y1,x2,y2\na,10,10,400,20\n", "inside the 360 x 240 query image"),
])
def test_dataset_folder_bad_boxes_name_the_file_and_write_nothing(
        folder_set: Path, name: str, text: str, message: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    boxes = folder_set / name
    boxes.write_text(text)
    out = folder_set / "m.json"
    assert main(["dataset", "folder", str(folder_set), "--boxes", str(boxes),
                 "--out", str(out)]) == 2
    line = one_error_line(capsys)
    assert message in line and len(line) < 300, line
    if "inside" not in message:
        assert str(boxes) in line, line
    assert not out.exists()
    # A manifest already at --out is left as it was.
    out.write_text("old")
    assert main(["dataset", "folder", str(folder_set), "--boxes", str(boxes),
                 "--out", str(out)]) == 2
    capsys.readouterr()
    assert out.read_text() == "old"


def npy_header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    header = repr({"descr": descr, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (118 - len(header)) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header


@pytest.mark.parametrize(("content", "message"), [
    (npy_header((100000, 100000)), "expected a LOC grid of at most (240, 360) cells, one per "
     "pixel of the 360 x 240 query image, got (100000, 100000)"),
    (npy_header((4, 361)), "at most (240, 360) cells"),
    (npy_header((3, 4)) + b"\0" * 40, "holds 40 bytes of data, its header says (3, 4) <f8 = 96"),
    (npy_header((3, 4, 2)), "expected a 2-D (h, w) LOC grid, got (3, 4, 2)"),
    (npy_header((3, 4), "<c16"), "expected a numeric LOC grid, got complex128"),
    (npy_header((3, 4), "|O"), "expected a numeric LOC grid, got object"),
])
def test_npy_header_is_checked_before_the_array_is_read(
        tmp_path: Path, frames: list[Path], content: bytes, message: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    m = tmp_path / "m.json"
    m.write_text(manifest_text(frames, "[[10, 10, 60, 80]]"))
    pred = predictions(tmp_path)
    (pred / "a.npy").write_bytes(content)
    assert main(["evaluate", str(m), "--predictions", str(pred), "--out",
                 str(tmp_path / "o")]) == 2
    line = one_error_line(capsys)
    assert line.startswith("objchange evaluate: error: pair 'a': "), line
    assert message in line, line
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_grid_as_fine_as_the_image_is_scored(tmp_path: Path, frames: list[Path],
                                             capsys: pytest.CaptureFixture[str]) -> None:
    m = tmp_path / "m.json"
    m.write_text(manifest_text(frames, "[[10, 10, 60, 80]]"))
    pred = tmp_path / "pred"
    pred.mkdir()
    loc = np.zeros((240, 360), np.float32)
    loc[10:80, 10:60] = 1.0
    np.save(pred / "a.npy", loc)
    assert main(["evaluate", str(m), "--predictions", str(pred), "--json",
                 "--out", str(tmp_path / "o")]) == 0
    assert json.loads(capsys.readouterr().out)["methods"]["pred"]["mAP"] == 1.0


def test_recorded_metrics_with_nan_are_refused_before_any_work(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    m = tmp_path / "m.json"
    m.write_text(manifest_text(frames, "[[10, 10, 60, 80]]"))
    out = tmp_path / "o"
    out.mkdir()
    (out / "metrics.json").write_text('{"methods": {"old": {"mAP": NaN}}}')
    assert main(["evaluate", str(m), "--predictions", str(predictions(tmp_path)),
                 "--out", str(out)]) == 2
    line = one_error_line(capsys)
    assert "--out: " in line and "is not a metrics file (it holds NaN or an infinite" in line
    assert (out / "metrics.json").read_text() == '{"methods": {"old": {"mAP": NaN}}}'


def test_lone_surrogate_id_is_an_error_when_the_manifest_loads(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    m = tmp_path / "m.json"
    m.write_text(manifest_text(frames, "[[10, 10, 60, 80]]", pid='"x\\ud800"'))
    out = tmp_path / "o"
    assert main(["evaluate", str(m), "--methods", "sift", "--quiet", "--out", str(out)]) == 2
    line = one_error_line(capsys)
    assert ("objchange evaluate: error: pairs[0]: expected 'id' to be Unicode text, got "
            "'x\\ud800' (a lone surrogate)") in line, line
    assert not out.exists()


@pytest.mark.parametrize(("args", "message"), [
    (["detect", "{0}", "{1}", "--out", "{out}", "--unsupervised-weight", "-1"],
     "--unsupervised-weight: expected a finite weight >= 0, got -1"),
    (["detect", "{0}", "{1}", "--out", "{out}", "--unsupervised-weight", "nan"],
     "--unsupervised-weight: expected a finite weight >= 0, got nan"),
    (["proposals", "{0}", "--confidence", "2"], "--confidence: expected a score in [0, 1], got 2"),
    (["proposals", "{0}", "--nms", "-0.5"], "--nms: expected an IoU in [0, 1], got -0.5"),
    (["proposals", "{0}", "--yolo-input-long-side", "33"],
     "--yolo-input-long-side: expected a positive multiple of 32, got 33"),
    (["proposals", "{0}", "--source", "bing", "--bing-per-size", "0"],
     "--bing-per-size: expected 1 or more, got 0"),
    (["bing", "train", "{list}", "--out", "{out}", "--stage2-per-size", "0"],
     "--stage2-per-size: expected 1 or more, got 0"),
    (["bing", "train", "{list}", "--out", "{out}", "--min-positives", "0"],
     "--min-positives: expected 1 or more, got 0"),
    (["bing", "train", "{list}", "--out", "{out}", "--negatives-per-image", "-1"],
     "--negatives-per-image: expected 0 or more, got -1"),
])
def test_messages_name_the_flag_typed(tmp_path: Path, frames: list[Path], args: list[str],
                                      message: str, capsys: pytest.CaptureFixture[str]) -> None:
    training = tmp_path / "train.json"
    training.write_text(json.dumps([{"image": str(frames[1]), "boxes": [[10, 10, 60, 80]]}]))
    filled = [a.format(*frames, out=tmp_path / "o", list=training) for a in args]
    assert main(filled) == 2
    line = one_error_line(capsys)
    assert line.startswith(f"objchange {args[0]}: error: {message}"), line
    assert not (tmp_path / "o").exists()


def test_duplicate_drive_query_is_named(tmp_path: Path, frames: list[Path],
                                        capsys: pytest.CaptureFixture[str]) -> None:
    again = tmp_path / "again.jpg"
    again.symlink_to(frames[1])
    for twice in ([frames[0], frames[1], frames[1]], [frames[1], frames[0], again]):
        assert main(["drive", *map(str, twice), "--db", str(tmp_path / "no-store.sqlite"),
                     "--out", str(tmp_path / "o")]) == 2
        line = one_error_line(capsys)
        expected = (f"got {frames[1]} twice (arguments 2 and 3)" if twice[2] == frames[1] else
                    f"got {frames[1]} and {again}, the same image (arguments 1 and 3)")
        assert f"QUERY: expected distinct query images, {expected}" in line, line
    assert not (tmp_path / "o").exists()
