"""Alignment of a reference image to a query image: a homography or a similarity from ORB
features and RANSAC.

The paper assumes the pair is already aligned and names the alignment as its future work. Here
a 3 x 3 homography ``query_to_reference`` maps query pixels ``(x, y, 1)`` (working-image pixels,
half-open convention of :mod:`objchange.boxes`) to reference pixels. It is estimated from ORB
keypoints matched with Lowe's ratio test and fitted with RANSAC, as a full homography or as a
similarity (rotation, uniform scale and translation: four degrees of freedom, so parallax in a
scene with depth cannot bend it into a wild fit). When too few matches agree, or the fit is
implausible (it flips the image, or changes the scale or the area by more than a
factor ``max_scale``), the alignment is *not found* and the scaling between the two working
sizes is used instead (the identity for same-size images); :class:`Alignment` says which, with
the number of matches, inliers and the inliers' median reprojection error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

DEFAULT_FEATURES = 3000
DEFAULT_RATIO = 0.75
DEFAULT_RANSAC_PX = 4.0
DEFAULT_MIN_INLIERS = 15
DEFAULT_MAX_SCALE = 2.0

Model = Literal["homography", "similarity"]
#: The fitted models: a full homography, or a similarity (rotation, uniform scale, translation).
MODELS: tuple[Model, ...] = ("homography", "similarity")


@dataclass(frozen=True, eq=False)
class Alignment:
    """A query-to-reference map and how well it is supported.

    Attributes:
        query_to_reference: (3, 3) float64, maps query pixels to reference pixels.
        found: whether the matrix is a fitted ``model`` (False: the size scaling fallback).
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
    model: Model = "homography"

    def __post_init__(self) -> None:
        if self.query_to_reference.shape != (3, 3):
            raise ValueError(f"query_to_reference: expected shape (3, 3), got "
                             f"{self.query_to_reference.shape}")

    def summary(self) -> dict[str, object]:
        """A JSON-ready description (for results and reports)."""
        return {"model": self.model, "found": self.found, "matches": self.matches,
                "inliers": self.inliers,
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


@dataclass(frozen=True, eq=False)
class Matches:
    """ORB keypoint matches of a query and a reference image.

    Attributes:
        query_points: (M, 2) float64 ``(x, y)`` query pixels (half-open convention: a keypoint
            at the centre of pixel ``(c, r)`` is ``(c + 0.5, r + 0.5)``).
        reference_points: (M, 2) float64 the matched reference pixels.
        query_size: query ``(W, H)``.
        reference_size: reference ``(W, H)``.
    """

    query_points: NDArray[np.float64]
    reference_points: NDArray[np.float64]
    query_size: tuple[int, int]
    reference_size: tuple[int, int]

    def __len__(self) -> int:
        return int(self.query_points.shape[0])


@dataclass(frozen=True)
class OrbFeatures:
    """ORB keypoints of one image.

    Attributes:
        points: (K, 2) float64 ``(x, y)`` pixels (a keypoint at the centre of pixel ``(c, r)``
            is ``(c + 0.5, r + 0.5)``).
        descriptors: (K, 32) uint8 binary descriptors.
        size: the image's ``(W, H)``.
    """

    points: NDArray[np.float64]
    descriptors: NDArray[np.uint8]
    size: tuple[int, int]


def orb_features(image: NDArray[np.uint8], *, features: int = DEFAULT_FEATURES,
                 name: str = "image") -> OrbFeatures:
    """The ORB keypoints (up to ``features``) of an (H, W, 3) RGB or (H, W) gray uint8 image
    (``name`` names it in errors)."""
    import cv2

    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise ValueError(f"{name}: expected an (H, W[, 3]) uint8 image, got {image.dtype} "
                         f"{image.shape}")
    keypoints, descriptors = cv2.ORB.create(nfeatures=int(features)).detectAndCompute(
        _gray(image), None)
    # OpenCV keypoint coordinates are pixel centres at integers; ours at half-integers.
    points = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2) + 0.5
    found = np.zeros((0, 32), np.uint8) if descriptors is None else np.asarray(descriptors,
                                                                               np.uint8)
    return OrbFeatures(points, found, (int(image.shape[1]), int(image.shape[0])))


def match_features(query: OrbFeatures, reference: OrbFeatures, *,
                   ratio: float = DEFAULT_RATIO) -> Matches:
    """The keypoints of two images matched by brute-force Hamming distance with Lowe's ratio
    test (``ratio``)."""
    import cv2

    if not 0 < ratio <= 1:
        raise ValueError(f"ratio: expected a value in (0, 1], got {ratio}")
    none = np.zeros((0, 2), np.float64)
    if len(query.descriptors) < 2 or len(reference.descriptors) < 2:
        return Matches(none, none, query.size, reference.size)
    pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(query.descriptors, reference.descriptors,
                                                      k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    src = query.points[[m.queryIdx for m in good]].reshape(-1, 2)
    dst = reference.points[[m.trainIdx for m in good]].reshape(-1, 2)
    return Matches(src, dst, query.size, reference.size)


def match_keypoints(
    query: NDArray[np.uint8], reference: NDArray[np.uint8], *,
    features: int = DEFAULT_FEATURES, ratio: float = DEFAULT_RATIO,
) -> Matches:
    """ORB keypoints (``features`` per image) of two (H, W, 3) RGB or (H, W) gray uint8 images,
    matched by brute-force Hamming distance with Lowe's ratio test (``ratio``)."""
    return match_features(orb_features(query, features=features, name="query"),
                          orb_features(reference, features=features, name="reference"),
                          ratio=ratio)


def _ransac(model: Model, src: NDArray[np.float64], dst: NDArray[np.float64], px: float
            ) -> tuple[Any, Any]:
    """OpenCV's RANSAC fit of ``model``: (matrix or None, inlier mask or None)."""
    import cv2

    found: tuple[Any, Any] = (
        cv2.findHomography(src, dst, cv2.RANSAC, px) if model == "homography"
        else cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=px))
    return found


def fit_alignment(
    matches: Matches, *, model: Model = "homography", ransac_px: float = DEFAULT_RANSAC_PX,
    min_inliers: int = DEFAULT_MIN_INLIERS, max_scale: float = DEFAULT_MAX_SCALE,
) -> Alignment:
    """The query-to-reference ``model`` fitted to ``matches`` with RANSAC (``ransac_px``
    reprojection threshold): a full homography (``cv2.findHomography``) or a similarity,
    rotation + uniform scale + translation (``cv2.estimateAffinePartial2D``). Not found (size
    scaling returned) when fewer than ``min_inliers`` inliers support it or it is not
    :func:`plausible`."""

    if model not in MODELS:
        raise ValueError(f"model: expected one of {list(MODELS)}, got {model!r}")
    if min_inliers < 4:
        raise ValueError(f"min_inliers: expected 4 or more, got {min_inliers}")
    fallback = Alignment(size_scaling(matches.query_size, matches.reference_size), False,
                         len(matches), 0, float("nan"), model)
    if len(matches) < min_inliers:
        return fallback
    src, dst = matches.query_points, matches.reference_points
    matrix, mask = _ransac(model, src, dst, float(ransac_px))
    if matrix is None or mask is None:  # OpenCV returns None when RANSAC finds no model
        return fallback
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (2, 3):
        m = np.vstack([m, [0.0, 0.0, 1.0]])
    inlier = mask.ravel().astype(bool)
    if inlier.sum() < min_inliers or not plausible(m, matches.query_size, max_scale=max_scale):
        return fallback
    err = np.linalg.norm(apply_homography(m, src[inlier]) - dst[inlier], axis=1)
    return Alignment(m, True, len(matches), int(inlier.sum()), float(np.median(err)), model)


def estimate_alignment(
    query: NDArray[np.uint8], reference: NDArray[np.uint8], *, model: Model = "homography",
    features: int = DEFAULT_FEATURES, ratio: float = DEFAULT_RATIO,
    ransac_px: float = DEFAULT_RANSAC_PX, min_inliers: int = DEFAULT_MIN_INLIERS,
    max_scale: float = DEFAULT_MAX_SCALE,
) -> Alignment:
    """The query-to-reference ``model`` of two (H, W, 3) RGB or (H, W) gray uint8 images:
    :func:`match_keypoints` then :func:`fit_alignment`."""
    return fit_alignment(match_keypoints(query, reference, features=features, ratio=ratio),
                         model=model, ransac_px=ransac_px, min_inliers=min_inliers,
                         max_scale=max_scale)
