"""``hybrid``: the paper's proposed method (Proposed (H)) (see :mod:`._objects`)."""

from __future__ import annotations

from objchange.methods._objects import compare_objects
from objchange.methods.options import LocOptions
from objchange.methods.registry import Method, MethodInputs, MethodOutput, register


def run(inputs: MethodInputs, options: LocOptions) -> MethodOutput:
    return compare_objects(inputs, options, ("yolo", "bing"))


METHOD = register(Method(
    name="hybrid", label="Proposed (H)",
    description=(
        "YOLO and BING proposals; a query object's LOC is its nearest-neighbour mean-LCF distance "
        "among the reference objects of its source; grid weights supervised 1, unsupervised 1/20."
    ),
    strategy="Object feature-based", paper=True, components=("lcf", "yolo", "bing"), run=run,
    rank=10,
))
