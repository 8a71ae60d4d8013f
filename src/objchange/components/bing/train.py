"""Training BING models (Cheng et al., CVPR 2014, section 3) into OpenCV's file format.

Training list (``IMAGES_AND_BOXES``, :func:`read_training_list`): a JSON list, one entry per
image::

    [{"image": "PNGImages/FudanPed00001.png", "boxes": [[159, 181, 302, 431], ...]}, ...]

``image`` is relative to the list file's folder unless absolute; ``boxes`` are half-open pixel
boxes in that image (an empty list gives negatives only). Each image is used at the working size
of every longer side in ``long_sides``, so objects are also seen at the sizes farther ones have;
then per colour space :func:`train_stage1` (the 8 x 8 filter) and :func:`train_stage2` (the
per-size calibration).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.components.bing.detect import (
    SizeGrid,
    grid_gradient,
    size_grid,
    stage1_windows,
    window_corners,
)
from objchange.components.bing.linear_svm import fit_linear_svm
from objchange.components.bing.model import (
    MAX_T,
    MIN_T,
    NUM_SIZES,
    WINDOW,
    BingModel,
    ColorSpace,
    check_color,
    index_of_size,
    save_model,
)
from objchange.core.boxes import from_opencv_inclusive, iou_matrix
from objchange.core.image import read_image
from objchange.core.resize import DEFAULT_LONG_SIDE, resize_rgb, working_size
from objchange.io.atomic import write_json
from objchange.io.jsonfile import box_rows, read_json
from objchange.io.manifest import relative_posix

DEFAULT_LONG_SIDES = (DEFAULT_LONG_SIDE, DEFAULT_LONG_SIDE // 2, DEFAULT_LONG_SIDE // 4)
DEFAULT_NEGATIVES_PER_IMAGE = 100
DEFAULT_MIN_POSITIVES = 50
DEFAULT_STAGE2_PER_SIZE = 100
STAGE1_C = 10.0
STAGE2_C = 100.0
_FEATURE_SCALE = 255.0


@dataclass(frozen=True, eq=False)
class TrainingImage:
    """One training image and its object boxes.

    Attributes:
        image: path of the image file.
        xyxy: (N, 4) float32 half-open pixel boxes in the image's own pixels.
    """

    image: Path
    xyxy: NDArray[np.float32]


def read_training_list(path: str | Path) -> list[TrainingImage]:
    """Read an ``IMAGES_AND_BOXES`` JSON list (see the module docstring)."""
    p = Path(path)
    data = read_json(p, name="images_and_boxes")
    if not isinstance(data, list):
        raise ValueError(
            f"images_and_boxes: expected a JSON list in {p}, got {type(data).__name__}"
        )
    items = []
    for k, entry in enumerate(data):
        if not isinstance(entry, dict) or "image" not in entry or "boxes" not in entry:
            raise ValueError(
                f"images_and_boxes: entry {k} of {p}: expected an object with 'image' and "
                f"'boxes', got {entry!r:.80}"
            )
        rows = box_rows(entry["boxes"])
        boxes = np.full((1, 4), np.nan, np.float32) if rows is None else np.asarray(
            rows, np.float32).reshape(-1, 4)
        if not np.isfinite(boxes).all() or (boxes[:, 2:] <= boxes[:, :2]).any():
            raise ValueError(
                f"images_and_boxes: entry {k} of {p}: expected finite boxes of four JSON numbers "
                f"with x2 > x1 and y2 > y1, got {entry['boxes']!r:.80}"
            )
        image = Path(entry["image"])
        items.append(TrainingImage(image if image.is_absolute() else p.parent / image, boxes))
    return items


def write_training_list(path: str | Path, items: Sequence[TrainingImage]) -> Path:
    """Write ``items`` as an ``IMAGES_AND_BOXES`` list, image paths relative to the file's folder
    where they can be (atomically)."""
    folder = Path(path).resolve().parent
    entries = []
    for item in items:
        entries.append({"image": relative_posix(item.image, folder),
                        "boxes": [[float(v) for v in b] for b in item.xyxy]})
    return write_json(path, entries)


def load_training_images(
    items: Sequence[TrainingImage], *, long_sides: Sequence[int] | None = DEFAULT_LONG_SIDES,
) -> list[tuple[NDArray[np.uint8], NDArray[np.float32]]]:
    """(RGB image, (N, 4) boxes) per item and training resolution: each image resized to the
    working size of every longer side in ``long_sides`` (None: the image as it is)."""
    out = []
    for item in items:
        rgb = read_image(item.image, name=f"image {item.image}")
        if long_sides is None:
            out.append((rgb, item.xyxy))
            continue
        h, w = rgb.shape[:2]
        for long_side in long_sides:
            size = working_size(w, h, long_side=long_side)
            scale = np.array([size[0] / w, size[1] / h] * 2, np.float32)
            out.append((resize_rgb(rgb, size), (item.xyxy * scale).astype(np.float32)))
    return out


def _window_box(grid: SizeGrid, gx: int, gy: int, width: int, height: int) -> NDArray[np.float32]:
    """(1, 4) half-open box of the window at grid position (gx, gy)."""
    corners = window_corners(grid, np.array([gx]), np.array([gy]), width, height)
    return from_opencv_inclusive(corners.astype(np.float32))


def _near_sizes(box: NDArray[np.float32]) -> list[int]:
    """Size indices near a box's size (Cheng's ``gtBndBoxSampling`` range)."""
    lw, lh = math.log2(float(box[2] - box[0])), math.log2(float(box[3] - box[1]))
    ws = range(max(int(lw - 0.5), MIN_T), min(int(lw + 1.5), MAX_T) + 1)
    hs = range(max(int(lh - 0.5), MIN_T), min(int(lh + 1.5), MAX_T) + 1)
    return [index_of_size(w, h) for h in hs for w in ws]


@dataclass
class _Stage1Data:
    positives: list[NDArray[np.float32]]
    positive_sizes: list[int]
    negatives: list[NDArray[np.float32]]


def _stage1_samples(
    rgb: NDArray[np.uint8], xyxy: NDArray[np.float32], *, color: ColorSpace,
    rng: np.random.Generator, negatives: int, out: _Stage1Data,
) -> None:
    """Append one image's stage-I positives (with mirrored copies) and negatives to ``out``."""
    h, w = rgb.shape[:2]
    gradients: dict[int, NDArray[np.uint8]] = {}

    def window(grid: SizeGrid, gx: int, gy: int) -> NDArray[np.uint8]:
        if grid.index not in gradients:
            gradients[grid.index] = grid_gradient(rgb, grid, color=color)
        return gradients[grid.index][gy:gy + WINDOW, gx:gx + WINDOW]

    for box in xyxy:
        for index in _near_sizes(box):
            grid = size_grid(index, w, h)
            if grid is None:
                continue
            cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
            gx = int(np.clip(round((cx - grid.width / 2) / grid.step_x), 0,
                             grid.map_width - WINDOW))
            gy = int(np.clip(round((cy - grid.height / 2) / grid.step_y), 0,
                             grid.map_height - WINDOW))
            if iou_matrix(_window_box(grid, gx, gy, w, h), box[None])[0, 0] < 0.5:
                continue
            feat = window(grid, gx, gy).astype(np.float32)
            out.positives += [feat.reshape(-1), feat[:, ::-1].reshape(-1)]
            out.positive_sizes += [index, index]
    for _ in range(negatives):
        index = int(rng.integers(NUM_SIZES))
        grid = size_grid(index, w, h)
        if grid is None:
            continue
        gx = int(rng.integers(grid.map_width - WINDOW + 1))
        gy = int(rng.integers(grid.map_height - WINDOW + 1))
        if len(xyxy) and iou_matrix(_window_box(grid, gx, gy, w, h), xyxy).max() >= 0.5:
            continue
        out.negatives.append(window(grid, gx, gy).astype(np.float32).reshape(-1))


@dataclass(frozen=True)
class Stage1Result:
    """The stage-I filter, the active sizes and how many positive windows each size had.

    Attributes:
        filter: (8, 8) float32.
        size_indices: (K,) int32 active sizes, ascending.
        positives_per_size: (36,) int64 positive windows per size index (mirrored included).
        num_negatives: negative windows used.
    """

    filter: NDArray[np.float32]
    size_indices: NDArray[np.int32]
    positives_per_size: NDArray[np.int64]
    num_negatives: int


def train_stage1(
    images: Sequence[tuple[NDArray[np.uint8], NDArray[np.float32]]], *, color: ColorSpace,
    seed: int = 0, negatives_per_image: int = DEFAULT_NEGATIVES_PER_IMAGE,
    min_positives: int = DEFAULT_MIN_POSITIVES, c: float = STAGE1_C,
) -> Stage1Result:
    """Stage I on (RGB image, (N, 4) boxes) pairs at the training resolution.

    Positives: the 8 x 8 normed-gradient windows of every box at the quantised sizes near its
    size (log2 width and height each from ``int(log2 s - 0.5)`` to ``int(log2 s + 1.5)``, as
    OpenCV's trainer samples them), on the grid BING scores at run time (centred on the box,
    snapped to the grid), kept when the window's box has IoU >= 0.5 with the box, each also
    mirrored left-right. Negatives: windows at random sizes and grid positions with IoU < 0.5
    with every box (Cheng's trainer takes random crops resized to 8 x 8). One L2-regularised
    linear SVM (:mod:`.linear_svm`) on the 64-d features gives the filter; the active sizes are
    those with at least ``min_positives`` positives. ValueError with fewer than 2 active sizes
    or no negatives.
    """
    color = check_color(color)
    rng = np.random.default_rng(seed)
    data = _Stage1Data([], [], [])
    for rgb, xyxy in images:
        _stage1_samples(rgb, xyxy, color=color, rng=rng, negatives=negatives_per_image, out=data)
    counts = np.bincount(np.asarray(data.positive_sizes, np.int64), minlength=NUM_SIZES)
    active = np.flatnonzero(counts >= min_positives).astype(np.int32)
    if active.size < 2:
        raise ValueError(
            f"images_and_boxes: expected at least 2 sizes with >= {min_positives} positive "
            f"windows (min_positives), got {active.size}; positive windows per size: "
            f"{counts.tolist()}"
        )
    if not data.negatives:
        raise ValueError("images_and_boxes: expected images with background, got no negatives")
    x = np.concatenate([np.stack(data.positives), np.stack(data.negatives)]) / _FEATURE_SCALE
    y = np.concatenate([np.ones(len(data.positives)), -np.ones(len(data.negatives))])
    w, _ = fit_linear_svm(x, y, c=c)
    filt = (w / _FEATURE_SCALE).astype(np.float32).reshape(WINDOW, WINDOW)
    return Stage1Result(filt, active, counts, len(data.negatives))


def train_stage2(
    images: Sequence[tuple[NDArray[np.uint8], NDArray[np.float32]]], *, color: ColorSpace,
    filter: NDArray[np.float32], size_indices: NDArray[np.int32],
    per_size: int = DEFAULT_STAGE2_PER_SIZE, c: float = STAGE2_C,
) -> BingModel:
    """Stage II: the per-size calibration for a stage-I ``filter`` and ``size_indices``: BING's
    stage I runs on every image (``per_size`` windows per size), and per size a 1-d linear SVM
    on the stage-I scores, labelled by IoU >= 0.5 with a box, gives ``(weight, bias)``; a size
    with only negatives gets weight 0 and bias -1, which ranks it last."""
    k = int(size_indices.shape[0])
    uncalibrated = BingModel.create(color=color, filter=filter, size_indices=size_indices,
                                    calibration=np.tile([1.0, 0.0], (k, 1)))
    scores: list[list[NDArray[np.float32]]] = [[] for _ in range(k)]
    labels: list[list[NDArray[np.float64]]] = [[] for _ in range(k)]
    for rgb, xyxy in images:
        windows = stage1_windows(rgb, uncalibrated, per_size=per_size)
        boxes = from_opencv_inclusive(windows.corners.astype(np.float32))
        hit = np.zeros(len(boxes), bool)
        if len(xyxy) and len(boxes):
            hit = iou_matrix(boxes, xyxy).max(axis=1) >= 0.5
        for row in range(k):
            sel = windows.rows == row
            scores[row].append(windows.scores[sel])
            labels[row].append(np.where(hit[sel], 1.0, -1.0))
    all_scores = np.concatenate([s for per in scores for s in per])
    scale = float(np.abs(all_scores).max()) if all_scores.size else 1.0
    scale = scale if scale > 0 else 1.0
    calibration = np.tile([0.0, -1.0], (k, 1))
    for row in range(k):
        xs = np.concatenate(scores[row]).astype(np.float64)
        if xs.size == 0:
            continue
        w, b = fit_linear_svm((xs / scale)[:, None], np.concatenate(labels[row]), c=c)
        calibration[row] = (w[0] / scale, b)
    return BingModel.create(color=color, filter=filter, size_indices=size_indices,
                            calibration=calibration)


@dataclass(frozen=True)
class TrainingReport:
    """What one colour space's training used.

    Attributes:
        model: the trained model.
        stage1: the stage-I result (filter, sizes, sample counts).
    """

    model: BingModel
    stage1: Stage1Result
    files: dict[str, Path] = field(default_factory=dict)


def train_bing(
    items: Sequence[TrainingImage], *, colors: Sequence[ColorSpace] = ("maxbgr",),
    long_sides: Sequence[int] | None = DEFAULT_LONG_SIDES, seed: int = 0,
    negatives_per_image: int = DEFAULT_NEGATIVES_PER_IMAGE,
    min_positives: int = DEFAULT_MIN_POSITIVES, stage2_per_size: int = DEFAULT_STAGE2_PER_SIZE,
) -> list[TrainingReport]:
    """Train one BING model per colour space in ``colors`` on ``items`` (same seed for each),
    each image used at the working size of every longer side in ``long_sides`` (None: as is)."""
    if not items:
        raise ValueError("images_and_boxes: expected at least one training image, got none")
    for name, v, low in (("negatives_per_image", negatives_per_image, 0),
                         ("min_positives", min_positives, 1),
                         ("stage2_per_size", stage2_per_size, 1)):
        if int(v) != v or v < low:
            raise ValueError(f"{name}: expected an integer >= {low}, got {v!r}")
    images = load_training_images(items, long_sides=long_sides)
    reports = []
    for color in colors:
        s1 = train_stage1(images, color=color, seed=seed, negatives_per_image=negatives_per_image,
                          min_positives=min_positives)
        model = train_stage2(images, color=color, filter=s1.filter, size_indices=s1.size_indices,
                             per_size=stage2_per_size)
        reports.append(TrainingReport(model, s1))
    return reports


def train_bing_files(
    images_and_boxes: str | Path, out: str | Path, *, colors: Sequence[ColorSpace] = ("maxbgr",),
    long_sides: Sequence[int] | None = DEFAULT_LONG_SIDES, seed: int = 0,
    negatives_per_image: int = DEFAULT_NEGATIVES_PER_IMAGE,
    min_positives: int = DEFAULT_MIN_POSITIVES, stage2_per_size: int = DEFAULT_STAGE2_PER_SIZE,
) -> tuple[list[TrainingImage], list[TrainingReport]]:
    """:func:`train_bing` on the ``IMAGES_AND_BOXES`` list file ``images_and_boxes``
    (:func:`read_training_list`), each model saved into the folder ``out``
    (:func:`objchange.components.bing.model.save_model`: its files in its report's ``files``);
    returns (the training images, the reports)."""
    items = read_training_list(images_and_boxes)
    reports = train_bing(items, colors=colors, long_sides=long_sides, seed=seed,
                         negatives_per_image=negatives_per_image, min_positives=min_positives,
                         stage2_per_size=stage2_per_size)
    return items, [replace(r, files=save_model(r.model, out)) for r in reports]
