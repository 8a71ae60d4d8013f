"""Dense keypoint baselines of the paper: SIFT, OpponentSIFT and HueSIFT on a regular grid.

Keypoint centres lie every ``step`` pixels (default 8) at ``patch_size / 2 + i * step`` (patch
16 px), so each square patch lies inside the image (:func:`dense_grid`), in the pixels of the
image given (callers pass the working image). Descriptors (:func:`dense_sift`,
:func:`dense_opponent_sift`, :func:`dense_hue_sift`) are L2-normalised (an all-zero one, e.g. a
flat gray patch, stays zero), so two are at most 2.0 apart (:data:`objchange.core.loc.MAX_DISTANCE`,
the LOC of every query keypoint when the reference has none). A query keypoint's LOC is its exact
nearest-neighbour distance to the reference descriptors (:func:`keypoint_loc`); a cell's LOC the
mean over the keypoints whose centre lies in it (:func:`cell_loc_grid`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import register_component
from objchange.components.config import ComponentConfig
from objchange.components.keypoint_options import DEFAULT_PATCH_SIZE, DEFAULT_STEP
from objchange.core.boxes import Boxes
from objchange.core.grid import Grid
from objchange.core.image import ImageInput, read_image
from objchange.core.loc import MAX_DISTANCE, nearest_neighbour_distance
from objchange.core.prepare import PreparedImage

KeypointMethod = Literal["sift", "opponentsift", "huesift"]
KEYPOINT_METHODS: tuple[KeypointMethod, ...] = get_args(KeypointMethod)
HUE_BINS = 37
SIFT_DIM = 128
# SIFT's 4 x 4 spatial bins are 3 * size / 2 wide in OpenCV: size = patch / 6 spans the patch.
_SIFT_SIZE_PER_PATCH = 1.0 / 6.0
_SQRT2, _SQRT3, _SQRT6 = np.sqrt(2.0), np.sqrt(3.0), np.sqrt(6.0)


@dataclass(frozen=True, eq=False)
class Keypoints:
    """Dense keypoints of one image with their descriptors.

    Attributes:
        points: (N, 2) float32 keypoint centres (x, y) in pixels.
        descriptors: (N, D) float32, each row L2-normalised or all zero.
        patch_size: side of each keypoint's square patch in pixels.
        method: the descriptor type that made ``descriptors``.
    """

    points: NDArray[np.float32]
    descriptors: NDArray[np.float32]
    patch_size: float
    method: KeypointMethod

    def __post_init__(self) -> None:
        if self.points.dtype != np.float32 or self.points.ndim != 2 or self.points.shape[1] != 2:
            raise ValueError(
                f"points: expected float32 (N, 2), got {self.points.dtype} {self.points.shape}"
            )
        n = self.points.shape[0]
        if self.descriptors.dtype != np.float32 or self.descriptors.ndim != 2 \
                or self.descriptors.shape[0] != n:
            raise ValueError(
                f"descriptors: expected float32 ({n}, D), got "
                f"{self.descriptors.dtype} {self.descriptors.shape}"
            )
        for arr in (self.points, self.descriptors):
            arr.flags.writeable = False

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def boxes(self) -> Boxes:
        """The keypoints' patches as Boxes (source "keypoint", score 1, no label)."""
        half = np.float32(self.patch_size / 2)
        xyxy = np.concatenate([self.points - half, self.points + half], axis=1)
        return Boxes.create(xyxy, source="keypoint")


def _check_positive(name: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name}: expected a positive number, got {value!r}")


def dense_grid(
    width: int, height: int, *, step: float = DEFAULT_STEP,
    patch_size: float = DEFAULT_PATCH_SIZE,
) -> NDArray[np.float32]:
    """(N, 2) float32 keypoint centres (x, y) on the dense grid of a ``width`` x ``height`` image.

    Centres are ``patch_size/2 + i*step`` with the whole patch inside the image, row-major (y, then
    x); an image smaller than one patch has no keypoints (shape (0, 2)).
    """
    _check_positive("step", step)
    _check_positive("patch_size", patch_size)
    for name, v in (("width", width), ("height", height)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name}: expected a positive integer, got {v!r}")
    half = patch_size / 2

    def centres(side: int) -> NDArray[np.float64]:
        if side < patch_size:
            return np.zeros(0)
        count = int(np.floor((side - patch_size) / step + 1e-9)) + 1
        return half + step * np.arange(count, dtype=np.float64)

    xs, ys = centres(int(width)), centres(int(height))
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float32).reshape(-1, 2)


def _to_gray(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    import cv2

    return np.asarray(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), np.uint8)


def sift_descriptors(
    gray: NDArray[np.uint8], points: NDArray[np.float32], *,
    patch_size: float = DEFAULT_PATCH_SIZE,
) -> NDArray[np.float32]:
    """(N, 128) float32 raw OpenCV SIFT descriptors (norm about 512, zero for a flat patch) of an
    (H, W) uint8 image at the (N, 2) ``points``, upright, covering ``patch_size`` patches."""
    import cv2

    if gray.dtype != np.uint8 or gray.ndim != 2:
        raise ValueError(f"gray: expected an (H, W) uint8 image, got {gray.dtype} {gray.shape}")
    _check_positive("patch_size", patch_size)
    pts = np.asarray(points, np.float32).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros((0, SIFT_DIM), np.float32)
    size = float(patch_size * _SIFT_SIZE_PER_PATCH)
    kps = [cv2.KeyPoint(float(x), float(y), size, 0.0) for x, y in pts]
    out_kps, desc = cv2.SIFT.create().compute(gray, kps)
    if desc is None or len(out_kps) != len(kps):
        raise RuntimeError(
            f"OpenCV SIFT returned {len(out_kps)} descriptors for {len(kps)} keypoints"
        )
    out: NDArray[np.float32] = np.asarray(desc, dtype=np.float32)
    return out


def _l2_normalise(x: NDArray[np.floating]) -> NDArray[np.float32]:
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    out: NDArray[np.float64] = np.zeros(x.shape, np.float64)
    np.divide(x, norm, out=out, where=norm > 0)
    return out.astype(np.float32)


def _check_rgb(image: NDArray[np.uint8]) -> None:
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(
            f"image: expected an (H, W, 3) RGB uint8 array, got {image.dtype} {image.shape}"
        )


def opponent_channels(image: NDArray[np.uint8]) -> NDArray[np.float64]:
    """(H, W, 3) float64 opponent colours (O1, O2, O3) of an (H, W, 3) RGB uint8 image."""
    _check_rgb(image)
    rgb = np.asarray(image, np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return np.stack([(r - g) / _SQRT2, (r + g - 2 * b) / _SQRT6, (r + g + b) / _SQRT3], axis=-1)


def opponent_uint8(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 opponent channels, each mapped from its full range onto [0, 255]:
    (R - G + 255)/2, (R + G - 2B + 510)/4, (R + G + B)/3, rounded half up."""
    _check_rgb(image)
    rgb = np.asarray(image, np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    # round(n / d) half up for non-negative n is (2n + d) // (2d): exact integer arithmetic.
    chans = [(2 * (r - g + 255) + 2) // 4, (2 * (r + g - 2 * b + 510) + 4) // 8,
             (2 * (r + g + b) + 3) // 6]
    return np.stack(chans, axis=-1).astype(np.uint8)


def hue_histograms(
    image: NDArray[np.uint8], points: NDArray[np.float32], *,
    patch_size: float = DEFAULT_PATCH_SIZE, bins: int = HUE_BINS,
) -> NDArray[np.float32]:
    """(N, bins) float32 saturation-weighted hue histograms (unnormalised sums) of the patches.

    A keypoint's patch is the pixels whose centres lie in ``[x - patch_size/2, x + patch_size/2)``
    (and likewise in y), clipped to the image. Per pixel, hue = atan2(O1, O2) in [0, 2 pi) and
    saturation = sqrt(O1^2 + O2^2) (unscaled opponent values); the pixel adds its saturation to
    bin ``floor(hue / (2 pi) * bins)``.
    """
    if int(bins) != bins or bins < 1:
        raise ValueError(f"bins: expected a positive integer, got {bins!r}")
    _check_positive("patch_size", patch_size)
    opp = opponent_channels(image)
    hue = np.mod(np.arctan2(opp[..., 0], opp[..., 1]), 2 * np.pi)
    sat = np.hypot(opp[..., 0], opp[..., 1])
    idx = np.minimum((hue / (2 * np.pi) * bins).astype(np.int64), bins - 1)
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    h, w = sat.shape
    half = patch_size / 2
    # Pixel c is inside [a, b) when its centre c + 0.5 is: c in [ceil(a - 0.5), ceil(b - 0.5)).
    x0 = np.clip(np.ceil(pts[:, 0] - half - 0.5), 0, w).astype(np.int64)
    x1 = np.clip(np.ceil(pts[:, 0] + half - 0.5), 0, w).astype(np.int64)
    y0 = np.clip(np.ceil(pts[:, 1] - half - 0.5), 0, h).astype(np.int64)
    y1 = np.clip(np.ceil(pts[:, 1] + half - 0.5), 0, h).astype(np.int64)
    out = np.zeros((pts.shape[0], int(bins)), np.float64)
    for k in np.unique(idx[sat > 0]):
        integral = np.zeros((h + 1, w + 1), np.float64)
        integral[1:, 1:] = np.where(idx == k, sat, 0.0).cumsum(0).cumsum(1)
        out[:, k] = integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]
    return np.maximum(out, 0.0).astype(np.float32)


def _prepare(image: ImageInput, step: float, patch_size: float
             ) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    rgb = read_image(image)
    return rgb, dense_grid(rgb.shape[1], rgb.shape[0], step=step, patch_size=patch_size)


def dense_sift(
    image: ImageInput, *, step: float = DEFAULT_STEP, patch_size: float = DEFAULT_PATCH_SIZE,
) -> Keypoints:
    """Dense SIFT (128-d) of the gray image: OpenCV's ``cv2.SIFT.create().compute`` at the grid's
    keypoints, upright, octave 0, with ``KeyPoint.size = patch_size / 6`` so that its 4 x 4 bins
    (each ``3 * size / 2`` px wide) span exactly the patch (16 px: 4 px bins, as VLFeat's dense
    SIFT). A flat patch has an all-zero descriptor."""
    rgb, pts = _prepare(image, step, patch_size)
    desc = sift_descriptors(_to_gray(rgb), pts, patch_size=patch_size)
    return Keypoints(pts, _l2_normalise(desc), float(patch_size), "sift")


def dense_opponent_sift(
    image: ImageInput, *, step: float = DEFAULT_STEP, patch_size: float = DEFAULT_PATCH_SIZE,
) -> Keypoints:
    """Dense OpponentSIFT (384-d): SIFT of each opponent channel O1 = (R - G)/sqrt2,
    O2 = (R + G - 2B)/sqrt6, O3 = (R + G + B)/sqrt3, concatenated. Each channel is mapped onto
    uint8 with fixed constants (:func:`opponent_uint8`), so a pixel gives the same channel values
    in every image."""
    rgb, pts = _prepare(image, step, patch_size)
    opp = opponent_uint8(rgb)
    parts = [sift_descriptors(np.ascontiguousarray(opp[..., c]), pts, patch_size=patch_size)
             for c in range(3)]
    return Keypoints(pts, _l2_normalise(np.concatenate(parts, axis=1)), float(patch_size),
                     "opponentsift")


def dense_hue_sift(
    image: ImageInput, *, step: float = DEFAULT_STEP, patch_size: float = DEFAULT_PATCH_SIZE,
) -> Keypoints:
    """Dense HueSIFT (165-d; van de Sande et al., after van de Weijer and Schmid): the gray
    image's SIFT and the patch's saturation-weighted hue histogram (:func:`hue_histograms`: hue =
    atan2(O1, O2) in [0, 2 pi), saturation sqrt(O1^2 + O2^2), 37 equal bins, hard assignment;
    gray pixels add nothing), each part L2-normalised before the concatenation."""
    rgb, pts = _prepare(image, step, patch_size)
    sift = _l2_normalise(sift_descriptors(_to_gray(rgb), pts, patch_size=patch_size))
    hist = _l2_normalise(hue_histograms(rgb, pts, patch_size=patch_size))
    return Keypoints(pts, _l2_normalise(np.concatenate([sift, hist], axis=1)), float(patch_size),
                     "huesift")


def dense_keypoints(
    image: ImageInput, *, method: KeypointMethod = "sift", step: float = DEFAULT_STEP,
    patch_size: float = DEFAULT_PATCH_SIZE,
) -> Keypoints:
    """Dense keypoints with the descriptors of ``method`` (one of :data:`KEYPOINT_METHODS`)."""
    functions = {"sift": dense_sift, "opponentsift": dense_opponent_sift,
                 "huesift": dense_hue_sift}
    if method not in functions:
        raise ValueError(f"method: expected one of {list(KEYPOINT_METHODS)}, got {method!r}")
    return functions[method](image, step=step, patch_size=patch_size)


def keypoint_loc(query: Keypoints, reference: Keypoints, *, chunk: int = 4096
                 ) -> NDArray[np.float32]:
    """(N,) float32 LOC of each query keypoint: its exact nearest-neighbour Euclidean distance to
    the reference's descriptors (:func:`objchange.core.loc.nearest_neighbour_distance`, ``chunk``
    query rows per block); :data:`MAX_DISTANCE` (2.0) for all when the reference has none."""
    if query.method != reference.method:
        raise ValueError(
            f"reference: expected {query.method!r} descriptors like the query, "
            f"got {reference.method!r}"
        )
    if len(reference) == 0:
        return np.full(len(query), MAX_DISTANCE, np.float32)
    return nearest_neighbour_distance(query.descriptors, reference.descriptors, chunk=chunk)[0]


def cell_loc_grid(
    points: NDArray[np.floating], values: NDArray[np.floating], grid: Grid,
) -> NDArray[np.float32]:
    """(h, w) float32 LOC grid on ``grid`` (:class:`objchange.core.grid.Grid`, normally
    ``Grid((W, H), grid_shape_for(W, H))``, i.e. (h, w) = (floor(H/32), floor(W/32))).

    Cell (i, j) covers ``x in [j W/w, (j+1) W/w)`` and ``y in [i H/h, (i+1) H/h)``; its LOC is the
    mean of ``values`` over the (N, 2) ``points`` (x, y) inside it, 0 for a cell without points.
    Points outside ``[0, W) x [0, H)`` are ignored.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    val = np.asarray(values, np.float64).reshape(-1)
    if val.shape[0] != pts.shape[0]:
        raise ValueError(f"values: expected ({pts.shape[0]},), got {val.shape}")
    gh, gw = grid.shape
    width, height = grid.image_size
    col = np.searchsorted(grid.x_edges, pts[:, 0], side="right") - 1
    row = np.searchsorted(grid.y_edges, pts[:, 1], side="right") - 1
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < width) & (pts[:, 1] >= 0) & (pts[:, 1] < height)
    flat = np.clip(row[inside], 0, gh - 1) * gw + np.clip(col[inside], 0, gw - 1)
    total = np.bincount(flat, weights=val[inside], minlength=gh * gw)
    count = np.bincount(flat, minlength=gh * gw)
    mean = np.divide(total, count, out=np.zeros(gh * gw), where=count > 0)
    return mean.reshape(gh, gw).astype(np.float32)


class KeypointComponent:
    """A dense-keypoint component (``sift``, ``opponentsift`` or ``huesift``): keypoints with
    ``kind`` descriptors on the working image (step and patch size from the config)."""

    stage = "keypoints"

    def __init__(self, config: ComponentConfig, kind: KeypointMethod) -> None:
        self.config = config
        self.name: str = kind
        self.kind: KeypointMethod = kind

    def fingerprint(self) -> dict[str, Any]:
        return {"step": self.config.keypoints.step, "patch": self.config.keypoints.patch}

    def compute(self, image: PreparedImage) -> Keypoints:
        options = self.config.keypoints
        return dense_keypoints(image.working, method=self.kind, step=options.step,
                               patch_size=options.patch)

    def compute_many(self, images: Sequence[PreparedImage]) -> list[Keypoints]:
        return [self.compute(image) for image in images]

    def to_arrays(self, value: Keypoints) -> dict[str, NDArray[Any]]:
        return {"points": value.points, "descriptors": value.descriptors,
                "patch_size": np.array(value.patch_size)}

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> Keypoints:
        return Keypoints(arrays["points"].astype(np.float32),
                         arrays["descriptors"].astype(np.float32),
                         float(arrays["patch_size"]), self.kind)


for _kind in KEYPOINT_METHODS:
    register_component(_kind)(partial(KeypointComponent, kind=_kind))
