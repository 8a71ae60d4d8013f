"""The store's one schema: a store written by objchange 0.1 (schema 1, its DDL written out here as
the oracle: ``entries`` at creation, ``image_keys`` and the reference map's tables on their first
write) opens with today's code, completed when it can be written, read as it is when it cannot,
its rows intact; a store of another schema version is refused untouched. No model is loaded."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import PIL
import pytest

from faults import read_only
from objchange.drive.positions import Position
from objchange.drive.refmap import ReferenceMap
from objchange.io.image_keys import KEY_VERSION, ImageKeys, file_stamp
from objchange.io.schema import SCHEMA_VERSION, TABLES
from objchange.io.store import ReferenceStore, StoreError, pack_arrays

#: Schema 1 as objchange 0.1 wrote it (io/store.py, io/image_keys.py, drive/refmap.py on main).
OLD_APPLICATION_ID = 0x4F424A43
OLD_ENTRIES = ("CREATE TABLE IF NOT EXISTS entries (image TEXT NOT NULL, fingerprint TEXT NOT "
               "NULL, created REAL NOT NULL, payload BLOB NOT NULL, PRIMARY KEY (image, "
               "fingerprint))")
OLD_IMAGE_KEYS = ("CREATE TABLE IF NOT EXISTS image_keys (path TEXT NOT NULL, long_side INTEGER "
                  "NOT NULL, decoder TEXT NOT NULL, stamp TEXT NOT NULL, image TEXT NOT NULL, "
                  "width INTEGER NOT NULL, height INTEGER NOT NULL, PRIMARY KEY (path, "
                  "long_side, decoder))")
OLD_REFMAP = (
    "CREATE TABLE IF NOT EXISTS refmap_images (image TEXT PRIMARY KEY, path TEXT NOT NULL, "
    "file TEXT NOT NULL, kind TEXT, c1 REAL, c2 REAL, heading REAL, created REAL NOT NULL)",
    "CREATE TABLE IF NOT EXISTS refmap_descriptors (image TEXT NOT NULL, fingerprint TEXT NOT "
    "NULL, descriptor BLOB NOT NULL, PRIMARY KEY (image, fingerprint))",
)
DESCRIPTOR = np.array([0.6, 0.8, 0.0], dtype="<f4")


def old_store(path: Path, *, lazy_tables: bool, image_file: Path | None = None) -> None:
    """A schema-1 store of two entries; ``lazy_tables``: with one remembered image key (of
    ``image_file``) and one reference-map image, as 0.1's index left them."""
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("BEGIN IMMEDIATE")
    db.execute(f"PRAGMA application_id = {OLD_APPLICATION_ID}")
    db.execute("PRAGMA user_version = 1")
    db.execute(OLD_ENTRIES)
    db.execute("COMMIT")
    for k in range(2):
        db.execute("INSERT INTO entries VALUES (?, ?, ?, ?)",
                   (f"img{k}", "fp", 1000.0 + k, pack_arrays({"v": np.full(3, k)})))
    if lazy_tables:
        assert image_file is not None
        db.execute(OLD_IMAGE_KEYS)
        resolved, stamp = file_stamp(image_file)
        db.execute("INSERT OR REPLACE INTO image_keys VALUES (?, ?, ?, ?, ?, ?, ?)",
                   (resolved, 512, f"{KEY_VERSION}/pillow-{PIL.__version__}", stamp, "img0", 40,
                    30))
        for statement in OLD_REFMAP:
            db.execute(statement)
        db.execute("INSERT INTO refmap_images VALUES ('img0', 'a.png', '/data/a.png', 'xy', "
                   "1.5, -2.0, 90.0, 1000.0)")
        db.execute("INSERT INTO refmap_descriptors VALUES ('img0', 'dfp', ?)",
                   (DESCRIPTOR.tobytes(),))
    db.execute("PRAGMA journal_mode = DELETE")
    db.close()


def rows(path: Path) -> dict[str, list[tuple[object, ...]]]:
    """Every row of every table the file has, by table (read without the store's code)."""
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        names = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        return {n: sorted(db.execute(f"SELECT * FROM {n}").fetchall()) for n in names}


def version(path: Path) -> int:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        return int(db.execute("PRAGMA user_version").fetchone()[0])


@pytest.fixture
def image_file(tmp_path: Path) -> Path:
    path = tmp_path / "a.png"
    path.write_bytes(b"not decoded here: only its stamp matters")
    return path


def test_a_new_store_has_every_table_of_the_schema(tmp_path: Path) -> None:
    path = tmp_path / "new.sqlite"
    ReferenceStore(path).close()
    assert version(path) == SCHEMA_VERSION == 1
    assert set(rows(path)) == set(TABLES) == {"entries", "image_keys", "refmap_images",
                                              "refmap_descriptors"}


def test_the_schema_has_the_old_tables_columns(tmp_path: Path) -> None:
    """The schema's tables are those 0.1 created: same columns, types, keys."""
    old, new = tmp_path / "old.sqlite", tmp_path / "new.sqlite"
    with sqlite3.connect(old) as db:
        for statement in (OLD_ENTRIES, OLD_IMAGE_KEYS, *OLD_REFMAP):
            db.execute(statement)
    ReferenceStore(new).close()
    for name in TABLES:
        with sqlite3.connect(old) as a, sqlite3.connect(new) as b:
            assert (a.execute(f"PRAGMA table_info({name})").fetchall()
                    == b.execute(f"PRAGMA table_info({name})").fetchall()), name


@pytest.mark.parametrize("lazy_tables", [False, True])
def test_store_of_0_1_is_completed_with_its_rows_intact(tmp_path: Path, image_file: Path,
                                                         lazy_tables: bool) -> None:
    path = tmp_path / "old.sqlite"
    old_store(path, lazy_tables=lazy_tables, image_file=image_file)
    before = rows(path)
    with ReferenceStore(path) as store:
        assert not store.read_only and len(store) == 2
        got = store.get("img1", "fp")
        assert got is not None and got["v"].tolist() == [1, 1, 1]
        refmap = ReferenceMap(store)
        keys = ImageKeys(store)
        if lazy_tables:
            refs = refmap.load("dfp")
            assert refs.paths == ("a.png",) and refs.files == (Path("/data/a.png"),)
            assert refs.kind == "xy" and refs.coords.tolist() == [[1.5, -2.0]]
            np.testing.assert_array_equal(refs.descriptors, DESCRIPTOR[None])
            assert keys.recall(image_file, 512) == ("img0", (40, 30))
        else:
            assert len(refmap) == 0 and keys.recall(image_file, 512) is None
    assert version(path) == SCHEMA_VERSION
    after = rows(path)
    assert set(after) == set(TABLES)
    assert {n: r for n, r in after.items() if n in before} == before
    assert all(after[n] == [] for n in set(after) - set(before))

    # The completed store takes new rows in every table, and opens again as it is.
    with ReferenceStore(path) as store:
        ReferenceMap(store).add("img1", path="b.png", file=Path("/data/b.png"),
                                descriptor_fp="dfp", descriptor=DESCRIPTOR,
                                position=Position.xy(3.0, 4.0))
        ImageKeys(store).remember(image_file, 256, "img1", (20, 15))
        assert store.put("img2", "fp", {"v": np.zeros(1)})
    with ReferenceStore(path) as store:
        assert len(store) == 3 and len(ReferenceMap(store)) == 1 + lazy_tables
        assert ImageKeys(store).recall(image_file, 256) == ("img1", (20, 15))


def test_read_only_store_of_0_1_is_read_as_it_is(tmp_path: Path, image_file: Path) -> None:
    folder = tmp_path / "ro"
    folder.mkdir()
    path = folder / "old.sqlite"
    old_store(path, lazy_tables=False)
    before = path.read_bytes()
    with read_only(folder), ReferenceStore(path) as store:
        assert store.read_only and len(store) == 2
        assert len(ReferenceMap(store)) == 0 and ReferenceMap(store).load("dfp").keys == ()
        assert ImageKeys(store).recall(image_file, 512) is None
        got = store.get("img0", "fp")
        assert got is not None and got["v"].tolist() == [0, 0, 0]
    assert path.read_bytes() == before
    assert sorted(p.name for p in folder.iterdir()) == ["old.sqlite"]


@pytest.mark.parametrize("found", [0, SCHEMA_VERSION + 1])
def test_store_of_an_unknown_schema_is_refused_untouched(tmp_path: Path, found: int) -> None:
    path = tmp_path / "other.sqlite"
    old_store(path, lazy_tables=False)
    with sqlite3.connect(path) as db:
        db.execute(f"PRAGMA user_version = {found}")
    before = path.read_bytes()
    with pytest.raises(StoreError, match=f"has store schema {found}, expected"):
        ReferenceStore(path)
    assert path.read_bytes() == before
