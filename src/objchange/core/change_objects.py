"""Candidate change objects of a pair and their evidence features (pure maths).

Candidates, all in the query's working-image pixels unless said otherwise:

- the query's detector boxes (YOLO: a class each) with the method's own LOC of each;
- ``native``: the query's detector boxes the method did not compare, with their local LOC
  against the reference: those below the detector's confidence (down to its candidate score)
  and those found at the image's own size where the working size enlarged it;
- boxes of the connected regions (8-connected cells) of the LOC grid at or above
  :data:`REGION_LEVELS` of its maximum;
- ``difference``: boxes of the connected regions of the pair's pixel difference, the
  reference warped onto the query by the method's alignment
  (:mod:`objchange.core.difference`), with their local LOC against the reference;
- the reference's detector boxes (down to the candidate score, those at its own size
  included) mapped into the query (the
  mirror: a reference object whose place in the query holds something else disappeared), with
  the LOC of the reference box compared with the query at its place.

Every candidate carries the pair's pixel difference inside its query place and in the ring
around it. Each gets the feature vector :data:`FEATURES` (:func:`candidate_features`); a
logistic map of it, fitted on the development data (:mod:`objchange.calibration`), is its
score.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from objchange.core.boxes import iou_matrix
from objchange.core.grid import Grid

#: Fractions of the grid's maximum at which connected high-LOC regions become candidates.
REGION_LEVELS: tuple[float, ...] = (0.35, 0.5, 0.65, 0.8)

#: The candidate origins.
ORIGINS: tuple[str, ...] = ("detector", "region", "reference", "native", "difference")

#: The names of the feature vector's entries, in order (the calibration's weights follow it).
FEATURES: tuple[str, ...] = (
    "bias", "relative_inside", "relative_contrast", "absolute_inside", "absolute_contrast",
    "absolute_max", "own_loc", "detector_score", "is_region", "is_reference", "cross_iou",
    "log_area", "region_detector_iou", "region_cross_iou", "reference_relative_inside",
    "reference_absolute_inside", "reference_own_loc", "is_native", "native_own_loc",
    "native_detector_score", "native_relative_inside", "is_difference", "difference_own_loc",
    "difference_detector_iou", "difference_relative_inside", "difference_contrast",
    "difference_spread", "pixel_inside", "pixel_contrast",
)


@dataclass(frozen=True, eq=False)
class Candidates:
    """N candidate change objects.

    Attributes:
        xyxy: (N, 4) float64 boxes in query working pixels (a reference candidate: its place in
            the query).
        own_xyxy: (N, 4) float64 boxes in the working pixels of the image the object is in
            (the reference's for reference candidates, else equal to ``xyxy``).
        origin: (N,) int index into :data:`ORIGINS`.
        labels: class name per candidate, or None.
        own_loc: (N,) float64 the candidate's own LOC (0 for regions).
        pixel_inside: (N,) float64 the mean of the pair's pixel difference
            (:mod:`objchange.core.difference`, 0 to 255) inside the candidate's query place,
            over 255.
        pixel_ring: (N,) float64 the same in the ring around that place
            (:func:`~objchange.core.difference.box_contrast`).
        detector_score: (N,) float64 detector confidence (0 for regions).
        cross_iou: (N,) float64 the best IoU in the query with a detector box of the other
            image (query candidates: the reference's mapped boxes; reference candidates: the
            query's).
        detector_iou: (N,) float64 for regions and difference regions the best IoU with the
            query's detector boxes; 1 for detector and reference candidates (they are detector
            boxes).
    """

    xyxy: NDArray[np.float64]
    own_xyxy: NDArray[np.float64]
    origin: NDArray[np.intp]
    labels: tuple[str | None, ...]
    own_loc: NDArray[np.float64]
    pixel_inside: NDArray[np.float64]
    pixel_ring: NDArray[np.float64]
    detector_score: NDArray[np.float64]
    cross_iou: NDArray[np.float64]
    detector_iou: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.xyxy.shape[0])


def box_means(grid: Grid, values: ArrayLike, xyxy: ArrayLike) -> NDArray[np.float64]:
    """(N,) area-weighted mean of the (h, w) cell ``values`` over each of the (N, 4) boxes (the
    part inside the grid; 0 for a box with no area inside)."""
    v = np.asarray(values, dtype=np.float64)
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    if v.shape != grid.shape:
        raise ValueError(f"values: expected the grid's shape {grid.shape}, got {v.shape}")

    def overlaps(edges: NDArray[np.float64], lo: NDArray[np.float64],
                 hi: NDArray[np.float64]) -> NDArray[np.float64]:
        out: NDArray[np.float64] = np.clip(np.minimum(edges[None, 1:], hi[:, None])
                                           - np.maximum(edges[None, :-1], lo[:, None]), 0, None)
        return out

    ox = overlaps(grid.x_edges, b[:, 0], b[:, 2])
    oy = overlaps(grid.y_edges, b[:, 1], b[:, 3])
    sums = np.einsum("nh,hw,nw->n", oy, v, ox)
    areas = oy.sum(axis=1) * ox.sum(axis=1)
    out: NDArray[np.float64] = np.divide(sums, areas, out=np.zeros(len(b)), where=areas > 0)
    return out


def ring_means(grid: Grid, values: ArrayLike, xyxy: ArrayLike) -> NDArray[np.float64]:
    """(N,) mean of the cell ``values`` in the ring around each box: the box grown by one cell
    on every side, less the box (0 where the ring has no area inside the grid)."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    cw = grid.image_size[0] / grid.shape[1]
    ch = grid.image_size[1] / grid.shape[0]
    grown = b + np.array([-cw, -ch, cw, ch])
    width, height = grid.image_size

    def inside_area(box: NDArray[np.float64]) -> NDArray[np.float64]:
        w = np.clip(np.minimum(box[:, 2], width) - np.maximum(box[:, 0], 0), 0, None)
        h = np.clip(np.minimum(box[:, 3], height) - np.maximum(box[:, 1], 0), 0, None)
        out: NDArray[np.float64] = w * h
        return out

    a_in, a_out = inside_area(b), inside_area(grown)
    s_in = box_means(grid, values, b) * a_in
    s_out = box_means(grid, values, grown) * a_out
    ring = a_out - a_in
    out: NDArray[np.float64] = np.divide(s_out - s_in, ring, out=np.zeros(len(b)),
                                         where=ring > 1e-9)
    return out


def region_boxes(grid: Grid, loc: ArrayLike, levels: tuple[float, ...] = REGION_LEVELS
                 ) -> NDArray[np.float64]:
    """(R, 4) float64 boxes (the grid's pixels) of the 8-connected regions of cells with LOC at
    or above each level times the grid's maximum, distinct boxes only, in level order; none for
    a grid whose maximum is not positive."""
    g = np.asarray(loc, dtype=np.float64)
    top = float(g.max()) if g.size else 0.0
    if top <= 0:
        return np.zeros((0, 4))
    xe, ye = grid.x_edges, grid.y_edges
    boxes: list[tuple[float, float, float, float]] = []
    for level in levels:
        labelled, count = ndimage.label(g >= level * top, structure=np.ones((3, 3)))
        for rows, cols in ndimage.find_objects(labelled)[:count]:
            box = (float(xe[cols.start]), float(ye[rows.start]), float(xe[cols.stop]),
                   float(ye[rows.stop]))
            if box not in boxes:
                boxes.append(box)
    return np.array(boxes, dtype=np.float64).reshape(-1, 4)


def best_iou(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """(N,) the best IoU of each of the (N, 4) boxes ``a`` with any of the (M, 4) ``b`` (0 when
    M is 0)."""
    av = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    bv = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    if len(av) == 0 or len(bv) == 0:
        return np.zeros(len(av))
    out: NDArray[np.float64] = iou_matrix(av, bv).max(axis=1)
    return out


def candidate_features(candidates: Candidates, grid: Grid, loc: ArrayLike,
                       absolute: ArrayLike, *, spread: float) -> NDArray[np.float64]:
    """(N, len(FEATURES)) features of ``candidates``: the fused LOC grid ``loc`` over its
    maximum inside each box and its contrast with the ring around it, the same of the
    ``absolute`` grid (LOC in the method's own units, comparable across images) and that grid's
    maximum, the candidate's own LOC, detector score, origin flags, cross-image IoU, the log
    of its area over the image's, and the region's, native, difference and reference
    candidates' own terms (products with their origin flag; ``spread``: the fraction of the
    pair's pixels that differ, :class:`~objchange.core.difference.DifferenceRegions`), and the
    pixel difference inside the box and its contrast with the ring around it."""
    g = np.asarray(loc, dtype=np.float64)
    top = float(g.max()) if g.size else 0.0
    rel = g / top if top > 0 else np.zeros_like(g)
    absolute_v = np.asarray(absolute, dtype=np.float64)
    xyxy = candidates.xyxy
    rel_in, abs_in = box_means(grid, rel, xyxy), box_means(grid, absolute_v, xyxy)
    area = np.clip((xyxy[:, 2] - xyxy[:, 0]) * (xyxy[:, 3] - xyxy[:, 1]), 1.0, None)
    n = len(candidates)
    columns = {
        "bias": np.ones(n),
        "relative_inside": rel_in,
        "relative_contrast": rel_in - ring_means(grid, rel, xyxy),
        "absolute_inside": abs_in,
        "absolute_contrast": abs_in - ring_means(grid, absolute_v, xyxy),
        "absolute_max": np.full(n, float(absolute_v.max()) if absolute_v.size else 0.0),
        "own_loc": candidates.own_loc,
        "detector_score": candidates.detector_score,
        "is_region": (candidates.origin == ORIGINS.index("region")).astype(np.float64),
        "is_reference": (candidates.origin == ORIGINS.index("reference")).astype(np.float64),
        "cross_iou": candidates.cross_iou,
        "log_area": np.log(area / (grid.image_size[0] * grid.image_size[1])),
    }
    region, reference = columns["is_region"], columns["is_reference"]
    native = (candidates.origin == ORIGINS.index("native")).astype(np.float64)
    difference = (candidates.origin == ORIGINS.index("difference")).astype(np.float64)
    columns.update({
        "region_detector_iou": region * candidates.detector_iou,
        "region_cross_iou": region * candidates.cross_iou,
        "reference_relative_inside": reference * rel_in,
        "reference_absolute_inside": reference * abs_in,
        "reference_own_loc": reference * candidates.own_loc,
        "is_native": native,
        "native_own_loc": native * candidates.own_loc,
        "native_detector_score": native * candidates.detector_score,
        "native_relative_inside": native * rel_in,
        "is_difference": difference,
        "difference_own_loc": difference * candidates.own_loc,
        "difference_detector_iou": difference * candidates.detector_iou,
        "difference_relative_inside": difference * rel_in,
        "difference_contrast": difference * (candidates.pixel_inside - candidates.pixel_ring),
        "difference_spread": difference * spread,
        "pixel_inside": candidates.pixel_inside,
        "pixel_contrast": candidates.pixel_inside - candidates.pixel_ring,
    })
    return np.stack([columns[name] for name in FEATURES], axis=1).reshape(n, len(FEATURES))
