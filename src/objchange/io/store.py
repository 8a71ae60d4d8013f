"""The reference store: proposals and features of reference images, computed once (offline).

One SQLite file (the embedded default). Each entry is keyed by the image's content hash and the
fingerprint of the models and options that made it, so a changed model never serves stale
features; its arrays are one compressed ``.npz`` blob. Every entry is written in its own
transaction: an interrupted run loses nothing already stored, and SQLite's locking keeps two
processes writing the same store consistent. A file that is not an objchange store, or a damaged
one, is an error: it is never rebuilt over the user's data.
"""

from __future__ import annotations

import hashlib
import io
import json
import sqlite3
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: SQLite application_id marking an objchange store ("OBJC").
APPLICATION_ID = 0x4F424A43
SCHEMA_VERSION = 1


class StoreError(ValueError):
    """The store file cannot be used (not a store, damaged, or of another schema version); a
    ValueError, so the CLI reports it as bad input (exit code 2)."""


def fingerprint(options: Mapping[str, Any]) -> str:
    """A short stable digest of JSON-serialisable model / option settings."""
    text = json.dumps(options, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _pack(arrays: Mapping[str, NDArray[Any]]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})  # type: ignore[arg-type]
    return buf.getvalue()


def _unpack(blob: bytes, key: str) -> dict[str, NDArray[Any]]:
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (ValueError, OSError, EOFError) as exc:
        raise StoreError(f"store entry {key} is damaged ({exc})") from exc


class ReferenceStore:
    """A SQLite file of entries ``(image hash, fingerprint) -> dict of arrays``.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | Path, *, create: bool = True, timeout_s: float = 60.0):
        self.path = Path(path)
        if not self.path.exists() and not create:
            raise FileNotFoundError(f"--db: no such store: {self.path}")
        if self.path.exists() and not self.path.is_file():
            raise StoreError(f"--db: {self.path} is not a file")
        is_new = not self.path.exists() or self.path.stat().st_size == 0
        if is_new:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None)
        try:
            self._open(is_new)
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise StoreError(
                f"--db: {self.path} is not a readable objchange store ({exc}); "
                "it was left untouched"
            ) from exc
        except StoreError:
            self._db.close()
            raise

    def _open(self, is_new: bool) -> None:
        db = self._db
        if is_new:
            db.execute("BEGIN IMMEDIATE")
            (app,) = db.execute("PRAGMA application_id").fetchone()
            if app == 0:
                db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                db.execute(
                    "CREATE TABLE IF NOT EXISTS entries (image TEXT NOT NULL, "
                    "fingerprint TEXT NOT NULL, created REAL NOT NULL, payload BLOB NOT NULL, "
                    "PRIMARY KEY (image, fingerprint))"
                )
            db.execute("COMMIT")
        (app,) = db.execute("PRAGMA application_id").fetchone()
        if app != APPLICATION_ID:
            raise StoreError(
                f"--db: {self.path} is an SQLite file but not an objchange store "
                f"(application_id {app:#x}, expected {APPLICATION_ID:#x}); it was left untouched"
            )
        (version,) = db.execute("PRAGMA user_version").fetchone()
        if version != SCHEMA_VERSION:
            raise StoreError(
                f"--db: {self.path} has store schema {version}, expected {SCHEMA_VERSION}"
            )
        (check,) = db.execute("PRAGMA quick_check").fetchone()
        if check != "ok":
            raise StoreError(f"--db: {self.path} is damaged ({check}); it was left untouched")
        db.execute("PRAGMA journal_mode = WAL")

    def get(self, image: str, fp: str) -> dict[str, NDArray[Any]] | None:
        """The arrays stored for (image hash, fingerprint), or None."""
        row = self._db.execute(
            "SELECT payload FROM entries WHERE image = ? AND fingerprint = ?", (image, fp)
        ).fetchone()
        return None if row is None else _unpack(row[0], f"{image[:12]}/{fp[:12]}")

    def put(self, image: str, fp: str, arrays: Mapping[str, NDArray[Any]]) -> None:
        """Store (or replace) the arrays for (image hash, fingerprint) in one transaction."""
        blob = _pack(arrays)
        self._db.execute(
            "INSERT OR REPLACE INTO entries (image, fingerprint, created, payload) "
            "VALUES (?, ?, ?, ?)", (image, fp, time.time(), blob),
        )

    def __contains__(self, key: tuple[str, str]) -> bool:
        return self._db.execute(
            "SELECT 1 FROM entries WHERE image = ? AND fingerprint = ?", key
        ).fetchone() is not None

    def keys(self) -> Iterator[tuple[str, str]]:
        """(image hash, fingerprint) of every entry, oldest first."""
        yield from self._db.execute("SELECT image, fingerprint FROM entries ORDER BY created")

    def __len__(self) -> int:
        (n,) = self._db.execute("SELECT COUNT(*) FROM entries").fetchone()
        return int(n)

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> ReferenceStore:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
