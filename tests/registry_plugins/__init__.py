"""A tiny plug-in package for tests/test_core_registry.py: :data:`SHAPES` finds its plug-ins in
this package's public modules (``colours`` excepted), :data:`COLOURS` in the ``colours`` module.
Each shape is its area as a function of its side."""

from __future__ import annotations

from collections.abc import Callable

from objchange.core.registry import Registry

Area = Callable[[float], float]

SHAPES: Registry[Area] = Registry("shape", package="registry_plugins",
                                  skip=frozenset({"colours"}))
COLOURS: Registry[str] = Registry("colour", modules=("registry_plugins.colours",))
