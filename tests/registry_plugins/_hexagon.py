"""A private module: the registry must not import it (it would add "hexagon")."""

from __future__ import annotations

from registry_plugins import SHAPES

SHAPES.register("hexagon", lambda side: side * side * 3 * 3 ** 0.5 / 2)
