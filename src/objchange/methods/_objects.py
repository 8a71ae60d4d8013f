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

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from objchange.components.bing.selection import select_indices, select_proposals
from objchange.core.boxes import Boxes, concatenate
from objchange.core.grid import Grid
from objchange.core.integral import FeatureMap, IntegralImage
from objchange.core.loc import loc_grid, nearest_neighbour_distance
from objchange.core.local_loc import aligned_box_distance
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
        kept.append(_bing_nms(boxes, dist, options) if is_bing
                    else boxes.with_data(loc=dist.astype(np.float32)))
    objects = concatenate(kept)
    return MethodOutput(objects_grid(objects, options, grid), objects)


def _bing_nms(boxes: Boxes, dist: NDArray[np.float32], options: LocOptions) -> Boxes:
    """The paper's NMS of query BING boxes in the order of their LOC ``dist`` (highest first);
    the kept boxes carry their LOC in ``data["loc"]``."""
    by_loc = np.lexsort((np.arange(dist.size), -dist))
    boxes, dist = boxes[by_loc], dist[by_loc]
    keep = select_indices(boxes, min_area=options.min_area, max_area=options.max_area,
                          iou_threshold=options.nms_iou)
    return boxes[keep].with_data(loc=dist[keep].astype(np.float32))


def objects_grid(objects: Boxes, options: LocOptions, grid: Grid) -> NDArray[np.float32]:
    """The LOC grid of ``objects`` (their ``data["loc"]``), weighted by source."""
    return loc_grid(objects.xyxy, objects.data["loc"], options.weights.of(objects), grid)


def compare_objects_locally(inputs: MethodInputs, options: LocOptions,
                            query_to_reference: Sequence[NDArray[np.float64]], *, radius: int
                            ) -> Boxes:
    """The hybrid's query objects (YOLO boxes, BING boxes selected as in the paper, the NMS by
    this LOC) with a *local* LOC: each box's distance to the reference's mean feature over the
    same box at its place under each (3, 3) query-to-reference map (working-image pixels),
    shifted by up to ``radius`` cells, the minimum over the maps
    (:func:`objchange.core.local_loc.aligned_box_distance`; a box no map takes into the
    reference is compared with the reference's objects of its kind, as in the paper)."""
    q_int = inputs.query("lcf").integral()
    r_int = inputs.reference("lcf").integral()
    q_bing = inputs.query("bing").filter_area(min_area=options.min_area,
                                              max_area=options.max_area)
    r_bing = select_proposals(inputs.reference("bing"), min_area=options.min_area,
                              max_area=options.max_area, iou_threshold=options.nms_iou)
    kept: list[Boxes] = []
    for boxes, ref_boxes, is_bing in ((inputs.query("yolo"), inputs.reference("yolo"), False),
                                      (q_bing, r_bing, True)):
        dist = aligned_box_distance(box_features(q_int, boxes), r_int, boxes.xyxy,
                                    query_to_reference, box_features(r_int, ref_boxes),
                                    radius=radius)
        kept.append(_bing_nms(boxes, dist, options) if is_bing else boxes.with_data(loc=dist))
    return concatenate(kept)
