"""objchange: object-level change detection between a query and a reference image."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from objchange.core.boxes import Boxes
from objchange.core.errors import DiskFullError, InputError, ModelError, ObjchangeError, StoreError

if TYPE_CHECKING:
    from objchange.detector import ChangeDetector
    from objchange.result import ChangeResult

__all__ = ["Boxes", "ChangeDetector", "ChangeResult", "DiskFullError", "InputError", "ModelError",
           "ObjchangeError", "StoreError", "__version__"]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    """ChangeDetector and ChangeResult load on first use, so ``import objchange`` stays light."""
    if name == "ChangeDetector":
        from objchange.detector import ChangeDetector

        return ChangeDetector
    if name == "ChangeResult":
        from objchange.result import ChangeResult

        return ChangeResult
    raise AttributeError(f"module 'objchange' has no attribute {name!r}")
