"""``evaluate --out URL``: the run writes a local mirror that is synced from the URL before and
uploaded after it (fsspec's ``memory://`` file system stands for a bucket): the URL gets the
same files as a local run, a second run resumes from what the URL holds (also on a machine
whose mirror is gone), files changed or removed on the URL are taken from it, and bad
arguments are one-line errors."""

from __future__ import annotations

import json
import uuid
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED
from objchange.cli import main
from objchange.io.mirror import SYNC_RECORD, OutputMirror, mirror_folder
from pasting import pasted_kitti_manifest

fsspec = pytest.importorskip("fsspec")

METHOD = "pointwise"


@pytest.fixture(scope="module")
def manifest(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pasted_kitti_manifest(SHARED, tmp_path_factory.mktemp("inputs"),
                                 ids=("colour", "gray"))


@pytest.fixture(scope="module")
def local_run(real_models: None, manifest: Path,
              tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("local")
    assert main(["evaluate", str(manifest), "--methods", METHOD, "--out", str(out),
                 "--quiet", "--no-pictures"]) == 0
    return out


@pytest.fixture(autouse=True)
def cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    home = tmp_path / "cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    return home


def remote_files(url: str) -> dict[str, bytes]:
    fs, root = fsspec.core.url_to_fs(url)
    return {p[len(root) + 1:]: fs.cat_file(p) for p in fs.find(root)}


def evaluate(manifest: Path, url: str, capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["evaluate", str(manifest), "--methods", METHOD, "--out", url,
                 "--no-pictures"]) == 0
    return capsys.readouterr().out


def test_a_url_gets_what_a_local_run_writes_and_a_second_run_resumes(
        manifest: Path, local_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"memory://objchange-{uuid.uuid4().hex}/run"
    assert "2 computed now, 0 already done" in evaluate(manifest, url, capsys)
    files = remote_files(url)
    local = {p.relative_to(local_run).as_posix() for p in local_run.rglob("*") if p.is_file()}
    assert set(files) == local  # the store too (OUT/store.sqlite by default)
    for name in local:
        if name.endswith(".npy"):
            np.testing.assert_array_equal(np.load(local_run / name),
                                          np.load(mirror_folder(url) / name))
    assert json.loads(files["metrics.json"]) == json.loads(
        (local_run / "metrics.json").read_text())
    assert "0 computed now, 2 already done" in evaluate(manifest, url, capsys)
    # Another machine: no mirror at all; the URL's results are downloaded and resumed.
    for path in sorted(mirror_folder(url).rglob("*"), reverse=True):
        path.unlink() if path.is_file() else path.rmdir()
    assert "0 computed now, 2 already done" in evaluate(manifest, url, capsys)
    assert remote_files(url).keys() == files.keys()


def test_pull_takes_changes_and_removals_from_the_url(tmp_path: Path) -> None:
    url = f"memory://objchange-{uuid.uuid4().hex}/out"
    fs, root = fsspec.core.url_to_fs(url)
    fs.pipe_file(f"{root}/a.txt", b"one")
    fs.pipe_file(f"{root}/predictions/m/p.npy", b"grid")
    mirror = OutputMirror(url, name="--out")
    local = mirror.pull()
    assert (local / "a.txt").read_bytes() == b"one" and (local / SYNC_RECORD).is_file()
    (local / "mine.txt").write_bytes(b"interrupted run")  # only the mirror has it: kept
    assert mirror.push() == 1 and fs.cat_file(f"{root}/mine.txt") == b"interrupted run"
    fs.pipe_file(f"{root}/a.txt", b"two")  # another machine's run changed and removed files
    fs.rm_file(f"{root}/predictions/m/p.npy")
    again = OutputMirror(url, name="--out")
    again.pull()
    assert (local / "a.txt").read_bytes() == b"two"
    assert not (local / "predictions/m/p.npy").exists() and (local / "mine.txt").is_file()
    assert again.push() == 0


@pytest.mark.parametrize(("argv", "expected"), [
    (["--out", "nosuch://bucket/run"], "--out: cannot open 'nosuch://bucket/run': unknown or "
                                       "unavailable protocol"),
    (["--out", "memory://objchange-x/out", "--db", "s3://bucket/store.sqlite"],
     "--db: expected a local path (the store is one SQLite file, which needs a local disk), "
     "got the URL 's3://bucket/store.sqlite'"),
])
def test_bad_output_urls_are_one_line_errors(argv: list[str], expected: str, manifest: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", str(manifest), "--methods", METHOD, *argv]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1, err


def test_an_output_url_that_is_a_file_is_refused(manifest: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    url = f"memory://objchange-{uuid.uuid4().hex}/file"
    fsspec.core.url_to_fs(url)[0].pipe_file(fsspec.core.url_to_fs(url)[1], b"x")
    assert main(["evaluate", str(manifest), "--methods", METHOD, "--out", url]) == 2
    assert f"--out: {url} is a file, expected an output folder" in capsys.readouterr().err
