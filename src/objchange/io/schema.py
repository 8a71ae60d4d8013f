"""The reference store's tables, under one schema version.

Schema 1 (:data:`SCHEMA_VERSION`) is every table of :data:`TABLES`:

- ``entries``: component values, one packed blob per (image content key, fingerprint)
  (:class:`objchange.io.store.ReferenceStore`);
- ``image_keys``: image files' content keys by file stamp (:mod:`objchange.io.image_keys`);
- ``refmap_images``, ``refmap_descriptors``: the reference map, each image's path, file and
  position, and its descriptors per descriptor fingerprint (:mod:`objchange.drive.refmap`).

A new store gets them all. Stores that objchange 0.1 wrote have ``entries`` and only those of
the others that a run had written to (0.1 created them on their first write, with these
columns): :meth:`ReferenceStore` completes such a store when it opens it where it can be
written (:func:`complete`, one transaction), and reads it as it is where it cannot, the tables it
lacks being empty temporary ones. A change to a table's columns is a new schema version: it
bumps :data:`SCHEMA_VERSION` and adds the statements that migrate a store of the version before.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator, Mapping
from contextlib import contextmanager

SCHEMA_VERSION = 1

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


def create(db: sqlite3.Connection) -> None:
    """Create every table of the schema and mark the version (in the caller's transaction)."""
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


def missing_tables(db: sqlite3.Connection) -> tuple[str, ...]:
    """The tables of :data:`TABLES` the store's file lacks."""
    present = {row[0] for row in db.execute(
        "SELECT name FROM main.sqlite_master WHERE type = 'table'")}
    return tuple(name for name in TABLES if name not in present)


def complete(db: sqlite3.Connection, *, read_only: bool) -> None:
    """Create the tables of :data:`TABLES` the store lacks: in one transaction, or, for a
    ``read_only`` store, empty and temporary (the file is not written)."""
    missing = missing_tables(db)
    if not missing:
        return
    if read_only:
        for name in missing:
            db.execute(create_table(name, temporary=True))
        return
    with transaction(db):
        for name in missing:
            db.execute(create_table(name))
