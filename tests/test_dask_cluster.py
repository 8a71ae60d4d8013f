"""`objchange evaluate --dask` on a LocalCluster of worker processes that never touch the store
or OUT (an audit hook on every worker records each sqlite3 connection and each open of a file
under the client's folder), inputs through a ``file://`` manifest; a ``memory://`` manifest
serially; every grid and the metrics equal a serial run of the local manifest; bad URLs are
clear errors (exit 2)."""

from __future__ import annotations

import json
import os
import sqlite3
import sys
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import SHARED
from objchange.cli import main
from pasting import pasted_kitti_manifest

distributed = pytest.importorskip("distributed")
fsspec = pytest.importorskip("fsspec")

METHODS = "pointwise,hybrid"


class StoreWatch(distributed.WorkerPlugin):  # type: ignore[misc]
    """On a worker: records every ``sqlite3.connect`` and every open of a path under
    ``folder`` (Python audit events, :func:`sys.addaudithook`) in :attr:`events`."""

    name = "store-watch"

    def __init__(self, folder: str) -> None:
        self.folder = folder
        self.events: list[tuple[str, str]] = []

    def setup(self, worker: Any) -> None:
        folder, events = self.folder, self.events

        def hook(event: str, args: tuple[Any, ...]) -> None:
            if event == "sqlite3.connect":
                events.append((event, repr(args[:1])))
            elif event == "open" and args and isinstance(args[0], str | bytes):
                path = os.fsdecode(args[0])
                if path.startswith(folder):
                    events.append((event, path))

        sys.addaudithook(hook)


def _events(dask_worker: Any) -> list[tuple[str, str]]:
    return list(dask_worker.plugins[StoreWatch.name].events)


def _connect_and_read(path: str) -> None:
    sqlite3.connect(":memory:").close()
    Path(path).read_bytes()


def metrics(out: Path) -> dict[str, Any]:
    return json.loads((out / "metrics.json").read_text())["methods"]  # type: ignore[no-any-return]


def assert_same_outputs(out: Path, expected: Path) -> None:
    assert metrics(out) == metrics(expected)
    grids = sorted(p.relative_to(expected) for p in (expected / "predictions").rglob("*.npy"))
    assert len(grids) == 2 * 2
    assert sorted(p.relative_to(out) for p in (out / "predictions").rglob("*.npy")) == grids
    for grid in grids:
        np.testing.assert_array_equal(np.load(out / grid), np.load(expected / grid))


@pytest.fixture(scope="module")
def manifest(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pasted_kitti_manifest(SHARED, tmp_path_factory.mktemp("inputs"),
                                 ids=("colour", "gray"))


@pytest.fixture(scope="module")
def serial(real_models: None, manifest: Path,
           tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("serial")
    assert main(["evaluate", str(manifest), "--methods", METHODS, "--out", str(out),
                 "--quiet"]) == 0
    return out


def test_dask_workers_never_open_the_store(manifest: Path, serial: Path,
                                           tmp_path: Path) -> None:
    client_folder = tmp_path / "client"  # the store and OUT: no worker is told about it
    store, out = client_folder / "secret" / "store.sqlite", client_folder / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        client.register_plugin(StoreWatch(str(client_folder)))
        assert main(["evaluate", f"file://{manifest}", "--methods", METHODS, "--out", str(out),
                     "--db", str(store), "--dask", cluster.scheduler_address, "--quiet"]) == 0
        events = client.run(_events)
        client.run(_connect_and_read, str(store))  # the hook records: the test can fail
        recorded = client.run(_events)
    assert len(events) == 2
    assert events == {worker: [] for worker in events}
    assert all(e == [("sqlite3.connect", "(':memory:',)"), ("open", str(store))]
               for e in recorded.values()), recorded
    assert store.is_file()
    assert_same_outputs(out, serial)
    times = json.loads((out / "timings.json").read_text())
    assert times["images"] == 4 and times["pairs"] == 2


def copy_to_memory(manifest: Path) -> str:
    """The manifest and its images copied into fsspec's memory file system; its URL."""
    root = f"memory://objchange-{uuid.uuid4().hex}"
    for path in manifest.parent.iterdir():
        with fsspec.open(f"{root}/{path.name}", "wb") as f:
            f.write(path.read_bytes())
    return f"{root}/{manifest.name}"


def test_memory_manifest_gives_identical_outputs(manifest: Path, serial: Path,
                                                 tmp_path: Path) -> None:
    out = tmp_path / "memory"
    url = copy_to_memory(manifest)
    assert main(["evaluate", url, "--methods", METHODS, "--out", str(out), "--quiet"]) == 0
    assert_same_outputs(out, serial)
    assert url in (out / "report.html").read_text()


def _memory_manifest(pairs: list[dict[str, Any]]) -> str:
    url = f"memory://objchange-{uuid.uuid4().hex}/manifest.json"
    with fsspec.open(url, "w") as f:
        f.write(json.dumps({"pairs": pairs}))
    return url


@pytest.mark.parametrize(("where", "pair_key", "expected"), [
    ("manifest", None, "manifest: cannot open 'nosuch://x/manifest.json': unknown or "
                       "unavailable protocol"),
    ("missing", None, "manifest: no such file: memory://objchange-none/manifest.json"),
    ("pair", "nosuch://x/ref.png", "pair 'p' reference: cannot open 'nosuch://x/ref.png': "
                                   "unknown or unavailable protocol"),
    ("pair", "ref.png", "pair 'p': reference image not found: memory://objchange-"),
])
def test_bad_urls_are_clear_errors(where: str, pair_key: str | None, expected: str,
                                   manifest: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    if where == "manifest":
        url = "nosuch://x/manifest.json"
    elif where == "missing":
        url = "memory://objchange-none/manifest.json"
    else:
        url = _memory_manifest([{"id": "p", "reference": pair_key,
                                 "query": str(manifest.parent / "colour_qry.png"),
                                 "changes": []}])
    assert main(["evaluate", url, "--methods", "pointwise", "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1, err


def test_a_store_url_is_refused(manifest: Path, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    """The store is one SQLite file, which needs a local disk (``--out`` may be a URL:
    tests/test_output_url.py)."""
    argv = ["evaluate", str(manifest), "--methods", "pointwise", "--out", str(tmp_path / "out"),
            "--db", "s3://bucket/objchange"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--db: expected a local path" in err and "s3://bucket/objchange" in err, err
    assert not (tmp_path / "out").exists()
