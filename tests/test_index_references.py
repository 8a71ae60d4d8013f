"""index_references (what ``objchange index`` runs) and Drive.add_reference index an image alike:
the same store entries, reference-map rows and descriptors, whichever adds it and in whatever
batches; its summary and progress reports count what it did; bad arguments fail before any
model loads."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from faults import read_only
from objchange.components.config import ComponentConfig
from objchange.core.errors import InputError
from objchange.drive import Drive, Position
from objchange.drive.indexing import IndexSummary, index_references
from objchange.io.store import ReferenceStore

CONFIG = ComponentConfig(long_side=256)


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three distinct synthetic photos (smooth gradients with a few bright blocks)."""
    folder = tmp_path_factory.mktemp("images")
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:240, 0:320]
    paths = []
    for k in range(3):
        rgb = np.stack([(x + 40 * k) % 256, (y * 2 + 30 * k) % 256, (x + y) // 3 % 256],
                       axis=-1).astype(np.uint8)
        for _ in range(4):
            r, c = rng.integers(0, 200), rng.integers(0, 280)
            rgb[r:r + 40, c:c + 40] = rng.integers(0, 256, 3, dtype=np.uint8)
        path = folder / f"im{k}.png"
        Image.fromarray(rgb).save(path)
        paths.append(path)
    return paths


def rows(path: Path) -> dict[str, list[tuple[object, ...]]]:
    """The store's rows that indexing writes, without their creation times."""
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        return {
            "entries": sorted(db.execute("SELECT image, fingerprint, payload FROM entries")),
            "image_keys": sorted(db.execute("SELECT * FROM image_keys")),
            "refmap_images": sorted(db.execute(
                "SELECT image, path, file, kind, c1, c2, heading FROM refmap_images")),
            "refmap_descriptors": sorted(db.execute("SELECT * FROM refmap_descriptors")),
        }


@pytest.mark.models
def test_drive_add_reference_indexes_as_index_references_does(tmp_path: Path,
                                                              images: list[Path]) -> None:
    positions = [Position.xy(0, 0, 90), Position.xy(5, 0, 90), Position.xy(10, 0)]
    seen: list[tuple[int, int]] = []
    with ReferenceStore(tmp_path / "a.sqlite") as store:
        summary = index_references(store, [*images, images[0]], methods=["sift"],
                                   config=CONFIG, positions=[*positions, positions[0]],
                                   batch_size=2, progress=lambda d, n: seen.append((d, n)))
    # sift and lcf of three images; the image given twice enters the map once.
    assert summary == IndexSummary(images=4, added=6, entries=6, mapped=3, reference_map=3)
    assert seen == [(0, 4), (2, 4), (4, 4)]

    with ReferenceStore(tmp_path / "b.sqlite") as store:
        assert index_references(store, images[:1], methods=["sift"], config=CONFIG,
                                positions=positions[:1]).mapped == 1
        drive = Drive(store, method="sift", config=CONFIG)
        assert drive.add_reference(images[1], positions[1]) is True
        assert drive.add_reference(str(images[2]), positions[2]) is True
        assert drive.add_reference(images[2], positions[2]) is False
        assert drive.references.paths == tuple(map(str, images))
    assert rows(tmp_path / "b.sqlite") == rows(tmp_path / "a.sqlite")


def test_bad_arguments_fail_before_any_work(tmp_path: Path, images: list[Path]) -> None:
    path = tmp_path / "s.sqlite"
    with ReferenceStore(path) as store:
        with pytest.raises(InputError, match="batch_size: expected 1 or more, got 0"):
            index_references(store, images, batch_size=0)
        with pytest.raises(InputError, match="positions: expected one per image"):
            index_references(store, images, positions=[Position.xy(0, 0)])
        with pytest.raises(FileNotFoundError, match="references"):
            index_references(store, [tmp_path / "missing.png"])
        assert len(store) == 0
    with (read_only(path), ReferenceStore(path) as store,
          pytest.raises(ValueError, match="store: expected a store that can be written")):
        index_references(store, images)
