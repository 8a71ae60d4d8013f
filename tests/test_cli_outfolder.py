"""The output folder of ``detect`` and ``drive`` (issue 19): a set is written file by file in the
user's folder, which is never replaced, moved, copied or deleted; entries objchange did not
write, the root folder and URLs are refused before any work (exit 2, one line).

Each case failed on the folder-swapping writer: it deleted a folder named like an output (D1),
made a private folder world-readable (W3), replaced a symbolic link by a folder (W4), failed
with EBUSY on a mount point or ``.`` and copied ``..`` into itself (T4 / T5), copied the root
file system (T6: checked here with missing images, so that the old code stops before any
writing), and wrote URLs to local folders named ``s3:`` and the like (O1 / O2).

Detection is ``sift`` at a 320 px working size on synthetic frames (tests/synthetic.py).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from faults import one_error_line, private_folder, run_on_full_disk
from objchange.cli import main
from synthetic import frame_files

SET = ["loc.npy", "loc_pixels.npy", "mask.png", "result.json"]


@pytest.fixture
def pair(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    return [str(p) for p in frame_files(tmp_path_factory.mktemp("frames"), 2)]


def detect(pair: list[str], out: str, *extra: str) -> list[str]:
    return ["detect", *pair, "--method", "sift", "--long-side", "320", "--no-pictures",
            "--quiet", "--out", out, *extra]


def tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_an_entry_named_like_an_output_is_refused_and_kept(
        tmp_path: Path, pair: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out" / "x"
    (out / "result.json").mkdir(parents=True)
    (out / "result.json" / "keep.txt").write_text("precious")
    assert main(detect(pair, str(out))) == 2
    line = one_error_line(capsys)
    assert line == (f"objchange detect: error: --out: {out / 'result.json'} is a folder, not a "
                    f"file objchange wrote; move it away or choose another --out")
    assert tree(tmp_path) == ["out", "out/x", "out/x/result.json", "out/x/result.json/keep.txt"]
    assert (out / "result.json" / "keep.txt").read_text() == "precious"
    (out / "result.json" / "keep.txt").unlink()
    (out / "result.json").rmdir()
    os.mkfifo(out / "mask.png")
    assert main(detect(pair, str(out))) == 2
    assert "mask.png is a FIFO, not a file objchange wrote" in one_error_line(capsys)


def test_a_private_folder_keeps_its_mode_group_and_other_files(tmp_path: Path,
                                                               pair: list[str]) -> None:
    out = private_folder(tmp_path / "private")
    (out / "notes.txt").write_text("mine")
    before = out.stat()
    assert main(detect(pair, str(out))) == 0
    after = out.stat()
    assert (after.st_mode & 0o7777, after.st_gid, after.st_ino) == (
        0o700, before.st_gid, before.st_ino)
    assert tree(out) == sorted([*SET, "notes.txt"])
    assert tree(tmp_path) == ["private", *(f"private/{n}" for n in tree(out))]


def test_a_symlinked_folder_gets_the_outputs_and_stays_a_link(tmp_path: Path,
                                                              pair: list[str]) -> None:
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    assert main(detect(pair, str(link))) == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert tree(target) == SET
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    assert main(detect(pair, str(dangling))) == 2
    assert not (tmp_path / "nowhere").exists()


def test_the_current_and_the_parent_folder(tmp_path: Path, pair: list[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    inner = tmp_path / "a" / "b"
    inner.mkdir(parents=True)
    (inner / "mine.txt").write_text("kept")
    monkeypatch.chdir(inner)
    assert main(detect(pair, ".")) == 0
    assert main(detect(pair, "..")) == 0
    assert tree(tmp_path / "a") == sorted(["b", *(f"b/{n}" for n in [*SET, "mine.txt"]), *SET])


MOUNTED = """
import json
from pathlib import Path
from objchange.cli import main
folder = Path({folder!r})
code = main({argv!r})
print(json.dumps({{"code": code, "files": sorted(p.name for p in folder.iterdir()),
                  "method": json.loads((folder / "result.json").read_text())["method"]}}))
"""


def test_a_mount_point(tmp_path: Path, pair: list[str]) -> None:
    folder = tmp_path / "mounted"
    argv = detect(pair, str(folder))
    done = run_on_full_disk(folder, MOUNTED.format(folder=str(folder), argv=argv),
                            size_kib=4096)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == {"code": 0, "files": SET, "method": "sift"}


def test_the_root_folder_is_refused_before_any_work(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = [str(tmp_path / "no-such.png")] * 2  # the old code stopped at them, unharmed
    up = "/".join([".."] * (len(tmp_path.parts) + 2))
    for out in ("/", str(tmp_path / up)):
        assert main(detect(missing, out)) == 2
        assert one_error_line(capsys) == (f"objchange detect: error: --out: expected a folder "
                                          f"for the outputs, got the root folder {out}")


@pytest.mark.parametrize("url", ["s3://bucket/x", "memory://x/y", "file:///tmp/objchange-x"])
def test_an_output_url_is_refused(tmp_path: Path, pair: list[str], url: str,
                                  monkeypatch: pytest.MonkeyPatch,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(detect(pair, url)) == 2
    assert one_error_line(capsys) == (f"objchange detect: error: --out: expected a local "
                                      f"folder, got the URL {url!r}")
    assert main(["drive", pair[1], "--db", str(tmp_path / "s.sqlite"), "--out", url]) == 2
    assert one_error_line(capsys) == (f"objchange drive: error: --out: expected a local "
                                      f"folder, got the URL {url!r}")
    assert list(tmp_path.iterdir()) == []


def test_a_store_url_is_refused(tmp_path: Path, pair: list[str],
                                monkeypatch: pytest.MonkeyPatch,
                                capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    url = "s3://b/x.sqlite"
    why = ("--db: expected a local path (the store is one SQLite file, which needs a local "
           f"disk), got the URL {url!r}")
    for argv in (detect(pair, str(tmp_path / "o"), "--db", url),
                 ["index", pair[0], "--db", url, "--methods", "sift", "--long-side", "320",
                  "--quiet"],
                 ["drive", pair[1], "--db", url, "--out", str(tmp_path / "o")]):
        assert main(argv) == 2
        assert one_error_line(capsys) == f"objchange {argv[0]}: error: {why}"
    assert list(tmp_path.iterdir()) == []


def test_drive_refuses_entries_named_like_its_outputs_before_any_work(
        tmp_path: Path, pair: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    (out / "drive.json").mkdir(parents=True)
    argv = ["drive", *pair, "--db", str(tmp_path / "no-store.sqlite"), "--out", str(out)]
    assert main(argv) == 2  # before the store is even opened
    assert one_error_line(capsys) == (f"objchange drive: error: --out: {out / 'drive.json'} is "
                                      f"a folder, not a file objchange wrote; move it away or "
                                      f"choose another --out")
    (out / "drive.json").rmdir()
    (out / "in000302").mkdir()
    (out / "in000302" / "frame.json").symlink_to(tmp_path / "elsewhere.json")
    assert main(argv) == 2
    assert one_error_line(capsys).endswith(f"--out: {out / 'in000302' / 'frame.json'} is a "
                                           f"symbolic link, not a file objchange wrote; move it "
                                           f"away or choose another --out")
    assert tree(tmp_path) == ["out", "out/in000302", "out/in000302/frame.json"]
