"""A global image descriptor from an LCF map, for finding and checking references.

The map's (C, h, w) cells (each L2-normalised) are averaged over each quadrant of the map, each
quadrant's mean is L2-normalised, and the four are concatenated and L2-normalised again: a
(4 C,) float32 unit vector (2048 values for VGG-16 pool5) whose dot product with another is their
cosine similarity. The quadrants keep the coarse layout (left / right side of the street, near /
far), which one mean over the whole map loses. Quadrant ``(i, j)`` covers rows
``floor(i h / 2) .. ceil((i + 1) h / 2)`` (and the same for columns), so none is empty.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from objchange.core.integral import FeatureMap
from objchange.io.store import fingerprint

#: Name and version of the descriptor (part of its fingerprint in the reference map).
DESCRIPTOR = {"descriptor": "lcf-quadrant-means", "version": 1}


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(v))
    return v / norm if norm > 0 else v


def _halves(n: int) -> tuple[slice, slice]:
    return slice(0, -(-n // 2)), slice(n // 2, n)


def global_descriptor(lcf: FeatureMap) -> NDArray[np.float32]:
    """The (4 C,) float32 unit descriptor of a (C, h, w) LCF map (see the module docstring);
    an all-zero map gives a zero vector."""
    data = np.asarray(lcf.data, dtype=np.float64)
    if data.ndim != 3 or min(data.shape) < 1:
        raise ValueError(f"lcf: expected a (C, h, w) map with h, w >= 1, got shape {data.shape}")
    parts = [_unit(data[:, rows, cols].mean(axis=(1, 2)))
             for rows in _halves(data.shape[1]) for cols in _halves(data.shape[2])]
    return _unit(np.concatenate(parts)).astype(np.float32)


def descriptor_fingerprint(lcf_digest: str) -> str:
    """The digest under which descriptors made from LCF maps of digest ``lcf_digest`` (the
    component cache's fingerprint digest) are stored."""
    return fingerprint({"lcf": lcf_digest, **DESCRIPTOR})
