"""``unsupervised``: the paper's BING-only baseline (Unsupervised (US); see :mod:`._objects`)."""

from __future__ import annotations

from objchange.methods._objects import compare_objects
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    return compare_objects(inputs, options, ("bing",))


METHOD = register(Method(
    name="unsupervised", label="Unsupervised (US)",
    description=(
        "BING proposals only (best 2,500, area 5,000-20,000 px, NMS 0.5 ranked by LOC), compared "
        "as in hybrid."
    ),
    strategy="Object feature-based", paper=True, components=("lcf", "bing"), run=run, rank=30,
    default=False,
))
