from __future__ import annotations

import json
import multiprocessing as mp
import sqlite3
import warnings
from pathlib import Path

import numpy as np
import pytest

from faults import read_only, run_on_full_disk
from objchange.core.prepare import array_hash
from objchange.io.store import (
    DamagedEntryError,
    ReferenceStore,
    StoreError,
    StoreWarning,
    fingerprint,
    pack_arrays,
    unpack_arrays,
)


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
    with pytest.raises(FileNotFoundError, match="store: no such store"):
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



# ------------------------------------------------------------------ faults (issue 9)


def _entries(path: Path, count: int) -> None:
    with ReferenceStore(path) as store:
        for k in range(count):
            assert store.put(f"img{k}", "fp", {"v": np.arange(50) + k})


def test_put_says_whether_it_stored_and_replace_replaces(tmp_path: Path) -> None:
    with ReferenceStore(tmp_path / "s.sqlite") as store:
        assert store.put("img", "fp", {"v": np.zeros(3)})
        assert not store.put("img", "fp", {"v": np.ones(3)})  # already there: kept
        got = store.get("img", "fp")
        assert got is not None and got["v"].tolist() == [0, 0, 0]
        assert store.put("img", "fp", {"v": np.ones(3)}, replace=True)
        got = store.get("img", "fp")
        assert got is not None and got["v"].tolist() == [1, 1, 1]


def test_read_only_store_file_serves_entries_and_stores_nothing(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _entries(path, 3)
    before = path.read_bytes()
    with read_only(path), ReferenceStore(path) as store:
        assert store.read_only and len(store) == 3
        got = store.get("img1", "fp")
        assert got is not None and got["v"][0] == 1
        with pytest.warns(StoreWarning, match=r"read-only: what it lacks is computed but not "
                                              r"stored"):
            assert not store.put("new", "fp", {"v": np.zeros(2)})
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert not store.put("new2", "fp", {"v": np.zeros(2)})  # said once only
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.sqlite"]


def test_store_in_read_only_folder(tmp_path: Path) -> None:
    folder = tmp_path / "ro"
    folder.mkdir()
    _entries(folder / "old.sqlite", 2)
    with read_only(folder):
        with ReferenceStore(folder / "old.sqlite") as store:
            assert store.read_only and sorted(store.keys()) == [("img0", "fp"), ("img1", "fp")]
        with ReferenceStore(folder / "new.sqlite") as store:
            assert store.read_only and len(store) == 0 and store.get("a", "b") is None
            with pytest.warns(StoreWarning, match="read-only"):
                assert not store.put("a", "b", {"v": np.zeros(1)})
    assert sorted(p.name for p in folder.iterdir()) == ["old.sqlite"]


def test_damaged_entry_payload_is_a_distinct_error(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _entries(path, 2)
    with sqlite3.connect(path) as db:
        db.execute("UPDATE entries SET payload = substr(payload, 1, 60) WHERE image = 'img0'")
    with ReferenceStore(path) as store:
        with pytest.raises(DamagedEntryError, match=r"store: entry img0/fp is damaged"):
            store.get("img0", "fp")
        got = store.get("img1", "fp")
        assert got is not None and got["v"][0] == 1


FULL_DISK_CODE = """
import json, sys
import numpy as np
from objchange.io.atomic import NoSpaceError
from objchange.io.store import ReferenceStore
path = {path!r}
stored, error = 0, None
rng = np.random.default_rng(0)
try:
    with ReferenceStore(path) as store:
        for k in range(1000):
            store.put(f"img{{k}}", "fp", {{"v": rng.random(4000)}})
            stored += 1
except NoSpaceError as exc:
    error = str(exc)
with ReferenceStore(path) as store:
    intact = all(store.get(f"img{{k}}", "fp") is not None for k in range(stored))
    print(json.dumps({{"stored": stored, "error": error, "entries": len(store),
                      "intact": intact}}))
"""


def test_disk_full_is_a_clear_error_and_keeps_every_stored_entry(tmp_path: Path) -> None:
    folder = tmp_path / "full"
    done = run_on_full_disk(folder, FULL_DISK_CODE.format(path=str(folder / "s.sqlite")),
                            size_kib=400)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["error"] is not None and "no space left on the device" in out["error"]
    assert "every entry stored before is kept" in out["error"]
    assert out["stored"] > 0 and out["entries"] == out["stored"] and out["intact"]


def test_packed_arrays_round_trip_exactly(rng: np.random.Generator) -> None:
    arrays = {"scalar": np.array(32.0), "names": np.array(["person", "", "traffic light"]),
              "empty": np.zeros((0, 4), np.float32), "strided": np.arange(12).reshape(3, 4).T,
              "mask": rng.random((3, 5)) > 0.5, "codes": np.array([-1, 0, 3], np.int8),
              "map": rng.random((4, 3, 2)).astype(np.float32)}
    got = unpack_arrays(pack_arrays(arrays))
    assert list(got) == list(arrays)
    for name, value in arrays.items():
        assert got[name].dtype == value.dtype and got[name].shape == value.shape, name
        np.testing.assert_array_equal(got[name], value)
        assert got[name].flags.writeable
    with pytest.raises(TypeError, match=r"arrays\['o'\]: expected a numeric or string array"):
        pack_arrays({"o": np.array([{}, None], dtype=object)})


def test_entries_stored_as_npz_by_0_1_are_still_read(tmp_path: Path) -> None:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, data=np.arange(6, dtype=np.float32).reshape(2, 3),
                        stride=np.array(32.0))
    path = tmp_path / "s.sqlite"
    with ReferenceStore(path) as store:
        store.put("new", "fp", {"v": np.ones(2)})
    with sqlite3.connect(path) as db:
        db.execute("INSERT INTO entries SELECT 'old', fingerprint, created, ? FROM entries",
                   (buf.getvalue(),))
    with ReferenceStore(path) as store:
        old = store.get("old", "fp")
        assert old is not None and float(old["stride"]) == 32.0
        np.testing.assert_array_equal(old["data"], np.arange(6).reshape(2, 3))


@pytest.mark.parametrize("where", [8, 20, -3])
def test_any_flipped_byte_of_a_packed_entry_is_damage(tmp_path: Path, where: int) -> None:
    """The zlib stream's checksum covers the header (names, dtypes, shapes) and the data."""
    blob = bytearray(pack_arrays({"labels": np.arange(50), "names": np.array(["a", "b"])}))
    blob[where] ^= 0x01
    path = tmp_path / "s.sqlite"
    with ReferenceStore(path) as store:
        store.put("img", "fp", {"v": np.ones(1)})
    with sqlite3.connect(path) as db:
        db.execute("UPDATE entries SET payload = ?", (bytes(blob),))
    with ReferenceStore(path) as store, pytest.raises(DamagedEntryError, match="img/fp"):
        store.get("img", "fp")
