"""``opponentsift``: the paper's opponentsift keypoint baseline (see :mod:`._keypoints`)."""

from __future__ import annotations

from objchange.methods._keypoints import compare_keypoints
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    return compare_keypoints(inputs, "opponentsift")


METHOD = register(Method(
    name="opponentsift", label="opponentsift",
    description=(
        "Dense SIFT on the opponent colour channels, compared as sift."
    ),
    strategy="Keypoint feature-based", paper=True, components=("opponentsift",), run=run, rank=60,
))
