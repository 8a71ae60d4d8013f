"""The reference store: proposals and features of reference images, computed once (offline).

One SQLite file (the embedded default). Each entry is keyed by the image's content hash and the
fingerprint of the models and options that made it, so a changed model never serves stale
features; its arrays are one compressed blob (:func:`pack_arrays`; entries that 0.1 stored as
``.npz`` blobs are still read). Every entry is written in its own
transaction: an interrupted run loses nothing already stored, and SQLite's locking keeps two
processes writing the same store consistent. A file that is not an objchange store, or a damaged
one, is an error: it is never rebuilt over the user's data.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import sqlite3
import struct
import time
import warnings
import zipfile
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any
from urllib.parse import quote

import numpy as np
from numpy.typing import NDArray

from objchange.core.errors import StoreError as StoreError  # re-exported: the store's errors
from objchange.io import schema
from objchange.io.atomic import NoSpaceError
from objchange.io.schema import SCHEMA_VERSION

#: SQLite application_id marking an objchange store ("OBJC").
APPLICATION_ID = 0x4F424A43


class StoreMissing(StoreError, FileNotFoundError):
    """The store file does not exist and was not to be created."""


class DamagedEntryError(StoreError):
    """One entry's payload does not unpack; the rest of the store is fine (recompute it and
    :meth:`ReferenceStore.put` it with ``replace=True``)."""


class StoreWarning(UserWarning):
    """Something about the store the user should know, that does not stop the run (a read-only
    store, a damaged entry recomputed); its text begins with ``"store: "``, as a
    :class:`StoreError`'s does."""


def fingerprint(options: Mapping[str, Any]) -> str:
    """A short stable digest of JSON-serialisable model / option settings."""
    text = json.dumps(options, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


#: The first bytes of a packed entry (:func:`pack_arrays`).
PACK_MAGIC = b"OBJCPK1\n"
PACK_LEVEL = 3  # zlib level: faster to write than .npz's 6, slightly larger, as fast to read
_LENGTH = struct.Struct("<I")


def pack_arrays(arrays: Mapping[str, NDArray[Any]]) -> bytes:
    """``arrays`` as one blob: :data:`PACK_MAGIC`, then one zlib stream (whose checksum covers
    it all) of the JSON header's length, the header ``[[name, dtype, shape], ...]`` and each
    array's C-order bytes. Object arrays are refused (nothing is pickled)."""
    items = [(name, np.asarray(value, order="C")) for name, value in arrays.items()]
    for name, value in items:
        if value.dtype.hasobject:
            raise TypeError(f"arrays[{name!r}]: expected a numeric or string array, got dtype "
                            "object")
    header = json.dumps([[name, v.dtype.str, list(v.shape)] for name, v in items]).encode()
    body = b"".join([_LENGTH.pack(len(header)), header, *(v.tobytes() for _, v in items)])
    return PACK_MAGIC + zlib.compress(body, PACK_LEVEL)


def unpack_arrays(blob: bytes) -> dict[str, NDArray[Any]]:
    """The arrays of a :func:`pack_arrays` blob (or of a ``.npz`` one, as 0.1 stored them);
    ValueError when it is damaged."""
    if blob.startswith(b"PK\x03\x04"):
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    if not blob.startswith(PACK_MAGIC):
        raise ValueError(f"expected a blob starting with {PACK_MAGIC!r}, got {blob[:8]!r}")
    body = zlib.decompress(blob[len(PACK_MAGIC):])
    (length,) = _LENGTH.unpack_from(body)
    offset = _LENGTH.size + length
    out: dict[str, NDArray[Any]] = {}
    for name, dtype, shape in json.loads(body[_LENGTH.size:offset]):
        kind = np.dtype(dtype)
        size = kind.itemsize * int(np.prod(shape, dtype=np.int64))
        if offset + size > len(body):
            raise ValueError(f"array {name!r} ends after the blob's {len(body)} bytes")
        out[name] = (np.zeros(tuple(shape), kind) if size == 0 else np.frombuffer(
            body, kind, count=size // kind.itemsize, offset=offset).reshape(tuple(shape)).copy())
        offset += size
    if offset != len(body):
        raise ValueError(f"{len(body) - offset} bytes after the last array")
    return out


def _unpack(blob: bytes, key: str) -> dict[str, NDArray[Any]]:
    try:
        return unpack_arrays(blob)
    except (ValueError, TypeError, OSError, EOFError, KeyError, struct.error, zlib.error,
            zipfile.BadZipFile) as exc:
        raise DamagedEntryError(f"entry {key} is damaged ({exc})") from exc


def _no_space(path: Path, exc: sqlite3.OperationalError) -> NoSpaceError:
    name = getattr(exc, "sqlite_errorname", "SQLITE_FULL")
    why = str(exc) if name == "SQLITE_FULL" else f"{exc}: {name}"
    return NoSpaceError(errno.ENOSPC, f"no space left on the device for {path} ({why}); "
                        "every entry stored before is kept, nothing was half-written",
                        parameter="store")


#: SQLite's names of the errors a full device gives: a write, and growing the write-ahead
#: log's shared-memory index (which readers need too).
_FULL_ERRORS = frozenset({"SQLITE_FULL", "SQLITE_IOERR_SHMSIZE"})


def _is_full(exc: sqlite3.OperationalError) -> bool:
    return (getattr(exc, "sqlite_errorname", "") in _FULL_ERRORS
            or "full" in str(exc).lower())


class _Connection(sqlite3.Connection):
    """A store's connection: a statement that finds no space left on the device raises
    :class:`NoSpaceError` (whoever runs it: entries, the reference map, image keys)."""

    store_path = Path()

    def execute(self, sql: str, parameters: Any = (), /) -> sqlite3.Cursor:
        try:
            return super().execute(sql, parameters)
        except sqlite3.OperationalError as exc:
            if _is_full(exc):
                raise _no_space(self.store_path, exc) from exc
            raise


def _is_read_only(exc: sqlite3.OperationalError) -> bool:
    text = str(exc).lower()
    return "readonly" in text or "read-only" in text or "unable to open" in text


def _writable(path: Path) -> bool:
    """Whether a store at ``path`` can be written: the file (when it exists) and its folder
    (SQLite's journal files live beside it)."""
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return os.access(folder, os.W_OK | os.X_OK) and (not path.exists()
                                                      or os.access(path, os.W_OK))


class ReferenceStore:
    """A SQLite file of entries ``(image hash, fingerprint) -> dict of arrays``.

    A store that cannot be written (a read-only file, folder or mount) is opened read-only
    (:attr:`read_only`): its entries are served, also those still in its write-ahead log when
    its ``-shm`` index is there (else that is a :class:`StoreError` saying so), :meth:`put`
    stores nothing and says so once (a :class:`StoreWarning`), and no journal files are left
    beside it. A new store in a folder that cannot be written is an empty read-only store. No
    space left on the device, for any statement (:meth:`execute`), is a
    :class:`objchange.io.atomic.NoSpaceError`; the entries stored before are kept. A store that
    lacks tables of the schema (written by objchange 0.1) gets them when it can be written, else
    is read as it is (:mod:`objchange.io.schema`).

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | Path, *, create: bool = True, timeout_s: float = 60.0):
        self.path = Path(path)
        if not self.path.exists() and not create:
            raise StoreMissing(f"no such store: {self.path}")
        if self.path.exists() and not self.path.is_file():
            raise StoreError(f"{self.path} is not a file")
        self.read_only = not _writable(self.path)
        self._warned = False
        try:
            self._db = self._connect(timeout_s)
        except sqlite3.OperationalError as exc:
            if self.read_only or not _is_read_only(exc):
                raise self._unreadable(exc) from exc
            self.read_only = True  # e.g. a read-only file system that os.access did not tell
            self._db = self._connect(timeout_s)

    def _connect(self, timeout_s: float) -> sqlite3.Connection:
        """Open (creating when new and writable) and check the store; StoreError otherwise."""
        exists = self.path.exists() and self.path.stat().st_size > 0
        if self.read_only and not exists:
            db = sqlite3.connect(":memory:", isolation_level=None, factory=_Connection)
            self._create(db)
            return db
        wal = self.path.with_name(self.path.name + "-wal")
        logged = self.read_only and wal.is_file() and wal.stat().st_size > 0
        if self.read_only:
            # immutable=1 reads the main file alone (no lock, no -shm file): right unless the
            # write-ahead log holds entries not yet folded in (a run killed before closing),
            # which plain read-only mode reads through the existing -shm index.
            uri = f"file:{quote(str(self.path.resolve()))}?mode=ro"
            db = sqlite3.connect(uri + ("" if logged else "&immutable=1"), uri=True,
                                 timeout=timeout_s, isolation_level=None, factory=_Connection)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            db = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None,
                                 factory=_Connection)
        assert isinstance(db, _Connection)
        db.store_path = self.path
        try:
            if not exists:
                self._create(db)
            self._check(db)
            if not self.read_only:
                db.execute("PRAGMA journal_mode = WAL")
        except sqlite3.OperationalError as exc:
            db.close()
            if _is_full(exc):
                raise _no_space(self.path, exc) from exc
            if _is_read_only(exc) and not self.read_only:
                raise
            if logged:
                raise self._log_unreadable(wal, exc) from exc
            raise self._unreadable(exc) from exc
        except sqlite3.DatabaseError as exc:
            db.close()
            raise self._unreadable(exc) from exc
        except (StoreError, NoSpaceError):
            db.close()
            raise
        return db

    def _log_unreadable(self, wal: Path, exc: sqlite3.Error) -> StoreError:
        shm = self.path.with_name(self.path.name + "-shm")
        lacking = "" if shm.exists() else f", without {shm.name} beside it"
        return StoreError(
            f"{self.path} cannot be written and its write-ahead log {wal.name} "
            f"({wal.stat().st_size:,} bytes) still holds entries (a run stopped before closing "
            f"the store) that SQLite cannot read here ({exc}{lacking}); open the store once "
            f"where it can be written (opening it there folds the log in), "
            f"or copy {self.path.name} with {wal.name} to a writable folder and use the copy")

    def _unreadable(self, exc: sqlite3.Error) -> StoreError:
        return StoreError(f"{self.path} is not a readable objchange store ({exc}); "
                          "it was left untouched")

    @staticmethod
    def _create(db: sqlite3.Connection) -> None:
        with schema.transaction(db):
            (app,) = db.execute("PRAGMA application_id").fetchone()
            if app == 0:
                db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                schema.create(db)

    def _check(self, db: sqlite3.Connection) -> None:
        (app,) = db.execute("PRAGMA application_id").fetchone()
        if app != APPLICATION_ID:
            raise StoreError(
                f"{self.path} is an SQLite file but not an objchange store "
                f"(application_id {app:#x}, expected {APPLICATION_ID:#x}); it was left untouched"
            )
        (version,) = db.execute("PRAGMA user_version").fetchone()
        if version != SCHEMA_VERSION:
            raise StoreError(
                f"{self.path} has store schema {version}, expected {SCHEMA_VERSION}"
            )
        (check,) = db.execute("PRAGMA quick_check").fetchone()
        if check != "ok":
            raise StoreError(f"{self.path} is damaged ({check}); it was left untouched")
        schema.complete(db, read_only=self.read_only)

    def get(self, image: str, fp: str) -> dict[str, NDArray[Any]] | None:
        """The arrays stored for (image hash, fingerprint), or None; a payload that does not
        unpack is a :class:`DamagedEntryError`."""
        row = self._db.execute(
            "SELECT payload FROM entries WHERE image = ? AND fingerprint = ?", (image, fp)
        ).fetchone()
        return None if row is None else _unpack(row[0], f"{image[:12]}/{fp[:12]}")

    def put(self, image: str, fp: str, arrays: Mapping[str, NDArray[Any]], *,
            replace: bool = False) -> bool:
        """Store the arrays for (image hash, fingerprint) in one transaction; returns whether
        this call stored them: False when the entry is already there (stored by another process,
        say; ``replace=True`` replaces it) or the store is read-only."""
        if self.read_only:
            if not self._warned:
                self._warned = True
                warnings.warn(f"store: {self.path} is read-only: what it lacks is computed but "
                              "not stored", StoreWarning, stacklevel=2)
            return False
        blob = pack_arrays(arrays)
        verb = "REPLACE" if replace else "IGNORE"
        cursor = self._db.execute(
            f"INSERT OR {verb} INTO entries (image, fingerprint, created, payload) "
            "VALUES (?, ?, ?, ?)", (image, fp, time.time(), blob),
        )
        return cursor.rowcount > 0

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

    def execute(self, sql: str, parameters: Any = (), /) -> sqlite3.Cursor:
        """Run one statement on the store's tables (:mod:`objchange.io.schema`; autocommit
        unless inside :meth:`transaction`)."""
        return self._db.execute(sql, parameters)

    @contextmanager
    def transaction(self) -> Iterator[ReferenceStore]:
        """``with store.transaction(): ...``: the block's :meth:`execute` statements in one
        write transaction, rolled back when the block raises."""
        with schema.transaction(self._db):
            yield self

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> ReferenceStore:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
