"""``aligned`` (not the paper's): the hybrid grid fused with local evidence at the aligned place.

The paper's LOC is a global nearest neighbour, so a new object that looks like something
elsewhere in the reference scores low. This method adds *where* to *what*:

1. alignment: an ORB + RANSAC homography from the query to the reference
   (:func:`objchange.core.align.estimate_alignment`, on the working images; a reference's ORB
   keypoints are computed once per reference); the places compared
   are those under the identity (the size scaling) and, when found, under the homography;
2. four LOC grids, each divided by its own maximum per image
   (:func:`objchange.core.local_loc.fuse_normalised`) and summed with the weights
   :data:`FUSION_WEIGHTS`:

   - ``hybrid``: the paper's hybrid grid (YOLO + BING boxes, global nearest neighbour);
   - ``local_yolo``: the YOLO boxes alone, each compared with the reference's mean feature over
     the same box at its place, shifted by up to :data:`WINDOW_RADIUS` cell
     (:func:`objchange.methods._objects.compare_objects_locally`);
   - ``local_objects``: the hybrid's YOLO and BING boxes compared the same way, with the
     hybrid's source weights;
   - ``local_cells``: every query LCF cell against the reference cells within
     :data:`WINDOW_RADIUS` cell of its place
     (:func:`objchange.core.local_loc.aligned_cell_distance`).

How it was chosen (benchmarks/README.md has every number): on the development data only (the
CDnet pedestrians, traffic and fall sequences with their don't-care pixels and the KITTI
development benchmark), as one set of weights for all of it: every weight vector on a 0.1 grid
over the four grids plus the paper's supervised grid, the best mean mAP over the four sets among
those that keep the paper's global hybrid grid (weight 0.1 or more, so that evidence remains
where an alignment is missing or wrong beyond the window; the best vector without it,
local_yolo 0.3, local_objects 0.3, local_cells 0.4, scored 0.02 points more). The similarity
model (``cv2.estimateAffinePartial2D``) instead of or besides the homography, radius 2, and max,
product and rank fusions were measured and not better. The result's info says whether an
alignment was found, with its matches, inliers and median reprojection error.

The result's objects are the local objects (their ``data["loc"]`` is the local LOC) and the grid
cells (their local LOC).
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from objchange.core.align import (
    DEFAULT_FEATURES,
    fit_alignment,
    match_features,
    orb_features,
    size_scaling,
)
from objchange.core.boxes import Boxes, concatenate, source_code
from objchange.core.grid import Grid
from objchange.core.loc import loc_grid
from objchange.core.local_loc import aligned_cell_distance, fuse_normalised
from objchange.methods._objects import compare_objects, compare_objects_locally, objects_grid
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register

WINDOW_RADIUS = 1
#: Weight of each per-image max-normalised grid in the LOC grid.
FUSION_WEIGHTS = MappingProxyType({"hybrid": 0.1, "local_yolo": 0.2, "local_objects": 0.2,
                                   "local_cells": 0.5})


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    hybrid = compare_objects(inputs, options, ("yolo", "bing"))
    q_img, r_img = inputs.query_image, inputs.reference_image
    reference_orb = inputs.remember("reference", (), ("orb", DEFAULT_FEATURES),
                                    lambda: orb_features(r_img.working))
    alignment = fit_alignment(match_features(orb_features(q_img.working), reference_orb))
    maps = [size_scaling(q_img.working_size, r_img.working_size)]
    if alignment.found:
        maps.append(alignment.query_to_reference)
    local = compare_objects_locally(inputs, options, maps, radius=WINDOW_RADIUS)
    yolo = local[local.sources == source_code("supervised")]
    q_map = inputs.query("lcf")
    cells = aligned_cell_distance(q_map, inputs.reference("lcf"), maps, radius=WINDOW_RADIUS)
    if cells.shape != inputs.grid.shape:
        raise ValueError(f"lcf: expected a stride-32 map of the LOC grid's shape "
                         f"{inputs.grid.shape}, got {cells.shape}")
    grids = {"hybrid": hybrid.loc,
             "local_yolo": loc_grid(yolo.xyxy, yolo.data["loc"], np.ones(len(yolo)), inputs.grid),
             "local_objects": objects_grid(local, options, inputs.grid),
             "local_cells": cells}
    loc = fuse_normalised([grids[k] for k in FUSION_WEIGHTS], list(FUSION_WEIGHTS.values()))
    cell_boxes = Boxes.create(Grid(inputs.grid.image_size, q_map.grid_shape).cell_boxes(),
                              source="grid").with_data(loc=cells.reshape(-1))
    matrix = alignment.query_to_reference.tolist() if alignment.found else None
    info = {"alignment": {**alignment.summary(), "query_to_reference": matrix},
            "window_radius": WINDOW_RADIUS,
            "fusion_weights": dict(FUSION_WEIGHTS)}
    return MethodOutput(loc, concatenate([local, cell_boxes]), info)


METHOD = register(Method(
    name="aligned", label="Aligned (H + local)",
    description=(
        "Not the paper's: the hybrid LOC grid fused with local evidence at each place under the "
        "identity and an ORB + RANSAC homography: YOLO boxes, the hybrid's boxes and every cell "
        "compared with the reference within one cell of their place (grids scaled by their "
        "maximum; weights 0.1 hybrid, 0.2 local YOLO, 0.2 local boxes, 0.5 local cells)."
    ),
    strategy="Object feature-based", paper=False, components=("lcf", "yolo", "bing"), run=run,
    rank=100, default=True,
))
