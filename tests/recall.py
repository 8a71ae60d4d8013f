"""How well proposals cover ground-truth objects: the detection rate (recall) at IoU >= 0.5."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from objchange.core.boxes import iou_matrix


def detection_rate(
    proposals: ArrayLike, truth: ArrayLike, *, top: int | None = None, iou: float = 0.5,
) -> tuple[int, int]:
    """(ground-truth boxes hit, ground-truth boxes) by the first ``top`` (N, 4) xyxy proposals
    (all of them: None). A ground-truth box is hit when a proposal has IoU >= ``iou`` with it.
    No ground truth gives (0, 0); no proposals hit nothing."""
    gt = np.asarray(truth, np.float32).reshape(-1, 4)
    props = np.asarray(proposals, np.float32).reshape(-1, 4)
    if top is not None:
        if top < 0:
            raise ValueError(f"top: expected a non-negative integer or None, got {top}")
        props = props[:top]
    if len(gt) == 0 or len(props) == 0:
        return 0, len(gt)
    return int((iou_matrix(gt, props).max(axis=1) >= iou).sum()), len(gt)
