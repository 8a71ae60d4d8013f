"""Options of the LOC stage shared by the object methods (the paper's choices are the defaults)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

from objchange.components.bing.selection import PAPER_IOU, PAPER_MAX_AREA, PAPER_MIN_AREA
from objchange.core.errors import InputError
from objchange.core.loc import SourceWeights

CompareWith = Literal["same-source", "all"]
COMPARE_WITH: tuple[CompareWith, ...] = get_args(CompareWith)


@dataclass(frozen=True)
class LocOptions:
    """``weights``: grid weight per proposal source (supervised 1, unsupervised 1/20);
    ``compare_with``: the reference objects a query object is compared with (same source, or
    all); ``min_area`` / ``max_area`` / ``nms_iou``: the paper's BING selection."""

    weights: SourceWeights = field(default_factory=SourceWeights)
    compare_with: CompareWith = "same-source"
    min_area: float = PAPER_MIN_AREA
    max_area: float = PAPER_MAX_AREA
    nms_iou: float = PAPER_IOU

    def __post_init__(self) -> None:
        if self.compare_with not in COMPARE_WITH:
            raise InputError(
                "compare_with", f"expected one of {list(COMPARE_WITH)}, got {self.compare_with!r}"
            )
        if not 0 <= self.min_area <= self.max_area:
            raise InputError(
                "min_area", f"expected 0 <= min_area <= max_area ({self.max_area}), got "
                f"{self.min_area}"
            )
        if not 0 <= self.nms_iou <= 1:
            raise InputError("nms_iou", f"expected a value in [0, 1], got {self.nms_iou}")
