"""The equilateral triangle, registered by a call."""

from __future__ import annotations

from registry_plugins import SHAPES


def triangle(side: float) -> float:
    return side * side * 3 ** 0.5 / 4


SHAPES.register("triangle", triangle)
