"""``huesift``: the paper's huesift keypoint baseline (see :mod:`._keypoints`)."""

from __future__ import annotations

from objchange.methods._keypoints import compare_keypoints
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    return compare_keypoints(inputs, "huesift")


METHOD = register(Method(
    name="huesift", label="huesift",
    description=(
        "Dense SIFT plus a saturation-weighted hue histogram, compared as sift."
    ),
    strategy="Keypoint feature-based", paper=True, components=("huesift",), run=run, rank=70,
))
