"""The ``bing`` component: the best BING proposals of an image, for the object methods."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numpy.typing import NDArray

from objchange.components.base import register_component
from objchange.components.bing.detect import Bing, load_bing
from objchange.components.config import ComponentConfig
from objchange.core.boxes import Boxes
from objchange.core.prepare import PreparedImage, array_hash


@register_component("bing")
class BingComponent:
    """The ``bing_top`` best BING boxes (source unsupervised) on the working image, best first.
    The model loads on first use."""

    name = "bing"
    stage = "bing"

    def __init__(self, config: ComponentConfig) -> None:
        self.config = config
        self._bing: Bing | None = None

    @property
    def bing(self) -> Bing:
        if self._bing is None:
            options = self.config.bing
            self._bing = load_bing(options.model, color=options.color)
        return self._bing

    def fingerprint(self) -> dict[str, Any]:
        b = self.bing
        return {"models": [[m.color, array_hash(m.filter), array_hash(m.size_indices),
                            array_hash(m.calibration)] for m in b.models],
                "per_size": b.per_size, "top": self.config.bing.top}

    def compute(self, image: PreparedImage) -> Boxes:
        return self.bing(image.working)[:self.config.bing.top]

    def compute_many(self, images: Sequence[PreparedImage]) -> list[Boxes]:
        return [self.compute(image) for image in images]

    def to_arrays(self, value: Boxes) -> dict[str, NDArray[Any]]:
        return value.to_arrays()

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> Boxes:
        return Boxes.from_arrays(arrays)
