"""``aligned`` (not the paper's): the hybrid grid fused with local evidence at the aligned place.

The paper's LOC is a global nearest neighbour, so a new object that looks like something
elsewhere in the reference scores low; this method also asks *where*. It fits an ORB + RANSAC
homography from the query to the reference (:func:`objchange.core.align.fit_alignment`; the
identity, i.e. the size scaling, is always tried too), then sums four grids, each divided by its
own maximum (:func:`objchange.core.local_loc.fuse_normalised`), with :data:`FUSION_WEIGHTS`:
``hybrid`` (the paper's hybrid grid), ``local_yolo`` (the YOLO boxes compared with the
reference's mean feature over the same box within :data:`WINDOW_RADIUS` cell of their place),
``local_objects`` (the hybrid's boxes compared the same way) and ``local_cells`` (every LCF cell
against the reference cells within :data:`WINDOW_RADIUS` cell, and within :data:`WIDE_RADIUS`
cells, the two grids max-normalised and weighted ``1 -`` :data:`WIDE_WEIGHT` and
:data:`WIDE_WEIGHT`; where no homography is found, the cells of the finer ``lcf_fine`` map,
VGG-16's stride-16 conv5_3, within the same extents in pixels, each grid cell the mean of its
finer cells' distances, :func:`objchange.core.local_loc.fine_cell_distances`). The result's
objects are the local objects and the grid cells, with their local LOC (the
:data:`WINDOW_RADIUS` distance); its info holds the alignment found and the map the cells were
compared on (``cells_compared_on``: "lcf" or "lcf_fine").
How the weights were chosen: benchmarks/README.md.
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
from objchange.core.local_loc import aligned_cell_distances, fine_cell_distances, fuse_normalised
from objchange.methods._objects import compare_objects, compare_objects_locally, objects_grid
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register

#: How far (in cells) from its aligned place a query box or cell looks in the reference.
WINDOW_RADIUS = 1
#: The wider window (in cells) of the local cells, which absorbs parallax the alignment misses.
WIDE_RADIUS = 3
#: Weight of the wider window's max-normalised grid in the local cells' grid.
WIDE_WEIGHT = 0.4
#: Weight of each per-image max-normalised grid in the LOC grid.
FUSION_WEIGHTS = MappingProxyType({"hybrid": 0.1, "local_yolo": 0.2, "local_objects": 0.2,
                                   "local_cells": 0.5})
#: The name of each grid of :data:`FUSION_WEIGHTS` in the method's description.
GRID_NAMES = MappingProxyType({"hybrid": "hybrid", "local_yolo": "local YOLO",
                               "local_objects": "local boxes", "local_cells": "local cells"})


def describe() -> str:
    """The method's one-paragraph description, made from :data:`WINDOW_RADIUS` and
    :data:`FUSION_WEIGHTS` (what ``objchange methods`` prints)."""
    window = "one cell" if WINDOW_RADIUS == 1 else f"{WINDOW_RADIUS} cells"
    weights = ", ".join(f"{GRID_NAMES[name]} {weight:g}" for name, weight in FUSION_WEIGHTS.items())
    return ("Not the paper's: the hybrid LOC grid fused with local evidence at each place under "
            "the identity and an ORB + RANSAC homography: YOLO boxes, the hybrid's boxes and "
            f"every cell compared with the reference within {window} of their place (cells also "
            f"within {WIDE_RADIUS} cells, weight {WIDE_WEIGHT:g}; without a homography on the "
            f"finer stride-16 map; grids scaled by their maximum; weights {weights}).")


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
    if q_map.grid_shape != inputs.grid.shape:
        raise ValueError(f"lcf: expected a stride-32 map of the LOC grid's shape "
                         f"{inputs.grid.shape}, got {q_map.grid_shape}")
    radii = (WINDOW_RADIUS, WIDE_RADIUS)
    if alignment.found:
        cells, wide = aligned_cell_distances(q_map, inputs.reference("lcf"), maps, radii)
    else:  # parallax the identity leaves: compared on the finer map
        cells, wide = fine_cell_distances(inputs.query("lcf_fine"), inputs.reference("lcf_fine"),
                                          maps, inputs.grid.shape, radii)
    grids = {"hybrid": hybrid.loc,
             "local_yolo": loc_grid(yolo.xyxy, yolo.data["loc"], np.ones(len(yolo)), inputs.grid),
             "local_objects": objects_grid(local, options, inputs.grid),
             "local_cells": fuse_normalised(
                 [cells, wide],
                 [1.0 - WIDE_WEIGHT, WIDE_WEIGHT])}
    loc = fuse_normalised([grids[k] for k in FUSION_WEIGHTS], list(FUSION_WEIGHTS.values()))
    cell_boxes = Boxes.create(Grid(inputs.grid.image_size, q_map.grid_shape).cell_boxes(),
                              source="grid").with_data(loc=cells.reshape(-1))
    matrix = alignment.query_to_reference.tolist() if alignment.found else None
    info = {"alignment": {**alignment.summary(), "query_to_reference": matrix},
            "window_radius": WINDOW_RADIUS, "wide_radius": WIDE_RADIUS,
            "cells_compared_on": "lcf" if alignment.found else "lcf_fine",
            "fusion_weights": dict(FUSION_WEIGHTS)}
    return MethodOutput(loc, concatenate([local, cell_boxes]), info)


METHOD = register(Method(
    name="aligned", label="Aligned (H + local)",
    description=describe(),
    strategy="Object feature-based", paper=False, components=("lcf", "lcf_fine", "yolo", "bing"),
    run=run, rank=100, default=True,
))
