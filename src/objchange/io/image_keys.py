"""Image files' content keys, remembered by file stamp in a table of the reference store.

An image's components are keyed by the hash of its decoded pixels
(:attr:`objchange.core.prepare.PreparedImage.key`), so knowing the key of a file used to mean
decoding it. ``image_keys`` remembers each file's key and size under its stamp: the resolved
path, size, modification and change times (ns) and inode, with the working size and the
decoder (this module's :data:`KEY_VERSION` and Pillow's version). Any change to the file
changes its stamp and the key is found by decoding again; an image decoded later for its
pixels is checked against the remembered key. A read-only store only recalls.
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

from objchange.core.locations import is_url
from objchange.io.atomic import NoSpaceError
from objchange.io.store import ReferenceStore

#: Bump when reading images changes the pixels (and so the key) a file decodes to.
KEY_VERSION = 1

def _decoder() -> str:
    import PIL

    return f"{KEY_VERSION}/pillow-{PIL.__version__}"


def file_stamp(path: Path) -> tuple[str, str]:
    """(resolved path, stamp: size, modification and change times, inode) of a file now."""
    resolved = path.resolve()
    st = os.stat(resolved)
    return str(resolved), f"{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}:{st.st_ino}"


class ImageKeys:
    """The ``image_keys`` table of an open store (a :class:`objchange.core.prepare.KeyMemo`).
    It only saves decoding: a write that fails (a locked or full store) is skipped."""

    def __init__(self, store: ReferenceStore) -> None:
        self.store = store

    def recall(self, path: Path | str, long_side: int) -> tuple[str, tuple[int, int]] | None:
        """(key, (width, height)) remembered for the file as it is now, else None (always for
        a URL: only local files have a stamp here)."""
        if is_url(path):
            return None
        resolved, stamp = file_stamp(Path(path))
        row = self.store.execute(
            "SELECT image, width, height FROM image_keys WHERE path = ? AND long_side = ? "
            "AND decoder = ? AND stamp = ?", (resolved, long_side, _decoder(), stamp)
        ).fetchone()
        return None if row is None else (str(row[0]), (int(row[1]), int(row[2])))

    def remember(self, path: Path | str, long_side: int, key: str, size: tuple[int, int]
                 ) -> None:
        """Remember the file's key and size, replacing what an earlier stamp of it had (a
        read-only store and a URL remember nothing)."""
        if self.store.read_only or is_url(path):
            return
        resolved, stamp = file_stamp(Path(path))
        try:
            self.store.execute(
                "INSERT OR REPLACE INTO image_keys VALUES (?, ?, ?, ?, ?, ?, ?)",
                (resolved, long_side, _decoder(), stamp, key, int(size[0]), int(size[1])))
        except (sqlite3.OperationalError, NoSpaceError):
            return
