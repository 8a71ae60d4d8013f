"""Inputs as local paths or fsspec URLs (objchange.core.locations): resolving manifest entries,
reading images, masks and manifests through ``memory://`` exactly as from local files (EXIF
orientation, reduced JPEG decoding), clear errors, and no fsspec import for local inputs."""

from __future__ import annotations

import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.core.image import image_size, read_image, read_mask
from objchange.core.locations import is_url, location, parent, resolve
from objchange.core.prepare import prepare_image
from objchange.io.manifest import load_manifest, pair_record, write_manifest
from test_image import PENN, save_jpeg

fsspec = pytest.importorskip("fsspec")


def to_memory(path: Path) -> str:
    url = f"memory://objchange-{uuid.uuid4().hex}/{path.name}"
    with fsspec.open(url, "wb") as f:
        f.write(path.read_bytes())
    return url


def test_urls_and_paths_are_told_apart_and_resolved(tmp_path: Path) -> None:
    assert is_url("s3://bucket/a.png") and is_url("file:///tmp/a.png")
    assert not is_url("C:\\data\\a.png") and not is_url("a/b.png") and not is_url(Path("x"))
    assert location("memory://x/a.png") == "memory://x/a.png"
    assert location("a.png") == Path("a.png")
    assert resolve("s3://b/set", "img/../ref/a.png") == "s3://b/set/ref/a.png"
    assert resolve("s3://b/set", "gs://other/q.png") == "gs://other/q.png"
    assert resolve("s3://b/set", "/data/a.png") == Path("/data/a.png")
    assert resolve(tmp_path, "img/a.png") == (tmp_path / "img/a.png").resolve()
    assert parent("s3://b/set/manifest.json") == "s3://b/set"
    assert parent(tmp_path / "manifest.json") == tmp_path.resolve()


def test_images_and_masks_read_from_a_url_equal_the_local_file(shared_dir: Path,
                                                               tmp_path: Path) -> None:
    upright = read_image(shared_dir / PENN)
    # a phone photo: stored turned, EXIF orientation 6; large enough for a reduced decode
    photo = save_jpeg(tmp_path / "phone.jpg",
                      np.ascontiguousarray(np.rot90(np.tile(upright, (2, 2, 1)), 1)), 6)
    url = to_memory(photo)
    assert image_size(url) == image_size(photo)
    np.testing.assert_array_equal(read_image(url), read_image(photo))
    small = (upright.shape[1] // 2, upright.shape[0] // 2)
    reduced = read_image(url, at_least=small)
    assert reduced.shape[0] < 2 * upright.shape[0]  # decoded at a reduced scale
    np.testing.assert_array_equal(reduced, read_image(photo, at_least=small))
    a, b = prepare_image(url), prepare_image(photo)
    assert a.key == b.key and a.size == b.size
    mask = tmp_path / "mask.png"
    Image.fromarray((upright[:, :, 0] > 128).astype(np.uint8) * 255).save(mask)
    np.testing.assert_array_equal(read_mask(to_memory(mask)), read_mask(mask))


def test_url_errors_name_the_argument() -> None:
    with pytest.raises(FileNotFoundError, match=r"^query: no such image file: memory://"):
        read_image(f"memory://objchange-{uuid.uuid4().hex}/none.png", name="query")
    with pytest.raises(ValueError, match=r"^query: cannot open 'nosuch://a.png': unknown"):
        image_size("nosuch://a.png", name="query")
    text = f"memory://objchange-{uuid.uuid4().hex}/text.png"
    with fsspec.open(text, "wb") as f:
        f.write(b"not an image")
    with pytest.raises(ValueError, match=r"^query: cannot read memory://\S+ as an image"):
        read_image(text, name="query")


def test_local_inputs_do_not_import_fsspec(shared_dir: Path, tmp_path: Path) -> None:
    image = shared_dir / PENN
    write_manifest(tmp_path / "m.json", [pair_record("p", image, image, [], base=tmp_path)])
    assert len(load_manifest(tmp_path / "m.json")) == 1
    code = ("import sys; from objchange.io.manifest import load_manifest; "
            f"m = load_manifest({str(tmp_path / 'm.json')!r}); "
            "from objchange.core.prepare import prepare_image; "
            "prepare_image(m.pairs[0].query); assert 'fsspec' not in sys.modules, 'imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
