from __future__ import annotations

import multiprocessing as mp
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from objchange.core.prepare import array_hash
from objchange.io.store import ReferenceStore, StoreError, fingerprint


def test_round_trip_and_fingerprints(tmp_path: Path, rng: np.random.Generator) -> None:
    arrays = {"xyxy": rng.random((5, 4)).astype(np.float32),
              "labels": np.arange(5), "names": np.array(["car", "person"])}
    with ReferenceStore(tmp_path / "s.sqlite") as store:
        assert store.get("img", "fp1") is None
        store.put("img", "fp1", arrays)
        store.put("img", "fp2", {"x": np.zeros(1)})
        got = store.get("img", "fp1")
        assert got is not None and set(got) == set(arrays)
        for k, v in arrays.items():
            np.testing.assert_array_equal(got[k], v)
            assert got[k].dtype == v.dtype
        assert len(store) == 2 and ("img", "fp2") in store and ("img", "fp3") not in store
    with ReferenceStore(tmp_path / "s.sqlite", create=False) as store:
        assert sorted(store.keys()) == [("img", "fp1"), ("img", "fp2")]


def test_fingerprint_is_order_independent_and_sensitive() -> None:
    assert fingerprint({"a": 1, "b": "x"}) == fingerprint({"b": "x", "a": 1})
    assert fingerprint({"a": 1}) != fingerprint({"a": 2})


def test_array_hash_covers_shape_and_bytes() -> None:
    a = np.zeros((2, 3), np.uint8)
    assert array_hash(a) != array_hash(a.reshape(3, 2)) and array_hash(a) == array_hash(a.copy())


@pytest.mark.parametrize("content", [b"this is not a database" * 100, b"SQLite format 3\0junk"])
def test_corrupt_file_is_an_error_and_left_untouched(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "user.sqlite"
    path.write_bytes(content)
    with pytest.raises(StoreError, match=r"not a readable objchange store.*left untouched"):
        ReferenceStore(path)
    assert path.read_bytes() == content


def test_other_sqlite_database_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.sqlite"
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE t (x)")
        db.execute("INSERT INTO t VALUES (1)")
    before = path.read_bytes()
    with pytest.raises(StoreError, match="not an objchange store"):
        ReferenceStore(path)
    assert path.read_bytes() == before


def test_missing_store_without_create(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="--db: no such store"):
        ReferenceStore(tmp_path / "none.sqlite", create=False)


def _writer(path: str, worker: int, count: int) -> None:
    with ReferenceStore(path) as store:
        for k in range(count):
            store.put(f"img{worker}-{k}", "fp", {"v": np.full(1000, worker * 1000 + k)})


def test_two_processes_writing_stay_consistent(tmp_path: Path) -> None:
    path = str(tmp_path / "shared.sqlite")
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(path, w, 25)) for w in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    with ReferenceStore(path) as store:
        assert len(store) == 50
        for w in range(2):
            for k in range(25):
                got = store.get(f"img{w}-{k}", "fp")
                assert got is not None and (got["v"] == w * 1000 + k).all()

