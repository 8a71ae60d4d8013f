"""objchange.io.image_keys: a file's content key recalled from the store without decoding, and
decoded (and checked) only when its pixels are asked for; a changed file is decoded again."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from objchange.core import prepare
from objchange.core.prepare import prepare_image
from objchange.io.image_keys import ImageKeys
from objchange.io.store import ReferenceStore

PHOTO = "data/PennFudanPed/PNGImages/FudanPed00001.png"


@pytest.fixture
def loads(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The file of every image decode by prepare_image in this test (a spy that calls
    through to read_image)."""
    seen: list[str] = []
    original = prepare.read_image

    def counting_read(image: Any, **kwargs: Any) -> Any:
        seen.append(Path(image).suffix)
        return original(image, **kwargs)

    monkeypatch.setattr(prepare, "read_image", counting_read)
    return seen


def test_recalled_key_needs_no_decoding_until_pixels_are_asked_for(
        shared_dir: Path, tmp_path: Path, loads: list[str]) -> None:
    photo = shutil.copy(shared_dir / PHOTO, tmp_path / "photo.png")
    plain = prepare_image(photo, long_side=512)  # the oracle: no memo
    with ReferenceStore(tmp_path / "store.sqlite") as store:
        keys = ImageKeys(store)
        first = prepare_image(photo, long_side=512, keys=keys)
        assert first.key == plain.key
        loads.clear()
        again = prepare_image(photo, long_side=512, keys=keys)
        assert loads == []
        assert (again.key, again.size, again.working_size) == (
            plain.key, plain.size, plain.working_size)
        np.testing.assert_array_equal(again.working, plain.working)
        np.testing.assert_array_equal(again.rgb, plain.rgb)
        assert loads == [".png"]  # decoded once, when its pixels were first asked for
        # another working size is another entry
        other = prepare_image(photo, long_side=256, keys=keys)
        assert other.working_size != again.working_size
        assert other.key == prepare_image(photo, long_side=256).key


def test_changed_file_is_decoded_again(shared_dir: Path, tmp_path: Path,
                                       loads: list[str]) -> None:
    photo = tmp_path / "photo.png"
    shutil.copy(shared_dir / PHOTO, photo)
    with ReferenceStore(tmp_path / "store.sqlite") as store:
        keys = ImageKeys(store)
        before = prepare_image(photo, keys=keys)
        rgb = np.asarray(Image.open(photo).convert("RGB")).copy()
        rgb[:40, :40] = 0
        Image.fromarray(rgb).save(photo)
        loads.clear()
        after = prepare_image(photo, keys=keys)
        assert loads  # decoded: the stamp changed
        assert after.key != before.key
        assert after.key == prepare_image(photo).key
        assert prepare_image(photo, keys=keys).key == after.key  # remembered anew
