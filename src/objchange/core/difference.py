"""The pixel difference of a registered pair and the boxes of its connected regions.

:func:`difference_map`: the query and the reference warped onto it, each in CIE Lab (OpenCV's
8-bit scale: L, a, b in [0, 255]) and blurred with a Gaussian of :data:`BLUR_FRACTION` of the
width (at least 1 px); a pixel's difference is the largest absolute channel difference, the
least over small shifts of the reference (:data:`TOLERANCE_FRACTION`), 0 where the warped
reference has no pixel. :func:`difference_regions`: the 8-connected regions of the
pixels at or above each of :data:`LEVELS` times the map's :data:`TOP_PERCENTILE`-th percentile,
closed with a square of :data:`CLOSE_FRACTION` of the width first (an object broken by a few
pixels that match the background stays one region), their boxes, at least :data:`MIN_AREA` of
the image (:class:`DifferenceRegions`). :func:`box_contrast`: the mean difference inside any
boxes and in the rings around them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from objchange.core.integral import FeatureMap

#: The blur's standard deviation, as a fraction of the image's width (at least 1 px).
BLUR_FRACTION = 1 / 512
#: The largest shift of the reference (each axis, a fraction of the width) a difference
#: tolerates: a pixel's difference is the least over the reference shifted by multiples of half
#: of it in x and y (parallax and a slight misregistration are no change).
TOLERANCE_FRACTION = 1 / 256
#: The percentile of the map that the region levels are fractions of (a robust maximum).
TOP_PERCENTILE = 99.5
#: Fractions of that percentile at which connected regions become boxes.
LEVELS: tuple[float, ...] = (0.2, 0.35, 0.5)
#: The closing square's side, as a fraction of the image's width (odd, at least 3 px).
CLOSE_FRACTION = 1 / 128
#: The smallest box kept, as a fraction of the image's area.
MIN_AREA = 1e-3
#: The ring around a box (:func:`box_contrast`), as a fraction of its sides.
RING_FRACTION = 0.25


def warp_onto(reference: NDArray[np.uint8], reference_to_query: ArrayLike,
              size: tuple[int, int]) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """The (H, W, 3) uint8 ``reference`` mapped by the (3, 3) homography
    ``reference_to_query`` (reference pixels to query pixels) onto a query of ``size`` =
    (W, H), bilinear, and the (H, W) mask of the query pixels it covers."""
    import cv2

    matrix = np.asarray(reference_to_query, dtype=np.float64)
    if matrix.shape != (3, 3):
        raise ValueError(f"reference_to_query: expected shape (3, 3), got {matrix.shape}")
    warped = cv2.warpPerspective(np.ascontiguousarray(reference), matrix, size,
                                 flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    ones = np.ones(reference.shape[:2], np.uint8)
    covered = cv2.warpPerspective(ones, matrix, size, flags=cv2.INTER_NEAREST,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.asarray(warped, dtype=np.uint8), np.asarray(covered, dtype=bool)


def difference_map(query: NDArray[np.uint8], reference: NDArray[np.uint8],
                   covered: NDArray[np.bool_] | None = None) -> NDArray[np.float32]:
    """(H, W) float32 difference (module docstring) of two (H, W, 3) uint8 RGB images of one
    size; 0 outside the (H, W) mask ``covered`` where given."""
    import cv2

    if query.shape != reference.shape or query.ndim != 3 or query.shape[2] != 3:
        raise ValueError(f"query, reference: expected two (H, W, 3) images of one shape, got "
                         f"{query.shape} and {reference.shape}")
    height, width = query.shape[:2]
    sigma = max(1.0, width * BLUR_FRACTION)

    def lab(image: NDArray[np.uint8]) -> NDArray[np.float32]:
        converted = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2LAB)
        return np.asarray(cv2.GaussianBlur(converted.astype(np.float32), (0, 0), sigma),
                          dtype=np.float32)

    q = lab(query)
    reach = int(width * TOLERANCE_FRACTION)
    step = max(1, reach // 2)
    r = np.pad(lab(reference), ((reach, reach), (reach, reach), (0, 0)), mode="edge")
    out = np.full((height, width), np.inf, np.float32)
    for dy in range(-reach, reach + 1, step):
        for dx in range(-reach, reach + 1, step):
            shifted = r[reach + dy:reach + dy + height, reach + dx:reach + dx + width]
            channels = cv2.split(cv2.absdiff(q, np.ascontiguousarray(shifted)))
            out = np.asarray(cv2.min(out, cv2.max(cv2.max(channels[0], channels[1]),
                                                  channels[2])), dtype=np.float32)
    if covered is not None:
        out[~covered] = 0.0
    return out


@dataclass(frozen=True, eq=False)
class DifferenceRegions:
    """R boxes of connected regions of a difference map.

    Attributes:
        xyxy: (R, 4) float64 boxes in the map's pixels (half-open).
        spread: the fraction of the map's pixels at or above the lowest level.
    """

    xyxy: NDArray[np.float64]
    spread: float

    def __len__(self) -> int:
        return int(self.xyxy.shape[0])


def box_contrast(difference: ArrayLike, xyxy: ArrayLike
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(N,) float64 mean of the (H, W) ``difference`` inside each of the (N, 4) ``xyxy`` boxes
    (its pixels, half-open; clipped to the map) and (N,) the mean in the ring around each (the
    box grown by :data:`RING_FRACTION` of its width and height, rounded to pixels, on each side,
    clipped to the map, less the box; the inside mean where the ring is empty)."""
    d = np.asarray(difference, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"difference: expected an (H, W) map, got shape {d.shape}")
    height, width = d.shape
    bounds = [width, height, width, height]
    boxes = np.clip(np.asarray(xyxy, dtype=np.float64).reshape(-1, 4), 0, bounds)
    integral = FeatureMap(d[None], 1.0).integral()
    sums, areas = integral.box_sums(boxes)
    sums = sums[:, 0]
    inside = sums / np.maximum(areas, 1)
    margin = np.round(RING_FRACTION * np.stack([boxes[:, 2] - boxes[:, 0],
                                                boxes[:, 3] - boxes[:, 1]] * 2, axis=1))
    grown = np.clip(boxes + margin * [-1, -1, 1, 1], 0, bounds)
    grown_sums, grown_areas = integral.box_sums(grown)
    ring_area = grown_areas - areas
    ring = np.divide(grown_sums[:, 0] - sums, ring_area, out=inside.copy(), where=ring_area > 0)
    return inside, ring


def difference_regions(difference: ArrayLike, levels: tuple[float, ...] = LEVELS
                       ) -> DifferenceRegions:
    """The connected regions of the (H, W) ``difference`` at ``levels`` (module docstring),
    distinct boxes in level order; none where the percentile is not positive."""
    import cv2

    d = np.asarray(difference, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"difference: expected an (H, W) map, got shape {d.shape}")
    top = float(np.percentile(d, TOP_PERCENTILE)) if d.size else 0.0
    if top <= 0:
        return DifferenceRegions(np.zeros((0, 4)), 0.0)
    height, width = d.shape
    side = max(3, int(width * CLOSE_FRACTION)) | 1
    square = np.ones((side, side), np.uint8)
    boxes: list[tuple[float, float, float, float]] = []
    for level in levels:
        mask = cv2.morphologyEx((d >= level * top).astype(np.uint8), cv2.MORPH_CLOSE, square)
        labelled, count = ndimage.label(mask, structure=np.ones((3, 3)))
        for rows, cols in ndimage.find_objects(labelled)[:count]:
            box = (float(cols.start), float(rows.start), float(cols.stop), float(rows.stop))
            area = (box[2] - box[0]) * (box[3] - box[1])
            if area >= MIN_AREA * width * height and box not in boxes:
                boxes.append(box)
    xyxy = np.array(boxes, dtype=np.float64).reshape(-1, 4)
    spread = float((d >= min(levels) * top).mean()) if levels else 0.0
    return DifferenceRegions(xyxy, spread)
