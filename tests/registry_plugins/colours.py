"""Colours by name, as hex codes (a module of its own registry, not a shape)."""

from __future__ import annotations

from registry_plugins import COLOURS

COLOURS.register("red", "#ff0000")
COLOURS.register("green", "#00ff00")
