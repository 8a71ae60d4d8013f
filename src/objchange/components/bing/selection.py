"""The paper's selection of unsupervised proposals (section III-B): keep the boxes whose area
lies in [5,000, 20,000] square pixels, then drop near-duplicates by NMS at IoU 0.5.

Areas are in the pixels of the boxes given, which the paper takes at its working resolution; here
that is :func:`objchange.core.resize.working_size` (longer side 1024), so run BING on the
working-size image before selecting. NMS visits the boxes in the order given (the paper ranks
them by LOC, so the caller sorts by LOC first), not by their scores.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from objchange.core.boxes import Boxes, nms

PAPER_MIN_AREA = 5_000.0
PAPER_MAX_AREA = 20_000.0
PAPER_IOU = 0.5


def select_indices(
    boxes: Boxes, *, min_area: float = PAPER_MIN_AREA, max_area: float = PAPER_MAX_AREA,
    iou_threshold: float = PAPER_IOU,
) -> NDArray[np.intp]:
    """(K,) indices into ``boxes`` of the selection (see :func:`select_proposals`), in order."""
    if not 0.0 <= min_area <= max_area:
        raise ValueError(
            f"min_area, max_area: expected 0 <= min_area <= max_area, got {min_area}, {max_area}"
        )
    areas = boxes.areas
    sized = np.flatnonzero((areas >= min_area) & (areas <= max_area))
    order_priority = -np.arange(sized.size, dtype=np.float64)
    kept = nms(boxes.xyxy[sized], order_priority, iou_threshold=iou_threshold)
    return sized[kept].astype(np.intp)


def select_proposals(
    boxes: Boxes, *, min_area: float = PAPER_MIN_AREA, max_area: float = PAPER_MAX_AREA,
    iou_threshold: float = PAPER_IOU,
) -> Boxes:
    """Boxes with ``min_area <= area <= max_area``, then greedy NMS in the given order.

    A box is dropped when its IoU with an earlier kept box exceeds ``iou_threshold``. The result
    keeps the input order, scores, labels and sources; no boxes give no boxes.
    """
    return boxes[select_indices(boxes, min_area=min_area, max_area=max_area,
                                iou_threshold=iou_threshold)]
