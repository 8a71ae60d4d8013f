"""Alignment of a reference image to a query image: a homography from ORB features and RANSAC.

The paper assumes the pair is already aligned and names the alignment as its future work. Here
a 3 x 3 homography ``query_to_reference`` maps query pixels ``(x, y, 1)`` (working-image pixels,
half-open convention of :mod:`objchange.boxes`) to reference pixels. It is estimated from ORB
keypoints matched with Lowe's ratio test and fitted with RANSAC. When too few matches agree, or
the fit is implausible (it flips the image, or changes the scale or the area by more than a
factor ``max_scale``), the alignment is *not found* and the scaling between the two working
sizes is used instead (the identity for same-size images); :class:`Alignment` says which, with
the number of matches, inliers and the inliers' median reprojection error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

DEFAULT_FEATURES = 3000
DEFAULT_RATIO = 0.75
DEFAULT_RANSAC_PX = 4.0
DEFAULT_MIN_INLIERS = 15
DEFAULT_MAX_SCALE = 2.0


@dataclass(frozen=True, eq=False)
class Alignment:
    """A query-to-reference homography and how well it is supported.

    Attributes:
        query_to_reference: (3, 3) float64, maps query pixels to reference pixels.
        found: whether the matrix is a fitted homography (False: the size scaling fallback).
        matches: matches that passed the ratio test.
        inliers: RANSAC inliers among them (0 when not found).
        error_px: median reprojection error of the inliers in reference pixels (NaN when not
            found).
    """

    query_to_reference: NDArray[np.float64]
    found: bool
    matches: int
    inliers: int
    error_px: float

    def __post_init__(self) -> None:
        if self.query_to_reference.shape != (3, 3):
            raise ValueError(f"query_to_reference: expected shape (3, 3), got "
                             f"{self.query_to_reference.shape}")

    def summary(self) -> dict[str, object]:
        """A JSON-ready description (for results and reports)."""
        return {"found": self.found, "matches": self.matches, "inliers": self.inliers,
                "error_px": None if np.isnan(self.error_px) else round(self.error_px, 3)}


def size_scaling(query_size: tuple[int, int], reference_size: tuple[int, int]
                 ) -> NDArray[np.float64]:
    """(3, 3) scaling from a ``query_size`` = (W, H) image onto a ``reference_size`` one."""
    sx = reference_size[0] / query_size[0]
    sy = reference_size[1] / query_size[1]
    return np.diag([sx, sy, 1.0])


def apply_homography(matrix: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """(N, 2) points ``(x, y)`` mapped by a (3, 3) homography (no point may map to infinity)."""
    m = np.asarray(matrix, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if m.shape != (3, 3):
        raise ValueError(f"matrix: expected shape (3, 3), got {m.shape}")
    h = p @ m[:, :2].T + m[:, 2]
    if (np.abs(h[:, 2]) < 1e-12).any():
        raise ValueError("matrix: maps a point to infinity")
    out: NDArray[np.float64] = h[:, :2] / h[:, 2:3]
    return out


def transform_boxes(matrix: ArrayLike, xyxy: ArrayLike) -> NDArray[np.float64]:
    """(N, 4) xyxy: the axis-aligned bounding box of each (N, 4) box's four mapped corners."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    corners = np.stack([b[:, [0, 1]], b[:, [2, 1]], b[:, [0, 3]], b[:, [2, 3]]], axis=1)
    mapped = apply_homography(matrix, corners.reshape(-1, 2)).reshape(-1, 4, 2)
    return np.concatenate([mapped.min(axis=1), mapped.max(axis=1)], axis=1)


def plausible(matrix: ArrayLike, size: tuple[int, int], *, max_scale: float = DEFAULT_MAX_SCALE
              ) -> bool:
    """Whether a query-to-reference homography keeps the ``size`` = (W, H) query image's
    corners in order (no flip, no point at infinity) and its side lengths and area within a
    factor ``max_scale``."""
    w, h = size
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float64)
    m = np.asarray(matrix, dtype=np.float64)
    den = corners @ m[2, :2] + m[2, 2]
    if (den <= 1e-9).any():
        return False
    c = apply_homography(m, corners)
    x, y = c[:, 0], c[:, 1]
    area = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    sides = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
    own = np.array([w, h, w, h], dtype=np.float64)
    ratios = np.append(sides / own, area / (w * h))
    return bool(area > 0 and (ratios >= 1 / max_scale).all() and (ratios <= max_scale).all())


def _gray(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    import cv2

    if image.ndim == 2:
        return image
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), dtype=np.uint8)


def estimate_alignment(
    query: NDArray[np.uint8], reference: NDArray[np.uint8], *,
    features: int = DEFAULT_FEATURES, ratio: float = DEFAULT_RATIO,
    ransac_px: float = DEFAULT_RANSAC_PX, min_inliers: int = DEFAULT_MIN_INLIERS,
    max_scale: float = DEFAULT_MAX_SCALE,
) -> Alignment:
    """The query-to-reference homography of two (H, W, 3) RGB or (H, W) gray uint8 images.

    ORB (``features`` keypoints per image), brute-force Hamming matching with the ratio test
    (``ratio``), RANSAC with a ``ransac_px`` reprojection threshold. Not found (size scaling
    returned) when fewer than ``min_inliers`` inliers support it or it is not :func:`plausible`.
    """
    import cv2

    for name, v in (("query", query), ("reference", reference)):
        if v.dtype != np.uint8 or v.ndim not in (2, 3):
            raise ValueError(f"{name}: expected an (H, W[, 3]) uint8 image, got {v.dtype} "
                             f"{v.shape}")
    if not 0 < ratio <= 1:
        raise ValueError(f"ratio: expected a value in (0, 1], got {ratio}")
    if min_inliers < 4:
        raise ValueError(f"min_inliers: expected 4 or more, got {min_inliers}")
    q_size = (int(query.shape[1]), int(query.shape[0]))
    r_size = (int(reference.shape[1]), int(reference.shape[0]))
    fallback = size_scaling(q_size, r_size)
    orb = cv2.ORB.create(nfeatures=int(features))
    kq, dq = orb.detectAndCompute(_gray(query), None)
    kr, dr = orb.detectAndCompute(_gray(reference), None)
    if dq is None or dr is None or len(kq) < 2 or len(kr) < 2:
        return Alignment(fallback, False, 0, 0, float("nan"))
    pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(dq, dr, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    if len(good) < min_inliers:
        return Alignment(fallback, False, len(good), 0, float("nan"))
    src = np.array([kq[m.queryIdx].pt for m in good], dtype=np.float64)
    dst = np.array([kr[m.trainIdx].pt for m in good], dtype=np.float64)
    # OpenCV keypoint coordinates are pixel centres at integers; ours at half-integers.
    found: tuple[Any, Any] = cv2.findHomography(src + 0.5, dst + 0.5, cv2.RANSAC,
                                                float(ransac_px))
    matrix, mask = found
    if matrix is None or mask is None:  # OpenCV returns None when RANSAC finds no model
        return Alignment(fallback, False, len(good), 0, float("nan"))
    inlier = mask.ravel().astype(bool)
    m = np.asarray(matrix, dtype=np.float64)
    if inlier.sum() < min_inliers or not plausible(m, q_size, max_scale=max_scale):
        return Alignment(fallback, False, len(good), 0, float("nan"))
    err = np.linalg.norm(apply_homography(m, src[inlier] + 0.5) - (dst[inlier] + 0.5), axis=1)
    return Alignment(m, True, len(good), int(inlier.sum()), float(np.median(err)))
