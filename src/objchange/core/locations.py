"""Where an input lives: a local path or an fsspec URL; tell them apart, resolve, stat, open.

A *location* is a local file as a :class:`~pathlib.Path`, or a URL string ``protocol://...``
(``file://``, ``memory://``, ``s3://``, ``gs://``, ... : whatever fsspec and its installed
back-ends know), so that workers on other machines can read the same inputs. fsspec is imported
only when a URL is given: plain local runs never import it. Errors are FileNotFoundError (no such
file or object) or ValueError (a folder, an unknown or unavailable protocol) naming the argument.
"""

from __future__ import annotations

import os
import posixpath
import re
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

#: A local file (Path) or a URL (str, ``protocol://...``).
Location = Path | str

# A protocol of two characters or more: "C:\\x" (a Windows drive) is no URL.
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]+://")


def is_url(value: object) -> bool:
    """True for a string ``protocol://...``."""
    return isinstance(value, str) and _URL.match(value) is not None


def location(value: str | Path) -> Location:
    """``value`` as a location: a URL stays a string, anything else becomes a Path."""
    return value if isinstance(value, str) and is_url(value) else Path(value)


def resolve(base: Location, value: str) -> Location:
    """``value`` (a manifest entry) as a location: a URL as given, an absolute path as a
    resolved local Path, a relative one against the folder ``base`` (a local folder, or a URL
    whose path is a folder: ``s3://b/set`` + ``img/a.png`` = ``s3://b/set/img/a.png``)."""
    if is_url(value):
        return value
    if Path(value).is_absolute() or not is_url(base):
        return (Path(base) / value).resolve()
    protocol, rest = str(base).split("://", 1)
    return f"{protocol}://{posixpath.normpath(posixpath.join(rest, value))}"


def local_path(value: str | Path, *, name: str, why: str) -> Path:
    """``value`` as a local Path; a URL is a ValueError naming ``name`` and saying ``why`` it must
    be local."""
    if is_url(value):
        raise ValueError(f"{name}: expected a local path ({why}), got the URL {value!r}")
    return Path(value)


def parent(loc: Location) -> Location:
    """The folder of ``loc`` (a resolved Path, or the URL up to its last ``/``)."""
    if is_url(loc):
        protocol, rest = str(loc).split("://", 1)
        return f"{protocol}://{posixpath.dirname(rest.rstrip('/'))}"
    return Path(loc).resolve().parent


def filesystem(url: str, *, name: str) -> tuple[Any, str]:
    """(fsspec file system, path inside it) of ``url``; ValueError naming ``name`` when the
    protocol is unknown or its back-end is not installed."""
    try:
        from fsspec.core import url_to_fs
    except ImportError as exc:
        raise ValueError(f"{name}: reading {url!r} needs the 'fsspec' package (objchange's "
                         "extra 'dask')") from exc
    try:
        fs, path = url_to_fs(url)
    except (ValueError, ImportError) as exc:
        raise ValueError(f"{name}: cannot open {url!r}: unknown or unavailable protocol "
                         f"({exc})") from exc
    return fs, str(path)


def is_file(loc: Location, *, name: str) -> bool:
    """Whether ``loc`` is an existing file (object)."""
    if is_url(loc):
        fs, path = filesystem(str(loc), name=name)
        return bool(fs.isfile(path))
    return Path(loc).is_file()


#: What a local path that is not a regular file is, by its ``stat.S_IFMT`` kind.
_KINDS = {stat.S_IFDIR: "a folder", stat.S_IFIFO: "a FIFO (named pipe)",
          stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
          stat.S_IFSOCK: "a socket"}


def check_file(loc: Location, *, name: str, what: str = "file") -> Location:
    """``loc`` when it is a regular file; ValueError for a folder or a special file (a FIFO, a
    device, a socket: never opened, as reading it could block or never end),
    FileNotFoundError otherwise (both naming ``name``)."""
    article = "an" if what[:1] in ("a", "e", "i", "o", "u") else "a"
    if is_url(loc):
        fs, path = filesystem(str(loc), name=name)
        if fs.isfile(path):
            return loc
        if fs.isdir(path):
            raise ValueError(f"{name}: {loc} is a folder, expected {article} {what}")
        raise FileNotFoundError(f"{name}: no such {what}: {loc}")
    loc = Path(loc)
    try:
        mode = os.stat(loc).st_mode
    except (FileNotFoundError, NotADirectoryError):
        raise FileNotFoundError(f"{name}: no such {what}: {loc}") from None
    except OSError as exc:
        raise ValueError(f"{name}: cannot read {loc} ({exc.strerror})") from exc
    if stat.S_ISREG(mode):
        return loc
    kind = _KINDS.get(stat.S_IFMT(mode), "not a regular file")
    raise ValueError(f"{name}: {loc} is {kind}, expected {article} {what}")


@contextmanager
def open_file(loc: Location, *, name: str, what: str = "file") -> Iterator[IO[bytes]]:
    """``loc`` opened for binary reading (a URL read through fsspec: object stores fetch what
    is read, in blocks), after :func:`check_file`."""
    loc = check_file(loc, name=name, what=what)
    if is_url(loc):
        fs, path = filesystem(str(loc), name=name)
        with fs.open(path, "rb") as f:
            yield f
    else:
        with open(loc, "rb") as f:
            yield f


def read_bytes(loc: Location, *, name: str, what: str = "file") -> bytes:
    """The whole content of ``loc`` (see :func:`open_file`)."""
    with open_file(loc, name=name, what=what) as f:
        return f.read()
