"""objchange.components.thumbnail: the pair pictures' image, shrunk once and stored."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from objchange.components.base import ComponentSet
from objchange.components.thumbnail import THUMBNAIL_WIDTH, shrink
from objchange.core.prepare import prepare_image
from objchange.core.resize import resize_rgb


def test_thumbnail_is_the_shrunk_decoded_image_and_round_trips(shared_dir: Path) -> None:
    image = prepare_image(shared_dir / "data/PennFudanPed/PNGImages/FudanPed00001.png")
    component = ComponentSet()["thumbnail"]
    thumb = component.compute(image)
    h, w = image.rgb.shape[:2]
    assert thumb.shape == (round(h * THUMBNAIL_WIDTH / w), THUMBNAIL_WIDTH, 3)
    np.testing.assert_array_equal(thumb, resize_rgb(image.rgb, (thumb.shape[1], thumb.shape[0])))
    np.testing.assert_array_equal(component.from_arrays(component.to_arrays(thumb)), thumb)
    small = np.zeros((40, 100, 3), np.uint8)
    assert shrink(small) is small  # narrower images are kept as they are
