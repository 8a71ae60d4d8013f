"""``supervised``: the paper's supervised-only baseline (Supervised (S)) (see :mod:`._objects`)."""

from __future__ import annotations

from objchange.methods._objects import compare_objects
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    return compare_objects(inputs, options, ("yolo",))


METHOD = register(Method(
    name="supervised", label="Supervised (S)",
    description=(
        "YOLO proposals only, compared as in hybrid."
    ),
    strategy="Object feature-based", paper=True, components=("lcf", "yolo"), run=run, rank=20,
    default=False,
))
