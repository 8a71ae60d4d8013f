"""The embedded default pair: a real stereo pair with a known new object.

Reference: the left view of scikit-image's Middlebury "motorcycle" stereo pair; query: the right
view (a real viewpoint change of the same scene) with scikit-image's "chelsea" cat photograph
pasted in at a fixed place. The pasted rectangle is the known change. Both photographs ship
inside scikit-image, so the demo needs nothing but the installed packages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from objchange.core.resize import resize_rgb

#: Where the cat goes in the 741 x 500 query: xyxy in query pixels.
CHANGE_BOX = (40.0, 300.0, 250.0, 440.0)


@dataclass(frozen=True, eq=False)
class DemoPair:
    """reference, query: (500, 741, 3) RGB uint8; change: (1, 4) xyxy of the pasted cat."""

    reference: NDArray[np.uint8]
    query: NDArray[np.uint8]
    change: NDArray[np.float32]


def demo_pair() -> DemoPair:
    """Build the demo pair (deterministic)."""
    import skimage.data

    left, right, _ = skimage.data.stereo_motorcycle()
    cat = skimage.data.chelsea()
    x1, y1, x2, y2 = (int(v) for v in CHANGE_BOX)
    query = np.array(right, dtype=np.uint8, copy=True)
    query[y1:y2, x1:x2] = resize_rgb(np.ascontiguousarray(cat), (x2 - x1, y2 - y1))
    return DemoPair(np.ascontiguousarray(left, dtype=np.uint8), query,
                    np.array([CHANGE_BOX], np.float32))
