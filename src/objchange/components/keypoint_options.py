"""The dense-keypoint components' options (:class:`KeypointOptions`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from objchange.components.options import check_positive, option

DEFAULT_STEP = 8
DEFAULT_PATCH_SIZE = 16


@dataclass(frozen=True)
class KeypointOptions:
    """The grid of the ``sift``, ``opponentsift`` and ``huesift`` components, in working-image
    pixels (library parameters ``keypoint_step``, ``keypoint_patch``).

    Raises InputError naming the parameter when a value is not a finite number > 0.
    """

    prefix: ClassVar[str] = "keypoint_"

    step: float = option(DEFAULT_STEP, "spacing of the keypoint grid, in pixels")
    patch: float = option(DEFAULT_PATCH_SIZE, "side of each keypoint's square patch, in pixels")

    def __post_init__(self) -> None:
        check_positive(self, "step")
        check_positive(self, "patch")
