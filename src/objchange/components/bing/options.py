"""The ``bing`` component's options (:class:`BingOptions`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from objchange.components.bing.model import COLOR_CHOICES, ColorChoice
from objchange.components.options import check, check_choice, check_path, is_number, option

#: Proposals kept per image, best first (the paper's).
DEFAULT_TOP = 2500


@dataclass(frozen=True)
class BingOptions:
    """The BING model, its colour space and how many proposals are kept (library parameters
    ``bing_model``, ``bing_color``, ``bing_top``).

    Raises InputError naming the parameter when a value is out of its domain.
    """

    prefix: ClassVar[str] = "bing_"

    model: Path | None = option(
        None, "folder of OpenCV-format BING model files (default: packaged)")
    color: ColorChoice = option("maxbgr", "BING colour space")
    top: int = option(DEFAULT_TOP, "proposals kept per image, best first")

    def __post_init__(self) -> None:
        check_path(self, "model")
        check_choice(self, "color", COLOR_CHOICES)
        check(self, "top", is_number(self.top) and int(self.top) == self.top and self.top >= 1,
              "a positive integer")
