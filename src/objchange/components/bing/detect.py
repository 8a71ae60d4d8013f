"""BING objectness proposals (Cheng et al., CVPR 2014), written to give exactly what OpenCV's
``cv2.saliency.ObjectnessBING`` gives with the same model (the same boxes in the same order,
ties broken as OpenCV does), plus the calibrated scores.

For each active quantised size ``(w, h)`` of the model (last index first, as OpenCV), the image
is resized by ``8 / w`` x ``8 / h``, its normed gradients scored with the binarised stage-I filter
(:func:`stage1_scores`), up to ``per_size`` windows per size kept by NMS, mapped back, clipped and
calibrated with the size's stage-II ``(weight, bias)``; all windows are ranked by calibrated
score. Unlike OpenCV, every box carries its calibrated score (not a rank placeholder), and with
``color="all"`` the union of the colour spaces is ranked by score (stable: MAXBGR, HSV, I) rather
than concatenated. Boxes are in the pixels of the image given (pass the working image).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.components.bing.features import normed_gradient
from objchange.components.bing.model import (
    BASE,
    COLOR_CHOICES,
    COLOR_SPACES,
    WINDOW,
    BingModel,
    ColorChoice,
    ColorSpace,
    load_model,
    packaged_model_dir,
    size_of_index,
)
from objchange.components.bing.nms import grid_nms
from objchange.core.boxes import Boxes, from_opencv_inclusive
from objchange.core.image import ImageInput, read_image

NSS = 2
DEFAULT_PER_SIZE = 250


@dataclass(frozen=True, eq=False)
class BinarizedFilter:
    """OpenCV's binary approximation of an 8 x 8 filter: ``sum_i coeffs[i] * bases[i]``.

    Attributes:
        bases: (2, 8, 8) float32 of +-1.
        coeffs: (2,) float32 (non-negative: each is a mean absolute residual).
    """

    bases: NDArray[np.float32]
    coeffs: NDArray[np.float32]


def binarize_filter(weights: NDArray[np.float32], *, components: int = 2) -> BinarizedFilter:
    """Greedy residual binarisation of an (8, 8) float32 filter, as OpenCV's ``FilterTIG::update``.

    Each component takes the signs of the residual (``>= 0`` is +1) and the mean absolute
    residual as coefficient, accumulated in float32 in row-major order as OpenCV does.
    """
    if weights.shape != (WINDOW, WINDOW) or weights.dtype != np.float32:
        raise ValueError(
            f"weights: expected float32 ({WINDOW}, {WINDOW}), got {weights.dtype} {weights.shape}"
        )
    residual = weights.reshape(-1).copy()
    bases, coeffs = [], []
    d = np.float32(residual.size)
    for _ in range(components):
        sign = np.where(residual >= 0, np.float32(1.0), np.float32(-1.0)).astype(np.float32)
        avg = np.float32(0.0)
        for r, s in zip(residual, sign, strict=True):
            avg = np.float32(avg + np.float32(r * s))
        avg = np.float32(avg / d)
        residual = (residual - np.float32(avg) * sign).astype(np.float32)
        bases.append(sign.reshape(WINDOW, WINDOW))
        coeffs.append(avg)
    return BinarizedFilter(np.stack(bases).astype(np.float32), np.asarray(coeffs, np.float32))


def stage1_scores(gradient: NDArray[np.uint8], binarized: BinarizedFilter) -> NDArray[np.float32]:
    """(H - 7, W - 7) float32 stage-I score of every 8 x 8 window (top-left corner) of an
    (H, W) uint8 normed-gradient map, as OpenCV's ``FilterTIG::matchTemplate``: the filter as two
    +-1 bases with coefficients (:func:`binarize_filter`), the gradient by its top 4 bits, so the
    score is ``c0 * N0 + c1 * N1`` in float32 with ``Ni`` the integer correlation of ``g >> 4``
    with basis ``i`` (OpenCV counts bits of 64-bit masks; two exact 8 x 8 correlations here)."""
    import cv2

    h, w = gradient.shape
    if h < WINDOW or w < WINDOW:
        raise ValueError(f"gradient: expected at least 8 x 8, got {gradient.shape}")
    top_bits = (gradient >> 4).astype(np.float32)
    total = np.zeros((h - WINDOW + 1, w - WINDOW + 1), np.float32)
    for basis, coeff in zip(binarized.bases, binarized.coeffs, strict=True):
        corr = cv2.filter2D(top_bits, cv2.CV_32F, basis, anchor=(0, 0),
                            borderType=cv2.BORDER_CONSTANT)
        # Integer sums; rint undoes any rounding of a DFT-based filter2D on other hardware.
        n = np.rint(corr[: h - WINDOW + 1, : w - WINDOW + 1])
        total += (coeff * n).astype(np.float32)
    return total


@dataclass(frozen=True)
class SizeGrid:
    """Where the windows of one quantised size lie on an image.

    Attributes:
        index: the size index (see :func:`objchange.components.bing.model.size_of_index`).
        width, height: window size in image pixels (the quantised size clipped to the image).
        map_width, map_height: size of the resized image the gradient is computed on.
        step_x, step_y: image pixels per resized pixel (integer, OpenCV's ``width / _W``).
    """

    index: int
    width: int
    height: int
    map_width: int
    map_height: int
    step_x: int
    step_y: int


def size_grid(index: int, image_width: int, image_height: int) -> SizeGrid | None:
    """The grid of size ``index`` on a ``image_width`` x ``image_height`` image; None when the
    size is more than twice the image in either direction (OpenCV skips it)."""
    width, height = size_of_index(index)
    if height > image_height * BASE or width > image_width * BASE:
        return None
    width, height = min(width, image_width), min(height, image_height)
    # Python's round is round-half-to-even, as cvRound.
    map_w = round(WINDOW * image_width / width)
    map_h = round(WINDOW * image_height / height)
    return SizeGrid(index, width, height, map_w, map_h, width // WINDOW, height // WINDOW)


def grid_gradient(
    image: NDArray[np.uint8], grid: SizeGrid, *, color: ColorSpace
) -> NDArray[np.uint8]:
    """(map_height, map_width) uint8 normed gradient of ``image`` resized for ``grid``."""
    import cv2

    resized = cv2.resize(image, (grid.map_width, grid.map_height),
                         interpolation=cv2.INTER_LINEAR_EXACT)
    return normed_gradient(np.asarray(resized, dtype=np.uint8), color=color)


def window_corners(
    grid: SizeGrid, xs: NDArray[np.int64], ys: NDArray[np.int64], image_width: int,
    image_height: int,
) -> NDArray[np.int64]:
    """(N, 4) OpenCV 1-based inclusive corners of the windows at map positions ``(xs, ys)``."""
    x1 = xs * grid.step_x
    y1 = ys * grid.step_y
    return np.stack(
        [x1 + 1, y1 + 1, np.minimum(x1 + grid.width, image_width),
         np.minimum(y1 + grid.height, image_height)],
        axis=1,
    ).astype(np.int64)


@dataclass(frozen=True)
class Stage1Windows:
    """The windows stage I keeps for one image and model, in OpenCV's insertion order.

    Attributes:
        corners: (N, 4) int64 OpenCV 1-based inclusive corners.
        scores: (N,) float32 stage-I scores.
        rows: (N,) int64 row of the model's size table (index into ``size_indices``).
    """

    corners: NDArray[np.int64]
    scores: NDArray[np.float32]
    rows: NDArray[np.int64]


def stage1_windows(
    image: NDArray[np.uint8], model: BingModel, *, per_size: int = DEFAULT_PER_SIZE,
    binarized: BinarizedFilter | None = None,
) -> Stage1Windows:
    """Stage I of BING on an (H, W, 3) RGB uint8 image: up to ``per_size`` windows per size."""
    img_h, img_w = image.shape[:2]
    bf = binarize_filter(model.filter) if binarized is None else binarized
    corners, scores, rows = [], [], []
    for row in range(model.size_indices.shape[0] - 1, -1, -1):
        grid = size_grid(int(model.size_indices[row]), img_w, img_h)
        if grid is None:
            continue
        score_map = stage1_scores(grid_gradient(image, grid, color=model.color), bf)
        picks = grid_nms(score_map, nss=NSS, max_points=per_size)
        map_w = score_map.shape[1]
        corners.append(window_corners(grid, picks % map_w, picks // map_w, img_w, img_h))
        scores.append(score_map.reshape(-1)[picks])
        rows.append(np.full(picks.size, row, np.int64))
    if not corners:
        return Stage1Windows(np.zeros((0, 4), np.int64), np.zeros(0, np.float32),
                             np.zeros(0, np.int64))
    return Stage1Windows(np.concatenate(corners), np.concatenate(scores).astype(np.float32),
                         np.concatenate(rows))


def calibrate(model: BingModel, windows: Stage1Windows) -> NDArray[np.float32]:
    """(N,) float32 stage-II scores ``s * weight + bias`` of each window's size (float32 maths,
    as OpenCV)."""
    w = model.calibration[windows.rows]
    return ((windows.scores * w[:, 0]).astype(np.float32) + w[:, 1]).astype(np.float32)


def rank_opencv(scores: NDArray[np.float32]) -> NDArray[np.intp]:
    """Indices ranking ``scores`` as OpenCV does: descending, ties by higher index first."""
    return np.lexsort((np.arange(scores.size), scores))[::-1].astype(np.intp)


@dataclass(frozen=True, eq=False)
class Bing:
    """A BING proposal source: call it on an image to get Boxes, best first.

    Attributes:
        models: one model per colour space, in the order MAXBGR, HSV, I for the union.
        per_size: windows kept per quantised size (OpenCV's ``computeSaliency`` uses 250).
    """

    models: tuple[BingModel, ...]
    per_size: int = DEFAULT_PER_SIZE
    _binarized: tuple[BinarizedFilter, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.models:
            raise ValueError("models: expected at least one BingModel, got none")
        if int(self.per_size) != self.per_size or self.per_size < 1:
            raise ValueError(f"per_size: expected a positive integer, got {self.per_size!r}")
        binarized = tuple(binarize_filter(m.filter) for m in self.models)
        object.__setattr__(self, "_binarized", binarized)

    def __call__(self, image: ImageInput) -> Boxes:
        """Boxes (source "unsupervised", score = calibrated objectness) for ``image``, best first.

        ``image`` is a path or an RGB array; boxes are in its pixel coordinates.
        """
        rgb = read_image(image)
        parts_xyxy, parts_scores = [], []
        for model, binarized in zip(self.models, self._binarized, strict=True):
            windows = stage1_windows(rgb, model, per_size=self.per_size, binarized=binarized)
            calibrated = calibrate(model, windows)
            order = rank_opencv(calibrated)
            parts_xyxy.append(from_opencv_inclusive(windows.corners[order]))
            parts_scores.append(calibrated[order])
        xyxy = np.concatenate(parts_xyxy)
        scores = np.concatenate(parts_scores)
        boxes = Boxes.create(xyxy, scores=scores, source="unsupervised")
        return boxes if len(self.models) == 1 else boxes.sorted_by_score()


def check_color_choice(color: str) -> ColorChoice:
    """``color`` as a :data:`ColorChoice`; ValueError listing the valid ones otherwise."""
    if color not in COLOR_CHOICES:
        raise ValueError(f"color: expected one of {list(COLOR_CHOICES)}, got {color!r}")
    return color


def load_bing(
    model_dir: str | Path | None = None, *, color: ColorChoice = "maxbgr",
    per_size: int = DEFAULT_PER_SIZE,
) -> Bing:
    """A :class:`Bing` source with the models of ``color`` (``"all"``: MAXBGR, HSV and I) from
    ``model_dir`` (OpenCV's file format), or the model shipped in the package when None."""
    color = check_color_choice(color)
    folder = packaged_model_dir() if model_dir is None else Path(model_dir)
    colors: Sequence[ColorSpace] = COLOR_SPACES if color == "all" else (color,)
    return Bing(tuple(load_model(folder, c) for c in colors), per_size=per_size)


def bing_proposals(
    image: ImageInput, *, model_dir: str | Path | None = None, color: ColorChoice = "maxbgr",
    per_size: int = DEFAULT_PER_SIZE,
) -> Boxes:
    """BING proposals for one image (loads the model each call; keep a :func:`load_bing` source
    to run many images)."""
    return load_bing(model_dir, color=color, per_size=per_size)(image)
