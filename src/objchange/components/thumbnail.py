"""The ``thumbnail`` component: an image shrunk to :data:`THUMBNAIL_WIDTH` pixels wide (aspect
kept; narrower images as they are), what the experiment's pair pictures are drawn on. Stored with
the other components, it lets a warm ``evaluate`` draw its pictures without decoding an image.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import register_component
from objchange.components.config import ComponentConfig
from objchange.core.prepare import PreparedImage
from objchange.core.resize import resize_rgb

#: Width of the pair pictures' images, in pixels.
THUMBNAIL_WIDTH = 480


def shrink(image: NDArray[np.uint8], *, width: int = THUMBNAIL_WIDTH) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 ``image`` shrunk to ``width`` (aspect kept; narrower ones unchanged)."""
    h, w = image.shape[:2]
    if w <= width:
        return image
    return resize_rgb(image, (width, max(1, round(h * width / w))))


@register_component("thumbnail")
class ThumbnailComponent:
    """The ``thumbnail`` component: (h, THUMBNAIL_WIDTH, 3) uint8 of the decoded image."""

    name = "thumbnail"
    #: The pictures are drawn on it: its time is part of writing them.
    stage = "write"

    def __init__(self, config: ComponentConfig) -> None:
        self.config = config

    def fingerprint(self) -> dict[str, Any]:
        return {"width": THUMBNAIL_WIDTH}

    def compute(self, image: PreparedImage) -> NDArray[np.uint8]:
        return np.ascontiguousarray(shrink(image.rgb))

    def compute_many(self, images: Sequence[PreparedImage]) -> list[NDArray[np.uint8]]:
        return [self.compute(image) for image in images]

    def to_arrays(self, value: NDArray[np.uint8]) -> dict[str, NDArray[Any]]:
        return {"rgb": value}

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> NDArray[np.uint8]:
        return np.asarray(arrays["rgb"], dtype=np.uint8)
