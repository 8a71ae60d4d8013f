"""An output folder given as a URL (``s3://``, ``gs://``, ``memory://``, ``file://``...): the
run writes a local mirror of it, which is brought up to date from the URL before the run and
uploaded after it.

The local mirror is ``$XDG_CACHE_HOME/objchange/out/<hash of the URL>`` (``~/.cache/...``).
What the URL holds is the truth when a run starts: :meth:`OutputMirror.pull` downloads every
file that is missing locally or that changed on the URL since this mirror last saw it (another
machine's run), and drops local copies of files that were removed there. Files that only the
mirror has (an interrupted run's results) are kept, so a run resumes. :meth:`OutputMirror.push`
uploads every file the run wrote or changed, each object whole, in the order that keeps a
reader's view consistent (as the local writer's): pair files and the store first, then the
grids (a grid present means its pair's files are), then the top-level files (metrics, report).
The sync record ``.objchange-sync.json`` in the mirror remembers, per file, the URL's version
(fsspec's ``ukey``) and the local size and modification time it was synced at.
"""

from __future__ import annotations

import hashlib
import json
import os
import posixpath
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from objchange.core.locations import filesystem
from objchange.core.user_dirs import cache_home
from objchange.io.atomic import write_json

SYNC_RECORD = ".objchange-sync.json"
#: Files of a running SQLite store or of a write in progress, never synced.
_TRANSIENT = ("-wal", "-shm", "-journal", ".tmp")


def mirror_folder(url: str, environ: Mapping[str, str] | None = None) -> Path:
    """The local mirror of output URL ``url``."""
    digest = hashlib.sha256(url.rstrip("/").encode()).hexdigest()[:16]
    return cache_home(environ) / "objchange" / "out" / digest


def _stat(path: Path) -> list[int]:
    st = path.stat()
    return [st.st_size, st.st_mtime_ns]


def _order(rel: str) -> int:
    """Upload rank: pair files and the store, then grids, then top-level files."""
    if rel.startswith("predictions/"):
        return 1
    return 2 if "/" not in rel and not rel.startswith("store.sqlite") else 0


class OutputMirror:
    """The local mirror of the output folder at ``url`` (see the module docstring); ``name``
    is the argument that gave it, for errors."""

    def __init__(self, url: str, *, name: str, environ: Mapping[str, str] | None = None) -> None:
        self.url = url.rstrip("/")
        self.name = name
        self.fs, self.root = filesystem(self.url, name=name)
        self.root = self.root.rstrip("/")
        self.local = mirror_folder(self.url, environ)
        self._record: dict[str, list[Any]] = {}

    def _remote(self) -> dict[str, str]:
        """{relative path: ukey} of every file under the URL."""
        if not self.fs.exists(self.root):
            return {}
        if self.fs.isfile(self.root):
            raise ValueError(f"{self.name}: {self.url} is a file, expected an output folder")
        prefix = self.root + "/"
        out = {}
        for path in self.fs.find(self.root):
            path = str(path)
            rel = path[len(prefix):] if path.startswith(prefix) else posixpath.relpath(
                path, self.root)
            if not rel.endswith(_TRANSIENT):
                out[rel] = str(self.fs.ukey(path))
        return out

    def _local_files(self) -> dict[str, Path]:
        if not self.local.is_dir():
            return {}
        return {p.relative_to(self.local).as_posix(): p for p in self.local.rglob("*")
                if p.is_file() and p.name != SYNC_RECORD and not p.name.endswith(_TRANSIENT)}

    def pull(self) -> Path:
        """Bring the mirror up to date from the URL; returns the local folder. A failing
        transfer is a ValueError naming the argument."""
        try:
            return self._pull()
        except OSError as exc:
            raise ValueError(f"{self.name}: cannot read {self.url} ({exc})") from exc

    def push(self) -> int:
        """Upload every file the mirror wrote or changed since :meth:`pull`; returns how
        many. A failing transfer is a ValueError naming the argument (what was uploaded
        stays; the next run uploads the rest)."""
        try:
            return self._push()
        except OSError as exc:
            raise ValueError(f"{self.name}: cannot upload to {self.url} ({exc}); the results "
                             f"are in {self.local}") from exc

    def _pull(self) -> Path:
        self.local.mkdir(parents=True, exist_ok=True)
        record_path = self.local / SYNC_RECORD
        try:
            self._record = json.loads(record_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            self._record = {}
        remote = self._remote()
        local = self._local_files()
        for rel, path in local.items():
            if rel not in remote and rel in self._record:  # removed on the URL since synced
                path.unlink()
                del self._record[rel]
        for rel, ukey in remote.items():
            known = self._record.get(rel)
            path = self.local / rel
            if known and known[0] == ukey and path.is_file() and _stat(path) == known[1:]:
                continue
            path.parent.mkdir(parents=True, exist_ok=True)
            partial = path.with_name(path.name + ".tmp")
            self.fs.get_file(f"{self.root}/{rel}", str(partial))
            os.replace(partial, path)
            self._record[rel] = [ukey, *_stat(path)]
        write_json(record_path, self._record)
        return self.local

    def _push(self) -> int:
        changed = [(rel, path) for rel, path in self._local_files().items()
                   if self._record.get(rel, [None])[1:] != _stat(path)]
        changed.sort(key=lambda item: (_order(item[0]), item[0]))
        for rel, path in changed:
            target = f"{self.root}/{rel}"
            self.fs.makedirs(posixpath.dirname(target), exist_ok=True)
            self.fs.put_file(str(path), target)
            self._record[rel] = [str(self.fs.ukey(target)), *_stat(path)]
        write_json(self.local / SYNC_RECORD, self._record)
        return len(changed)
