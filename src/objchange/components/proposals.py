"""Proposal sources: the named ways to get the object proposals of one image (boxes in its
pixels), in :data:`PROPOSAL_SOURCES`, a registry of :class:`ProposalSource`.

Example::

    source = PROPOSAL_SOURCES.get("bing")
    boxes = source.build(per_size=100)(image)   # image: (H, W, 3) RGB uint8

Adding a source is registering one: ``PROPOSAL_SOURCES.register(name, ProposalSource(...))``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.boxes import Boxes
from objchange.core.registry import Registry

#: Object proposals of an (H, W, 3) RGB uint8 image, in its pixels.
Proposer = Callable[[NDArray[np.uint8]], Boxes]


@dataclass(frozen=True)
class ProposalSource:
    """One source: a one-line description and ``build(**options)``, its proposer (the options
    are its keyword arguments; an option left out takes the source's default)."""

    description: str
    build: Callable[..., Proposer]


PROPOSAL_SOURCES: Registry[ProposalSource] = Registry("proposal source")


def yolo_proposer(**options: Any) -> Proposer:
    """The supervised detector :func:`objchange.components.yolo.onnx_model.yolo_detector`
    builds from ``options`` (``cfg``, ``weights``, ``onnx``, ``names``, ``input_long_side``,
    ``confidence``, ``nms_iou``, ``backend``, ...)."""
    from objchange.components.yolo.onnx_model import yolo_detector

    return yolo_detector(**options)


def bing_proposer(**options: Any) -> Proposer:
    """BING objectness (:func:`objchange.components.bing.detect.load_bing`) with ``options``
    (``model_dir``, ``color``, ``per_size``)."""
    from objchange.components.bing.detect import load_bing

    return load_bing(**options)


PROPOSAL_SOURCES.register("yolo", ProposalSource("darknet YOLO (default YOLOv3-tiny, COCO)",
                                                 yolo_proposer))
PROPOSAL_SOURCES.register("bing", ProposalSource("BING objectness (default: the packaged model)",
                                                 bing_proposer))
