"""``sift``: the paper's sift keypoint baseline (see :mod:`._keypoints`)."""

from __future__ import annotations

from objchange.methods._keypoints import compare_keypoints
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    return compare_keypoints(inputs, "sift")


METHOD = register(Method(
    name="sift", label="sift",
    description=(
        "Dense SIFT keypoints (step 8 px, 16 px patches); a keypoint's LOC is its "
        "nearest-neighbour descriptor distance, a cell's LOC the mean over its keypoints."
    ),
    strategy="Keypoint feature-based", paper=True, components=("sift",), run=run, rank=50,
))
