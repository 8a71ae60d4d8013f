"""Atomic output: every file appears whole or not at all (write to a temporary file in the same
folder, rename), and a set of files appears as a set (:func:`write_folder`, :func:`write_set`;
read one with :func:`read_set`).

Temporary files are named ``.<name>.<random letters>.tmp`` beside their target; what a killed
process leaves of them is removed, and a set it had begun to rename into place is finished, by
:func:`remove_leftovers` and by the next :func:`write_folder` into the same folder. Nothing is
ever written outside the target folder, and no folder is replaced, moved or copied.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import io
import json
import os
import re
import secrets
import stat
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.errors import DiskFullError

#: errno values that mean the device (or the user's quota) is full.
NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


class NoSpaceError(DiskFullError):
    """No space left on the device (or quota) for an output; nothing was half-written."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _no_space(target: Path, exc: BaseException) -> BaseException:
    """A NoSpaceError for ``exc`` when it is a full device, else ``exc`` itself."""
    if isinstance(exc, OSError) and not isinstance(exc, NoSpaceError) and (
            exc.errno in NO_SPACE_ERRNOS):
        return NoSpaceError(exc.errno, f"{target}: no space left on the device ({exc}); "
                            "nothing was half-written")
    return exc


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parent folders are created; the file gets the usual
    permissions, 0666 less the umask, not mkstemp's 0600)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        error = _no_space(target, exc)
        if error is exc:
            raise
        raise error from exc
    return target


_LEFTOVER = re.compile(r"\..+\.[A-Za-z0-9_]+\.tmp")


def _is_leftover(name: str) -> bool:
    """Whether ``name`` is one of this module's temporary file names
    (``.<name>.<letters>.tmp``)."""
    return _LEFTOVER.fullmatch(name) is not None


#: The journal of a set being renamed into place (:func:`write_folder`).
JOURNAL = ".objchange-set.journal"
#: The marker's member listing the other files of a set (:func:`write_set`).
FILES_KEY = "files"


def entry_kind(mode: int) -> str | None:
    """What a directory entry of ``st_mode`` ``mode`` is, in words; None for a regular file."""
    if stat.S_ISREG(mode):
        return None
    for test, words in ((stat.S_ISDIR, "a folder"), (stat.S_ISLNK, "a symbolic link"),
                        (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return words
    return "a device"


def _lstat(fd: int, name: str) -> os.stat_result | None:
    try:
        return os.stat(name, dir_fd=fd, follow_symlinks=False)
    except FileNotFoundError:
        return None


def _is_regular(fd: int, name: str) -> bool:
    st = _lstat(fd, name)
    return st is not None and stat.S_ISREG(st.st_mode)


def _stage(fd: int, name: str, data: bytes) -> str:
    """Write ``data`` to a new temporary file for ``name`` in the folder ``fd``, flushed to
    disk, with the usual permissions (0666 less the umask); returns its name."""
    while True:
        tmp = f".{name}.{secrets.token_hex(4)}.tmp"
        try:
            out = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666, dir_fd=fd)
        except FileExistsError:
            continue
        try:
            with os.fdopen(out, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        except BaseException:
            os.unlink(tmp, dir_fd=fd)
            raise
        return tmp


def _apply(fd: int, journal: Mapping[str, Any]) -> None:
    """Carry out a journal: rename each staged file into place (one already renamed is
    skipped), remove the named regular files, then drop the journal."""
    for tmp, name in journal["rename"]:
        with suppress(FileNotFoundError):  # renamed before the writer was killed
            os.replace(tmp, name, src_dir_fd=fd, dst_dir_fd=fd)
    for name in journal["remove"]:
        if _is_regular(fd, name):
            os.unlink(name, dir_fd=fd)
    os.fsync(fd)
    os.unlink(JOURNAL, dir_fd=fd)


def _read_journal(fd: int) -> dict[str, Any] | None:
    """The folder's journal when it holds one of plain names, else None."""
    if not _is_regular(fd, JOURNAL):
        return None
    try:
        with os.fdopen(os.open(JOURNAL, os.O_RDONLY, dir_fd=fd), "rb") as fh:
            journal = json.loads(fh.read())
        pairs = [(str(t), str(n)) for t, n in journal["rename"]]
        remove = [str(n) for n in journal["remove"]]
    except (OSError, ValueError, TypeError, KeyError):
        return None
    if not all(_is_leftover(t) and _plain(n) for t, n in pairs) or not all(map(_plain, remove)):
        return None
    return {"rename": pairs, "remove": remove}


def _plain(name: str) -> bool:
    return (Path(name).name == name and name not in ("", ".", "..") and not _is_leftover(name)
            and name != JOURNAL)


def _recover(fd: int, names: Iterable[str] | None = None) -> int:
    """Finish the set an interrupted writer had journaled in the folder ``fd``, then remove the
    temporary files killed writers left there (only those of ``names`` and of the journal when
    given); returns how many were removed."""
    journal = _read_journal(fd)
    if journal is not None:
        _apply(fd, journal)
    elif _is_regular(fd, JOURNAL):
        os.unlink(JOURNAL, dir_fd=fd)
    targets = None if names is None else {*names, JOURNAL}
    removed = 0
    for name in os.listdir(fd):
        if (_is_leftover(name) and (targets is None or name[1:].rsplit(".", 2)[0] in targets)
                and _is_regular(fd, name)):
            os.unlink(name, dir_fd=fd)
            removed += 1
    return removed


@contextmanager
def _folder(path: Path, *, create: bool) -> Iterator[tuple[int, list[Path]]]:
    """(descriptor, folders created) of folder ``path``, held under an exclusive lock (one writer
    at a time); with ``create`` missing folders are made (mode 0777 less the umask)."""
    created: list[Path] = []
    if create:
        missing = []
        p = path.absolute()
        while not os.path.lexists(p):
            missing.append(p)
            p = p.parent
        for m in reversed(missing):
            try:
                os.mkdir(m)
            except FileExistsError:
                continue
            created.append(m)
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        with suppress(OSError):  # a file system without locks: one writer at a time is then
            fcntl.flock(fd, fcntl.LOCK_EX)  # the caller's care
        yield fd, created
    finally:
        os.close(fd)


def remove_leftovers(folder: str | Path) -> int:
    """Finish the sets that killed writers had journaled anywhere under ``folder`` and remove
    their temporary files (``.<name>.<letters>.tmp``); returns how many. Nothing else is
    touched (no folder is removed)."""
    root = Path(folder)
    if not root.is_dir():
        return 0
    removed = 0
    for dirpath, _, _ in os.walk(root):
        try:
            with _folder(Path(dirpath), create=False) as (fd, _):
                removed += _recover(fd)
        except PermissionError:
            continue
    return removed


def write_folder(folder: str | Path, files: Mapping[str, bytes], *,
                 remove: Iterable[str] = ()) -> dict[str, Path]:
    """Write ``files`` ({file name: bytes}) into ``folder`` as one set and remove the regular
    files named in ``remove``; returns {file name: path}.

    Each file is written to a temporary file in ``folder`` itself, flushed to disk; then a
    journal listing the renames is written, the files are renamed into place in the order given
    (the last one last: a set's marker) and the journal is removed. A writer killed before the
    journal leaves the old files as they were (its temporary files are removed by the next
    call for the same names or by :func:`remove_leftovers`); one killed after it has its set
    finished by them, and :func:`read_set` reads through the journal meanwhile. ``folder`` (a
    symbolic link is followed), its mode and owner and its other entries are never changed;
    missing folders are created (and removed again when the write fails). An existing entry of
    one of the names that is not a regular file (a folder, a symbolic link, a FIFO) is a
    ValueError before anything is written. A full device is a :class:`NoSpaceError`, with
    nothing changed.
    """
    target = Path(folder)
    remove = list(remove)
    names = [*files, *remove]
    for name in names:
        if not isinstance(name, str) or not _plain(name):
            raise ValueError(f"files: expected plain file names, got {name!r}")
    staged: list[tuple[str, str]] = []
    with _folder(target, create=True) as (fd, created):
        try:
            _recover(fd, names)
            for name in files:
                st = _lstat(fd, name)
                kind = None if st is None else entry_kind(st.st_mode)
                if kind is not None:
                    raise ValueError(f"folder: {target / name} is {kind}, not a file this "
                                     f"library wrote; nothing was written (move it away or "
                                     f"choose another folder)")
            for name, data in files.items():
                staged.append((_stage(fd, name, data), name))
            journal = json.dumps({"rename": staged, "remove": remove}).encode()
            tmp = _stage(fd, JOURNAL, journal)
            os.replace(tmp, JOURNAL, src_dir_fd=fd, dst_dir_fd=fd)
        except BaseException as exc:
            for tmp, _ in staged:
                with suppress(FileNotFoundError):
                    os.unlink(tmp, dir_fd=fd)
            for made in reversed(created):
                with suppress(OSError):
                    os.rmdir(made)
            error = _no_space(target, exc)
            if error is exc:
                raise
            raise error from exc
        _apply(fd, {"rename": staged, "remove": remove})
    return {name: target / name for name in files}


def _digest(data: bytes) -> dict[str, Any]:
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def _listing(marker: bytes) -> dict[str, dict[str, Any]]:
    """{file name: {"bytes", "sha256"}} of a set's marker; ValueError when it lists none."""
    obj = json.loads(marker)
    files = obj.get(FILES_KEY) if isinstance(obj, dict) else None
    if not isinstance(files, dict) or not all(
            isinstance(v, dict) and _plain(str(k)) for k, v in files.items()):
        raise ValueError(f"expected a JSON object with a {FILES_KEY!r} listing")
    return files


def written_set(folder: str | Path, marker: str = "result.json") -> list[str]:
    """The names of the set whose ``marker`` is in ``folder`` (the marker last) that are
    regular files with the size and SHA-256 their marker lists: what :func:`write_set` wrote
    and nobody changed since; [] without a readable marker."""
    root = Path(folder)
    try:
        listing = _listing((root / marker).read_bytes())
    except (OSError, ValueError):
        return []
    kept = []
    for name, info in listing.items():
        path = root / name
        try:
            if not path.is_symlink() and path.is_file() and _digest(path.read_bytes()) == info:
                kept.append(name)
        except OSError:
            continue
    return [*kept, marker]


def write_set(folder: str | Path, files: Mapping[str, bytes], record: Mapping[str, Any], *,
              marker: str = "result.json") -> dict[str, Path]:
    """Write ``files`` and their ``marker`` (JSON: ``record`` and, under :data:`FILES_KEY`,
    each file's size and SHA-256) into ``folder`` as one set (:func:`write_folder`, the marker
    renamed last); files of the previous set there that this one lacks are removed when they
    are still as written (:func:`written_set`). Returns {file name: path}, the marker's last."""
    if FILES_KEY in record or marker in files:
        raise ValueError(f"record: expected no {FILES_KEY!r} member and files without "
                         f"{marker!r}, got {sorted(record)} and {sorted(files)}")
    data = json_bytes({**record, FILES_KEY: {n: _digest(d) for n, d in files.items()}})
    stale = [n for n in written_set(folder, marker) if n not in files and n != marker]
    return write_folder(folder, {**files, marker: data}, remove=stale)


def read_set(folder: str | Path, marker: str = "result.json", *,
             attempts: int = 100) -> dict[str, bytes]:
    """{file name: bytes} of the complete set in ``folder`` written by :func:`write_set`, the
    marker included: the previous set or the new one while a writer runs (or was killed), never
    a mix. ValueError when ``folder`` holds no complete set."""
    root = Path(folder)
    problem = "no marker"
    for attempt in range(attempts):
        if attempt:
            time.sleep(0.01)
        try:
            got = _read_once(root, marker)
        except OSError as exc:
            raise ValueError(f"folder: cannot read {root} ({exc})") from exc
        if isinstance(got, dict):
            return got
        problem = got
    raise ValueError(f"folder: {root} holds no complete set ({problem})")


def _read_once(root: Path, marker: str) -> dict[str, bytes] | str:
    """The set read once (files through the journal when there is one), or what is wrong;
    under a shared lock (no writer renames meanwhile) where the file system has locks."""
    fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY)
    try:
        with suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_SH)
        journal = _read_journal(fd)
        where = {n: t for t, n in journal["rename"]} if journal else {}

        def read(name: str) -> bytes:
            for candidate in (where.get(name), name):
                if candidate is None:
                    continue
                try:
                    with os.fdopen(os.open(candidate, os.O_RDONLY, dir_fd=fd), "rb") as fh:
                        return fh.read()
                except FileNotFoundError:
                    continue
            raise FileNotFoundError(name)

        try:
            found = {marker: read(marker)}
            for name, info in _listing(found[marker]).items():
                found[name] = read(name)
                if _digest(found[name]) != info:
                    return f"{name} differs from what {marker} lists"
        except FileNotFoundError as exc:
            return f"{exc} is missing"
        except ValueError as exc:
            return f"{marker}: {exc}"
        return found
    finally:
        os.close(fd)


def write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


_COMPACT = json.JSONEncoder(separators=(", ", ": "), allow_nan=False).encode


def _flat(value: Any) -> bool:
    """Whether ``value`` holds nothing deeper than lists of scalars (it is written on one
    line)."""
    items = value.values() if isinstance(value, dict) else value
    return not any(isinstance(v, dict) or (isinstance(v, list | tuple) and any(
        isinstance(x, dict | list | tuple) for x in v)) for v in items)


def _lines(value: Any, indent: str) -> str:
    if not isinstance(value, dict | list | tuple) or not value or _flat(value):
        return _COMPACT(value)
    inner = indent + "  "
    if isinstance(value, dict):
        members = [f"{inner}{_COMPACT(str(k))}: {_lines(v, inner)}" for k, v in value.items()]
        return "{\n" + ",\n".join(members) + "\n" + indent + "}"
    return "[\n" + ",\n".join(inner + _lines(v, inner) for v in value) + "\n" + indent + "]"


def json_bytes(obj: Any) -> bytes:
    """``obj`` as UTF-8 JSON with a final newline (NaN is refused), indented by two spaces down
    to the innermost records: a dict or list holding nothing deeper than lists of scalars (a
    ranked cell, a box, a metrics row) is one line, written by the C encoder."""
    return (_lines(obj, "") + "\n").encode("utf-8")


def npy_bytes(array: NDArray[Any]) -> bytes:
    """``array`` in .npy format."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    return buf.getvalue()


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically (NaN is refused)."""
    return write_bytes(path, json_bytes(obj))


def write_npy(path: str | Path, array: NDArray[Any]) -> Path:
    """Write ``array`` in .npy format to ``path`` atomically."""
    return write_bytes(path, npy_bytes(array))
