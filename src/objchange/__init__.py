"""objchange: object-level change detection between a query and a reference image."""

from objchange.boxes import Boxes

__all__ = ["Boxes", "__version__"]
__version__ = "0.1.0"
