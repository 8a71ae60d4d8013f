"""The reference store's tables and their migrations, under one schema version.

Schema 2 (:data:`SCHEMA_VERSION`) is every table of :data:`TABLES`, created with the store:

- ``entries``: component values, one packed blob per (image content key, fingerprint)
  (:class:`objchange.io.store.ReferenceStore`);
- ``image_keys``: image files' content keys by file stamp (:mod:`objchange.io.image_keys`);
- ``refmap_images``, ``refmap_descriptors``: the reference map, each image's path, file,
  position and its descriptors per descriptor fingerprint (:mod:`objchange.drive.refmap`).

Schema 1 had ``entries`` alone at creation; the other tables, with the same columns, were
created on their first write. :data:`MIGRATIONS` brings a store of each older version to the
next one; :meth:`ReferenceStore` applies them when it opens a writable store, in one
transaction per step. A read-only store of an older version is read as it is: the tables it
lacks are empty temporary ones (:func:`missing_tables`).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator, Mapping
from contextlib import contextmanager

SCHEMA_VERSION = 2

#: Each table's columns and key, by table name.
TABLES: Mapping[str, str] = {
    "entries": "(image TEXT NOT NULL, fingerprint TEXT NOT NULL, created REAL NOT NULL, "
               "payload BLOB NOT NULL, PRIMARY KEY (image, fingerprint))",
    "image_keys": "(path TEXT NOT NULL, long_side INTEGER NOT NULL, decoder TEXT NOT NULL, "
                  "stamp TEXT NOT NULL, image TEXT NOT NULL, width INTEGER NOT NULL, "
                  "height INTEGER NOT NULL, PRIMARY KEY (path, long_side, decoder))",
    "refmap_images": "(image TEXT PRIMARY KEY, path TEXT NOT NULL, file TEXT NOT NULL, "
                     "kind TEXT, c1 REAL, c2 REAL, heading REAL, created REAL NOT NULL)",
    "refmap_descriptors": "(image TEXT NOT NULL, fingerprint TEXT NOT NULL, descriptor BLOB NOT "
                          "NULL, PRIMARY KEY (image, fingerprint))",
}


def create_table(name: str, *, temporary: bool = False) -> str:
    """The statement creating table ``name`` of :data:`TABLES` unless it exists (``temporary``:
    in the connection's temporary database, beside a read-only file)."""
    return f"CREATE {'TEMP ' if temporary else ''}TABLE IF NOT EXISTS {name} {TABLES[name]}"


#: ``MIGRATIONS[v]``: the statements that turn a store of schema ``v`` into one of ``v + 1``.
MIGRATIONS: Mapping[int, tuple[str, ...]] = {
    1: tuple(create_table(name) for name in ("image_keys", "refmap_images",
                                             "refmap_descriptors")),
}
#: The oldest schema a store can have and still be opened (and migrated).
OLDEST_VERSION = min(MIGRATIONS, default=SCHEMA_VERSION)


def create(db: sqlite3.Connection) -> None:
    """Create every table of the current schema (in the caller's transaction)."""
    for name in TABLES:
        db.execute(create_table(name))
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")


@contextmanager
def transaction(db: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    """``with transaction(db): ...``: the block's statements in one write transaction of the
    autocommit connection ``db``, rolled back when the block raises."""
    db.execute("BEGIN IMMEDIATE")
    try:
        yield db
        db.execute("COMMIT")
    except BaseException:
        if db.in_transaction:  # SQLite ends it itself on some errors (a full device)
            db.execute("ROLLBACK")
        raise


def migrate(db: sqlite3.Connection) -> None:
    """Bring the store to the current schema, one transaction per step (from the version it has
    once the step's transaction holds the write lock: another process may have migrated it)."""
    version = 0
    while version < SCHEMA_VERSION:
        with transaction(db):
            (version,) = db.execute("PRAGMA user_version").fetchone()
            if version < SCHEMA_VERSION:
                for statement in MIGRATIONS[version]:
                    db.execute(statement)
                version += 1
                db.execute(f"PRAGMA user_version = {version}")


def missing_tables(db: sqlite3.Connection) -> tuple[str, ...]:
    """The tables of :data:`TABLES` the store's file lacks."""
    present = {row[0] for row in db.execute(
        "SELECT name FROM main.sqlite_master WHERE type = 'table'")}
    return tuple(name for name in TABLES if name not in present)


def supply_missing(db: sqlite3.Connection) -> None:
    """Give a read-only store of an older schema the tables it lacks, empty and temporary (the
    file is not written)."""
    for name in missing_tables(db):
        db.execute(create_table(name, temporary=True))
