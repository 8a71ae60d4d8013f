"""The reference map: each indexed reference image's path, position and global descriptor, in two
tables of the reference store beside its component entries.

``refmap_images`` has one row per image content key (:attr:`PreparedImage.key`): the path as given
to ``index``, the resolved file (to read the image again), the optional position and heading.
``refmap_descriptors`` holds the (D,) float32 descriptor of each image per descriptor fingerprint
(:func:`objchange.drive.descriptor.descriptor_fingerprint`), so other models never serve stale
descriptors. The tables are the store's (:mod:`objchange.io.schema`). All positions of one store
are of one coordinate kind.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import NDArray

from objchange.core.errors import InputError, StoreError
from objchange.drive.positions import COLUMNS, CoordinateKind, Position
from objchange.io.store import ReferenceStore


@dataclass(frozen=True, eq=False)
class References:
    """The reference images that have a descriptor of one fingerprint, in index order.

    Attributes:
        keys: (N,) image content keys.
        paths: (N,) paths as given to ``index``.
        files: (N,) resolved image files.
        kind: the coordinate kind of the positions, None when no image has one.
        coords: (N, 2) float64 positions (x, y metres or lat, lon degrees); NaN where none.
        headings: (N,) float64 degrees; NaN where none.
        descriptors: (N, D) float32 unit descriptors.
    """

    keys: tuple[str, ...]
    paths: tuple[str, ...]
    files: tuple[Path, ...]
    kind: CoordinateKind | None
    coords: NDArray[np.float64]
    headings: NDArray[np.float64]
    descriptors: NDArray[np.float32]

    def __len__(self) -> int:
        return len(self.keys)

    @property
    def has_position(self) -> NDArray[np.bool_]:
        """(N,) whether each image has a position."""
        return np.asarray(np.isfinite(self.coords[:, 0]))


class ReferenceMap:
    """The reference-map tables of an open :class:`ReferenceStore`."""

    def __init__(self, store: ReferenceStore) -> None:
        self.store = store

    def __len__(self) -> int:
        """How many reference images the map holds (with or without a position)."""
        (n,) = self.store.execute("SELECT COUNT(*) FROM refmap_images").fetchone()
        return int(n)

    def positions_kind(self) -> CoordinateKind | None:
        """The coordinate kind of the stored positions, None when there is none."""
        row = self.store.execute(
            "SELECT kind FROM refmap_images WHERE kind IS NOT NULL LIMIT 1").fetchone()
        return None if row is None else cast(CoordinateKind, row[0])

    def check_kind(self, kind: CoordinateKind, *, name: str = "positions") -> None:
        """InputError naming ``name`` unless positions of ``kind`` can join the store's."""
        stored = self.positions_kind()
        if stored is not None and stored != kind:
            raise InputError(name, f"expected {','.join(COLUMNS[stored])} positions like those "
                             f"in {self.store.path}, got {','.join(COLUMNS[kind])}")

    def add(self, key: str, *, path: str, file: Path, descriptor_fp: str,
            descriptor: NDArray[np.float32], position: Position | None = None) -> None:
        """Add or update one image in one transaction: its path, file and descriptor, and its
        position when given (an image indexed again without one keeps its stored position)."""
        if self.store.read_only:
            raise StoreError(f"expected a store that can be written, got the read-only "
                             f"{self.store.path}")
        if position is not None:
            self.check_kind(position.kind)
        vector = np.ascontiguousarray(descriptor, dtype="<f4").ravel()
        with self.store.transaction() as db:
            db.execute(
                "INSERT INTO refmap_images (image, path, file, created) VALUES (?, ?, ?, ?) "
                "ON CONFLICT (image) DO UPDATE SET path = excluded.path, file = excluded.file",
                (key, path, str(file), time.time()))
            if position is not None:
                db.execute("UPDATE refmap_images SET kind = ?, c1 = ?, c2 = ?, heading = ? "
                           "WHERE image = ?", (position.kind, *position.coords,
                                                position.heading, key))
            db.execute("INSERT OR REPLACE INTO refmap_descriptors (image, fingerprint, "
                       "descriptor) VALUES (?, ?, ?)", (key, descriptor_fp, vector.tobytes()))

    def has_descriptor(self, key: str, descriptor_fp: str) -> bool:
        """Whether image ``key`` has a descriptor of ``descriptor_fp``."""
        return self.store.execute(
            "SELECT 1 FROM refmap_descriptors WHERE image = ? AND fingerprint = ?",
            (key, descriptor_fp)).fetchone() is not None

    def load(self, descriptor_fp: str) -> References:
        """Every image with a descriptor of ``descriptor_fp``, in index order."""
        rows = self.store.execute(
            "SELECT i.image, i.path, i.file, i.kind, i.c1, i.c2, i.heading, d.descriptor "
            "FROM refmap_images i JOIN refmap_descriptors d ON d.image = i.image "
            "WHERE d.fingerprint = ? ORDER BY i.created, i.rowid", (descriptor_fp,)).fetchall()
        vectors = [np.frombuffer(r[7], dtype="<f4") for r in rows]
        sizes = {v.size for v in vectors}
        if len(sizes) > 1 or 0 in sizes:
            raise StoreError(f"{self.store.path} holds reference descriptors of sizes "
                             f"{sorted(sizes)}; expected one non-zero size (a damaged store)")
        kinds = {r[3] for r in rows if r[3] is not None}
        nan = math.nan
        return References(
            keys=tuple(r[0] for r in rows), paths=tuple(r[1] for r in rows),
            files=tuple(Path(r[2]) for r in rows),
            kind=cast(CoordinateKind, kinds.pop()) if kinds else None,
            coords=np.array([(nan, nan) if r[3] is None else (r[4], r[5]) for r in rows],
                            dtype=np.float64).reshape(-1, 2),
            headings=np.array([nan if r[6] is None else r[6] for r in rows], dtype=np.float64),
            descriptors=(np.stack(vectors).astype(np.float32) if vectors
                         else np.zeros((0, 0), np.float32)),
        )
