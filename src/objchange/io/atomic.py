"""Atomic output: every file appears whole or not at all (write to a temporary sibling, rename),
and a folder of files appears as a set (:func:`write_folder`).

Temporary files and folders are named ``.<name>.<random>.tmp`` beside their target; what a
killed process leaves of them is removed by :func:`remove_leftovers` (and by the next
:func:`write_folder` of the same folder).
"""

from __future__ import annotations

import ctypes
import errno
import io
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: errno values that mean the device (or the user's quota) is full.
NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


class NoSpaceError(OSError):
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


def _write_synced(path: Path, data: bytes) -> None:
    """Create ``path`` with ``data``, flushed to disk, with the usual permissions (0666 less the
    umask)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666 & ~_umask())
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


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


def _is_leftover(name: str) -> bool:
    return name.startswith(".") and name.endswith(".tmp")


def remove_leftovers(folder: str | Path) -> int:
    """Remove the temporary files and folders (``.*.tmp``) that killed writers left anywhere
    under ``folder``; returns how many. Only one writer may use ``folder`` at a time."""
    root = Path(folder)
    if not root.is_dir():
        return 0
    removed = 0
    for dirpath, dirnames, filenames in os.walk(root):
        for name in [d for d in dirnames if _is_leftover(d)]:
            shutil.rmtree(Path(dirpath) / name, ignore_errors=True)
            dirnames.remove(name)
            removed += 1
        for name in filenames:
            if _is_leftover(name):
                (Path(dirpath) / name).unlink(missing_ok=True)
                removed += 1
    return removed


def _old_copy(target: Path) -> Path:
    """Where :func:`write_folder` keeps the old folder while it swaps without RENAME_EXCHANGE."""
    return target.parent / f".{target.name}.old.tmp"


def _recover(target: Path) -> None:
    """Undo what an interrupted :func:`write_folder` of ``target`` left: put the old folder back
    when the new one never arrived, then remove the temporary siblings and files."""
    old = _old_copy(target)
    if old.is_dir() and not target.exists():
        os.rename(old, target)
    for sibling in target.parent.glob(f".{target.name}.*.tmp"):
        if sibling.is_dir() and not sibling.is_symlink():
            shutil.rmtree(sibling, ignore_errors=True)
    if target.is_dir():
        for stray in target.iterdir():
            if _is_leftover(stray.name) and stray.is_file():
                stray.unlink(missing_ok=True)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where the system
    or file system cannot."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(code, f"cannot swap {a} and {b}: {os.strerror(code)}")


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def write_folder(folder: str | Path, files: Mapping[str, bytes]) -> dict[str, Path]:
    """Write ``files`` ({file name: bytes}) into ``folder`` as one set: a reader sees the old
    folder or the new one, never a mix; returns {file name: path}.

    The files go into a temporary sibling folder that then takes the place of ``folder``
    (atomically where ``renameat2(RENAME_EXCHANGE)`` exists; else by two renames, undone on the
    next call if interrupted in between). Other entries of an existing ``folder`` are kept
    (hard-linked into the new one). Leftovers of an interrupted earlier call are removed first.
    """
    target = Path(folder)
    for name in files:
        if Path(name).name != name or _is_leftover(name) or name in ("", ".", ".."):
            raise ValueError(f"files: expected plain file names, got {name!r}")
    target.parent.mkdir(parents=True, exist_ok=True)
    _recover(target)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        for name, data in files.items():
            _write_synced(tmp / name, data)
        if target.is_dir():
            for entry in target.iterdir():
                if entry.name in files or _is_leftover(entry.name):
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.copytree(entry, tmp / entry.name, symlinks=True,
                                    copy_function=_link_or_copy)
                elif entry.is_symlink():
                    os.symlink(os.readlink(entry), tmp / entry.name)
                else:
                    _link_or_copy(str(entry), str(tmp / entry.name))
            if not _exchange(tmp, target):
                os.rename(target, _old_copy(target))
                os.rename(tmp, target)
                tmp = _old_copy(target)
        else:
            os.rename(tmp, target)
        shutil.rmtree(tmp, ignore_errors=True)
    except BaseException as exc:
        if tmp != _old_copy(target):
            shutil.rmtree(tmp, ignore_errors=True)
        if not target.exists() and _old_copy(target).is_dir():
            os.rename(_old_copy(target), target)
        error = _no_space(target, exc)
        if error is exc:
            raise
        raise error from exc
    return {name: target / name for name in files}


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
    ranked cell, a box, a metrics row) is one line, written by the C encoder (``indent=2`` put
    every number of a 1024 x 768 result.json on its own line, with the pure-Python encoder:
    6.5 ms against 3)."""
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
