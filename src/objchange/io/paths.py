"""File names from ids and names that come from input (pair ids, background ids, path parts),
and the check of an output path before any work.

An id never becomes a path as it is (``../../x`` or ``/abs/x`` would write outside the output
folder): :func:`safe_names` maps each id of a set to one safe, distinct file-name component.
:func:`check_output_folder` and :func:`check_output_file` refuse an output that cannot be
written before any work is done.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

from objchange.core.errors import InputError
from objchange.core.locations import is_url
from objchange.io.atomic import entry_kind

#: Hex digits of the hash suffix (40 bits).
HASH_CHARS = 10
#: Longest id kept as it is; longer ids are shortened and hashed.
MAX_PLAIN = 120

_PLAIN = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
_SUFFIX = re.compile(rf".*-[0-9a-f]{{{HASH_CHARS}}}")
_OTHER = re.compile(r"[^A-Za-z0-9._-]")


def _is_plain(text: str) -> bool:
    return (len(text) <= MAX_PLAIN and _PLAIN.fullmatch(text) is not None
            and _SUFFIX.fullmatch(text) is None)


def _hashed(text: str) -> str:
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:HASH_CHARS]
    stem = _OTHER.sub("_", text)[:MAX_PLAIN - HASH_CHARS - 1].lstrip(".")
    return f"{stem}-{digest}" if stem else digest


def safe_names(texts: Iterable[str]) -> dict[str, str]:
    """{text: file-name component} for a set of ids; the same id in the same set always gets
    the same name, and distinct ids distinct names.

    A *plain* id (letters, digits, ``.``, ``_``, ``-``; not starting with ``.``; at most
    :data:`MAX_PLAIN` characters; not ending in ``-`` + :data:`HASH_CHARS` hex digits) is kept
    as it is. Any other id, and a plain one equal to another id of the set ignoring case
    (``Pair1`` and ``pair1``), has its other characters replaced by ``_``, is shortened, and gets
    ``-`` and a short hash of the whole id appended (``a/b`` -> ``a_b-<hash>``). No name is
    empty, ``.``, ``..``, absolute or holds a separator.
    """
    unique = list(dict.fromkeys(texts))
    for t in unique:
        if not isinstance(t, str):
            raise TypeError(f"id: expected a string, got {type(t).__name__}")
    folded = Counter(t.casefold() for t in unique if _is_plain(t))
    return {t: t if _is_plain(t) and folded[t.casefold()] == 1 else _hashed(t) for t in unique}


def safe_name(text: str) -> str:
    """The file-name component of one id on its own (:func:`safe_names` of ``[text]``)."""
    return safe_names([text])[text]


def _existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (something always does: the root)."""
    p = path.absolute()
    while not p.exists() and not p.is_symlink():
        p = p.parent
    return p


def check_output_folder(path: str | Path, *, name: str = "out",
                        files: Iterable[str] = ()) -> Path:
    """``path`` as a Path when it is, or can become, a folder this process can write ``files``
    (file names) into; otherwise a ValueError naming ``name`` (checked before any work, nothing
    is created). A URL, the root folder, a dangling symbolic link and an entry of one of
    ``files`` that is not a regular file (a folder, a symbolic link, a FIFO: nothing objchange
    wrote, so nothing it replaces) are refused."""
    if is_url(str(path)):
        raise InputError(name, f"expected a local folder, got the URL {str(path)!r}")
    p = Path(path)
    if p.is_symlink() and not p.exists():
        raise InputError(name, f"{p} is a symbolic link to {os.readlink(p)}, which does not "
                         f"exist")
    if p.exists() and not p.is_dir():
        raise InputError(name, f"expected a folder, got the file {p}")
    if p.resolve() == Path(p.resolve().anchor):
        raise InputError(name, f"expected a folder for the outputs, got the root folder {p}")
    anchor = _existing_ancestor(p)
    if not anchor.is_dir():
        raise InputError(name, f"cannot create the folder {p}: {anchor} is a file")
    if not os.access(anchor, os.W_OK | os.X_OK | (os.R_OK if anchor == p.absolute() else 0)):
        raise InputError(name, f"cannot write into {anchor} (permission denied or a read-only "
                         f"file system)")
    for file in files:
        entry = p / file
        kind = entry_kind(entry.lstat().st_mode) if os.path.lexists(entry) else None
        if kind is not None:
            raise InputError(name, f"{entry} is {kind}, not a file objchange wrote; move it "
                             f"away or choose another {name}")
    return p


def check_output_file(path: str | Path, *, name: str = "out") -> Path:
    """``path`` as a Path when this process can write the file (its folder may not exist yet);
    otherwise a ValueError naming ``name``."""
    p = Path(path)
    if p.is_dir():
        raise InputError(name, f"expected a file name, got the folder {p}")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(name, f"cannot write {p} (permission denied or a read-only file "
                         f"system)")
    check_output_folder(p.parent, name=name)
    return p
