"""``aligned`` (not the paper's): the hybrid grid fused with an aligned local point-wise grid.

The paper's LOC is a global nearest neighbour, so a new object that looks like something
elsewhere in the reference scores low. This method adds *where* to *what*:

1. the hybrid's LOC grid (:mod:`._objects`, YOLO + BING, the paper's weights);
2. alignment: an ORB + RANSAC homography from the query to the reference
   (:func:`objchange.core.align.estimate_alignment`, on the working images);
3. a local point-wise grid: every query LCF cell against the reference cells within
   :data:`WINDOW_RADIUS` cell of its place, the minimum over the identity and (when found) the
   homography (:func:`objchange.core.local_loc.aligned_cell_distance`);
4. the LOC grid: ``FUSION_WEIGHT`` x hybrid / max(hybrid) + (1 - ``FUSION_WEIGHT``) x local /
   max(local), per image (:func:`objchange.core.local_loc.fuse_normalised`).

The radius and the weight were chosen on the development data only, as one value for all of it
(the best mean mAP over the CDnet pedestrians, traffic and fall sequences and the KITTI
development benchmark, benchmarks/ablation.py; weights 0.25 - 0.8 and radii 0 - 2 measured, the
table is in benchmarks/README.md). The result's info says whether an alignment was found, with
its matches, inliers and median reprojection error.
"""

from __future__ import annotations

from objchange.core.align import estimate_alignment, size_scaling
from objchange.core.boxes import Boxes, concatenate
from objchange.core.grid import Grid
from objchange.core.local_loc import aligned_cell_distance, fuse_normalised
from objchange.methods._objects import compare_objects
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register

WINDOW_RADIUS = 1
FUSION_WEIGHT = 0.5


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    hybrid = compare_objects(inputs, options, ("yolo", "bing"))
    q_img, r_img = inputs.query_image, inputs.reference_image
    alignment = estimate_alignment(q_img.working, r_img.working)
    maps = [size_scaling(q_img.working_size, r_img.working_size)]
    if alignment.found:
        maps.append(alignment.query_to_reference)
    q_map = inputs.query("lcf")
    local = aligned_cell_distance(q_map, inputs.reference("lcf"), maps, radius=WINDOW_RADIUS)
    if local.shape != inputs.grid.shape:
        raise ValueError(f"lcf: expected a stride-32 map of the LOC grid's shape "
                         f"{inputs.grid.shape}, got {local.shape}")
    loc = fuse_normalised([hybrid.loc, local], [FUSION_WEIGHT, 1.0 - FUSION_WEIGHT])
    cells = Boxes.create(Grid(inputs.grid.image_size, q_map.grid_shape).cell_boxes(),
                         source="grid").with_data(loc=local.reshape(-1))
    info = {"alignment": alignment.summary(), "window_radius": WINDOW_RADIUS,
            "fusion_weight": FUSION_WEIGHT}
    return MethodOutput(loc, concatenate([hybrid.objects, cells]), info)


METHOD = register(Method(
    name="aligned", label="Aligned (H + local)",
    description=(
        "Not the paper's: the hybrid LOC grid fused half and half (each scaled by its maximum) "
        "with a local point-wise grid, every query cell compared with the reference cells within "
        "one cell of its place under the identity and an ORB + RANSAC homography."
    ),
    strategy="Object feature-based", paper=False, components=("lcf", "yolo", "bing"), run=run,
    rank=100, default=True,
))
