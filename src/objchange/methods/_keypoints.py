"""The paper's keypoint baselines (sift, opponentsift, huesift): dense keypoints
(:mod:`objchange.components.keypoints`), LOC = nearest-neighbour descriptor distance, a cell's LOC
the mean over the keypoints inside it."""

from __future__ import annotations

from objchange.components.keypoints import Keypoints, cell_loc_grid, keypoint_loc
from objchange.methods.registry import MethodInputs, MethodOutput


def compare_keypoints(inputs: MethodInputs, component: str) -> MethodOutput:
    """LOC of every query keypoint of ``component`` and the LOC grid."""
    q: Keypoints = inputs.query(component)
    r: Keypoints = inputs.reference(component)
    values = keypoint_loc(q, r)
    return MethodOutput(cell_loc_grid(q.points, values, inputs.grid),
                        q.boxes().with_data(loc=values))
