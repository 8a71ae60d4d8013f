"""The paper's object-feature machinery shared by hybrid, supervised, unsupervised and point-wise.

Each query object's LOC is its nearest-neighbour distance between mean LCFs of boxes
(:mod:`objchange.core.integral`) among the reference objects (by default of the same source:
``compare_with``); a cell's LOC is the weighted mean LOC of the objects intersecting it. BING
boxes follow the paper's III-B selection (the ``bing_top`` best, area in ``[min_area,
max_area]`` working-image pixels, NMS at ``nms_iou``), the query's NMS ranked by LOC
(:func:`_bing_nms`), the reference's by objectness. A query without proposals gives an all-zero
grid; a reference without proposals of the compared kind gives every query object the maximum
LOC 2 (:data:`objchange.core.loc.MAX_DISTANCE`).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from objchange.components.bing.selection import select_indices, select_proposals
from objchange.components.yolo.component import confident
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


#: The component each compared part's boxes come from (cells are the LCF's own).
PART_COMPONENT: dict[Part, tuple[str, ...]] = {"cells": (), "yolo": ("yolo",), "bing": ("bing",)}


def _selection(options: LocOptions) -> tuple[float, float, float]:
    return options.min_area, options.max_area, options.nms_iou


def query_objects(inputs: MethodInputs, options: LocOptions, part: Part) -> Boxes:
    """The query's objects of ``part``: every LCF cell, the YOLO boxes at the ``yolo``
    component's confidence, or the BING boxes of the paper's areas (their NMS follows the
    LOC)."""
    if part == "cells":
        q_map: FeatureMap = inputs.query("lcf")
        return Boxes.create(Grid(inputs.grid.image_size, q_map.grid_shape).cell_boxes(),
                            source="grid")
    if part == "yolo":
        return confident(inputs.query("yolo"), inputs.config.yolo)
    bing: Boxes = inputs.query("bing")
    return bing.filter_area(min_area=options.min_area, max_area=options.max_area)


def reference_features(inputs: MethodInputs, options: LocOptions, part: Part
                       ) -> NDArray[np.float32]:
    """(N, C) mean LCFs of the reference's objects of ``part`` (its cells, YOLO boxes, or BING
    boxes selected as in the paper, ranked by objectness), computed once per reference image:
    the methods of a pair and a detector's queries share them."""
    def compute() -> NDArray[np.float32]:
        r_map: FeatureMap = inputs.reference("lcf")
        if part == "cells":
            return r_map.cell_vectors()
        boxes: Boxes = inputs.reference(part)
        if part == "yolo":
            boxes = confident(boxes, inputs.config.yolo)
        if part == "bing":
            boxes = select_proposals(boxes, min_area=options.min_area,
                                     max_area=options.max_area, iou_threshold=options.nms_iou)
        return box_features(r_map.integral(), boxes)

    return inputs.remember("reference", ("lcf", *PART_COMPONENT[part]),
                           ("reference features", part, _selection(options)), compute)


def query_features(inputs: MethodInputs, options: LocOptions, part: Part
                   ) -> tuple[Boxes, NDArray[np.float32]]:
    """The query's objects of ``part`` (:func:`query_objects`) and their (N, C) mean LCFs,
    computed once per pair (the global and the local comparisons of ``aligned`` share them)."""
    def compute() -> tuple[Boxes, NDArray[np.float32]]:
        boxes = query_objects(inputs, options, part)
        q_map: FeatureMap = inputs.query("lcf")
        return boxes, box_features(q_map.integral(), boxes)

    return inputs.remember("pair", ("lcf", *PART_COMPONENT[part]),
                           ("query features", part, _selection(options)), compute)


def part_loc(inputs: MethodInputs, options: LocOptions, part: Part,
             features: NDArray[np.float32]) -> Boxes:
    """The query's objects of ``part`` with their LOC (``data["loc"]``): nearest-neighbour
    distances of their mean LCFs among the reference ``features``; BING's then NMS by LOC."""
    boxes, own = query_features(inputs, options, part)
    dist, _ = nearest_neighbour_distance(own, features)
    return (_bing_nms(boxes, dist, options) if part == "bing"
            else boxes.with_data(loc=dist.astype(np.float32)))


def _same_source_loc(inputs: MethodInputs, options: LocOptions, part: Part) -> Boxes:
    return part_loc(inputs, options, part, reference_features(inputs, options, part))


def compare_objects(inputs: MethodInputs, options: LocOptions, parts: tuple[Part, ...]
                    ) -> MethodOutput:
    """LOC of the query objects of ``parts`` (every LCF cell, YOLO boxes, BING boxes) and the
    LOC grid they make. Compared with the reference objects of the same source, a part's LOC
    does not depend on the other parts, so it is computed once per pair (hybrid's are
    supervised's and unsupervised's)."""
    if options.compare_with == "all":
        pooled = np.concatenate([reference_features(inputs, options, p) for p in parts])
        kept = [part_loc(inputs, options, p, pooled) for p in parts]
    else:
        kept = [inputs.remember("pair", ("lcf", *PART_COMPONENT[p]),
                                ("part loc", p, _selection(options)),
                                partial(_same_source_loc, inputs, options, p))
                for p in parts]
    objects = concatenate(kept)
    return MethodOutput(objects_grid(objects, options, inputs.grid), objects)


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
    r_int = inputs.reference("lcf").integral()
    kept: list[Boxes] = []
    for part in ("yolo", "bing"):
        boxes, own = query_features(inputs, options, part)
        dist = aligned_box_distance(own, r_int, boxes.xyxy,
                                    query_to_reference,
                                    reference_features(inputs, options, part), radius=radius)
        kept.append(_bing_nms(boxes, dist, options) if part == "bing"
                    else boxes.with_data(loc=dist))
    return concatenate(kept)
