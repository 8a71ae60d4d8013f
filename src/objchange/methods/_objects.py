"""The paper's object-feature machinery shared by hybrid, supervised, unsupervised and point-wise.

Each query object's LOC is its nearest-neighbour distance between mean LCFs of boxes
(:mod:`objchange.core.integral`) among the reference objects (by default of the same source:
``compare_with``); a cell's LOC is the weighted mean LOC of the objects intersecting it.

BING selection (the paper's III-B, :func:`objchange.components.bing.selection.select_proposals`):
the ``bing_top`` best proposals, those whose area (in working-image pixels) lies in
``[min_area, max_area]``, then NMS at ``nms_iou``. On the query the NMS ranks by LOC ("a proposal
is eliminated when its IoU with any other proposal having a higher LOC is larger than 0.5"); the
reference has no LOC, so its NMS ranks by objectness.

Empty cases: a query without proposals gives an all-zero LOC grid; a reference without proposals
of the compared kind gives every query object the maximum LOC 2
(:data:`objchange.core.loc.MAX_DISTANCE`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from objchange.components.bing.selection import select_indices, select_proposals
from objchange.core.boxes import Boxes, concatenate
from objchange.core.grid import Grid
from objchange.core.integral import FeatureMap, IntegralImage
from objchange.core.loc import loc_grid, nearest_neighbour_distance
from objchange.methods.options import LocOptions
from objchange.methods.registry import MethodInputs, MethodOutput

Part = Literal["cells", "yolo", "bing"]


def box_features(integral: IntegralImage, boxes: Boxes) -> NDArray[np.float32]:
    """(N, C) mean LCF of boxes (clipped to the map)."""
    if len(boxes) == 0:
        return np.zeros((0, integral.table.shape[2]), np.float32)
    return integral.box_means(boxes.xyxy)


def compare_objects(inputs: MethodInputs, options: LocOptions, parts: tuple[Part, ...]
                    ) -> MethodOutput:
    """LOC of the query objects of ``parts`` (every LCF cell, YOLO boxes, BING boxes) and the
    LOC grid they make."""
    q_map: FeatureMap = inputs.query("lcf")
    r_map: FeatureMap = inputs.reference("lcf")
    q_int, r_int = q_map.integral(), r_map.integral()
    grid = inputs.grid
    # (query boxes, reference features, whether the boxes are BING's) per compared part.
    compared: list[tuple[Boxes, NDArray[np.float32], bool]] = []
    if "cells" in parts:
        cells = Boxes.create(Grid(grid.image_size, q_map.grid_shape).cell_boxes(), source="grid")
        compared.append((cells, r_map.cell_vectors(), False))
    if "yolo" in parts:
        compared.append((inputs.query("yolo"), box_features(r_int, inputs.reference("yolo")),
                         False))
    if "bing" in parts:
        q_bing = inputs.query("bing").filter_area(min_area=options.min_area,
                                                  max_area=options.max_area)
        # Query boxes are compared first; the NMS below then ranks them by their LOC.
        r_bing = select_proposals(inputs.reference("bing"), min_area=options.min_area,
                                  max_area=options.max_area, iou_threshold=options.nms_iou)
        compared.append((q_bing, box_features(r_int, r_bing), True))
    if options.compare_with == "all":
        pooled = np.concatenate([c[1] for c in compared])
        compared = [(boxes, pooled, is_bing) for boxes, _, is_bing in compared]
    kept: list[Boxes] = []
    for boxes, reference_features, is_bing in compared:
        dist, _ = nearest_neighbour_distance(box_features(q_int, boxes), reference_features)
        if is_bing:  # the paper's NMS, in the order of LOC (highest first)
            by_loc = np.lexsort((np.arange(dist.size), -dist))
            boxes, dist = boxes[by_loc], dist[by_loc]
            keep = select_indices(boxes, min_area=options.min_area, max_area=options.max_area,
                                  iou_threshold=options.nms_iou)
            boxes, dist = boxes[keep], dist[keep]
        kept.append(boxes.with_data(loc=dist.astype(np.float32)))
    objects = concatenate(kept)
    loc = loc_grid(objects.xyxy, objects.data["loc"], options.weights.of(objects), grid)
    return MethodOutput(loc, objects)
