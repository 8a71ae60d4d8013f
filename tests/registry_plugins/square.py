"""The square, registered with the decorator."""

from __future__ import annotations

from registry_plugins import SHAPES


@SHAPES.register("square")
def square(side: float) -> float:
    return side * side
