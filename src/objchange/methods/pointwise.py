"""``pointwise``: the paper's point-wise baseline (Point-wise) (see :mod:`._objects`)."""

from __future__ import annotations

from objchange.methods._objects import compare_objects
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    return compare_objects(inputs, options, ("cells",))


METHOD = register(Method(
    name="pointwise", label="Point-wise",
    description=(
        "Every 32 px LCF cell is an object, compared with every reference cell."
    ),
    strategy="Object feature-based", paper=True, components=("lcf",), run=run, rank=40,
    default=False,
))
