"""A real-image change benchmark: real object cut-outs pasted into real pairs of views.

Each pair starts from two real views of the same place (a stereo pair, or frames t and t + k of
a drive). *New objects* (Penn-Fudan pedestrians with their instance masks,
:func:`load_penn_fudan`) are pasted into the query only: they are the changes, each change box
the tight box of the pasted pixels. *Distractors* are pasted into both views at the same place
(no change). Sizes follow a ground plane (:class:`GroundPlane`), places a stereo disparity
(:class:`Background`), edges are feathered (:func:`scaled_cutout`). Everything is drawn from
``numpy.random.default_rng(SeedSequence([seed, index]))`` for the pair at ``index``: the same
seed gives the same benchmark, byte for byte.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import read_image, read_labels
from objchange.io.atomic import write_bytes
from objchange.io.image_files import encode_image
from objchange.io.manifest import Manifest, pair_record, relative_posix, write_manifest
from objchange.io.paths import safe_names

#: Pedestrian height over camera height for KITTI (1.7 m / 1.65 m).
KITTI_PERSON_RATIO = 1.7 / 1.65
#: Stereo baseline over camera height for KITTI (0.54 m / 1.65 m).
KITTI_DISPARITY_RATIO = 0.54 / 1.65
DEFAULT_HORIZON_FRACTION = 0.5
#: The most new objects, and the most distractors, one pair may ask for: each object is tried at
#: up to ``max_tries`` places, so the time grows with the count, and a few dozen objects of
#: ``min_height`` already cover an image without overlapping.
MAX_OBJECTS = 100
#: The largest feather sigma (pixels): the Gaussian kernel spans about 8 sigma, so beyond this
#: the blur is wider than the tallest cut-outs (and OpenCV refuses sigmas near 1e9).
MAX_FEATHER = 64.0


@dataclass(frozen=True, eq=False)
class Cutout:
    """A real object cut out of a photo.

    Attributes:
        image: (h, w, 3) uint8 RGB crop of the mask's tight box.
        mask: (h, w) bool instance mask (True = object); touches all four crop borders.
        name: where it came from, e.g. ``"FudanPed00001.png#1"``.
    """

    image: NDArray[np.uint8]
    mask: NDArray[np.bool_]
    name: str

    def __post_init__(self) -> None:
        if self.image.dtype != np.uint8 or self.image.ndim != 3 or self.image.shape[2] != 3:
            raise ValueError(f"image: expected (h, w, 3) uint8, got {self.image.dtype} "
                             f"{self.image.shape}")
        if self.mask.dtype != np.bool_ or self.mask.shape != self.image.shape[:2]:
            raise ValueError(f"mask: expected bool {self.image.shape[:2]}, got {self.mask.dtype} "
                             f"{self.mask.shape}")
        if not self.mask.any():
            raise ValueError(f"mask: expected at least one object pixel in {self.name}")


def crop_cutout(image: NDArray[np.uint8], mask: NDArray[np.bool_], name: str) -> Cutout:
    """The cut-out of ``mask`` (H, W) bool in ``image`` (H, W, 3): both cropped to its tight box."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if rows.size == 0:
        raise ValueError(f"mask: expected at least one object pixel in {name}")
    sl = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    return Cutout(np.ascontiguousarray(image[sl]), np.ascontiguousarray(mask[sl]), name)


def read_added_objects(path: Path) -> set[tuple[str, int]]:
    """(image file name, object index) pairs of Penn-Fudan's ``added-object-list.txt``.

    The file lists the small, heavily occluded pedestrians labelled only in the data set's later
    release (lines ``FudanPed00004.png<TAB>2``; ``#`` starts a comment).
    """
    out: set[tuple[str, int]] = set()
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        parts = text.split()
        if len(parts) != 2 or not parts[1].isdigit():
            raise ValueError(f"{path} line {number}: expected 'image name<TAB>object index', "
                             f"got {line!r}")
        out.add((parts[0], int(parts[1])))
    return out


def load_penn_fudan(
    root: str | Path, *, names: Sequence[str] = (), skip_added: bool = True,
    min_height: int = 100, skip_truncated: bool = True,
) -> list[Cutout]:
    """Pedestrian cut-outs of the Penn-Fudan data set at ``root``.

    Layout: ``PNGImages/<name>.png`` and ``PedMasks/<name>_mask.png`` (pixel value k marks
    pedestrian k), optionally ``added-object-list.txt``. Skipped: with ``skip_added`` the
    pedestrians listed in ``added-object-list.txt`` (small or heavily occluded: poor cut-outs);
    with ``skip_truncated`` those whose mask touches the photo's border (cut off by the frame);
    those under ``min_height`` pixels (they would be enlarged). ``names`` (image stems) limits the
    photos read. Returns cut-outs sorted by photo name, then object index.
    """
    base = Path(root)
    images_dir, masks_dir = base / "PNGImages", base / "PedMasks"
    for d in (images_dir, masks_dir):
        if not d.is_dir():
            raise FileNotFoundError(f"root: expected {d.name}/ in {base}")
    added_file = base / "added-object-list.txt"
    added = read_added_objects(added_file) if skip_added and added_file.is_file() else set()
    stems = list(names) or sorted(p.stem for p in images_dir.glob("*.png"))
    cutouts: list[Cutout] = []
    for stem in stems:
        image = read_image(images_dir / f"{stem}.png", name="cut-out photo")
        mask_path = masks_dir / f"{stem}_mask.png"
        if not mask_path.is_file():
            raise FileNotFoundError(f"root: no mask {mask_path} for {stem}.png")
        labels = read_labels(mask_path, name="cut-out mask")
        if labels.shape != image.shape[:2]:
            raise ValueError(f"{mask_path}: expected the photo's size {image.shape[:2]}, got "
                             f"{labels.shape}")
        for k in (int(v) for v in np.unique(labels) if v > 0):
            if (f"{stem}.png", k) in added:
                continue
            mask = labels == k
            if skip_truncated and (mask[0].any() or mask[-1].any() or mask[:, 0].any()
                                   or mask[:, -1].any()):
                continue
            cut = crop_cutout(image, mask, f"{stem}.png#{k}")
            if cut.mask.shape[0] >= min_height:
                cutouts.append(cut)
    return cutouts


@dataclass(frozen=True)
class GroundPlane:
    """``height_px = k * (y_foot - horizon_y)``: an object whose foot point is at row ``y_foot``.

    For a level camera at height ``h_cam``, an object of height ``H`` at distance ``d`` has its
    foot at ``horizon_y + f h_cam / d`` and height ``f H / d``, so ``k = H / h_cam``; the default
    suits KITTI (camera 1.65 m above the road, pedestrians 1.7 m tall). A cut-out is resized
    (aspect kept) so that its mask's tight box is ``round(height_px)`` rows, its bottom row on
    ``y_foot``.
    """

    horizon_y: float
    k: float = KITTI_PERSON_RATIO

    def __post_init__(self) -> None:
        if not np.isfinite(self.horizon_y):
            raise ValueError(f"horizon_y: expected a finite row, got {self.horizon_y!r}")
        if not (np.isfinite(self.k) and self.k > 0):
            raise ValueError(f"k: expected a positive number, got {self.k!r}")

    def height_at(self, y_foot: float) -> float:
        """Pixel height of an object whose foot is on row ``y_foot`` (0 at or above the horizon)."""
        return max(0.0, self.k * (y_foot - self.horizon_y))

    def foot_for(self, height: float) -> float:
        """The foot row at which an object is ``height`` pixels tall."""
        return self.horizon_y + height / self.k


def _check_feather(feather: float) -> None:
    if not (np.isfinite(feather) and 0 <= feather <= MAX_FEATHER):
        raise ValueError(f"feather: expected a sigma in [0, {MAX_FEATHER:g}] pixels, got "
                         f"{feather!r}")


def scaled_cutout(cutout: Cutout, height: int, *, feather: float = 1.0, flip: bool = False,
                  gray: bool = False) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The cut-out resized to ``height`` rows (aspect kept): (h, w, 3) float32 colours and the
    (h, w) float32 feathered alpha.

    The mask, resized with area averaging and thresholded at 0.5, is feathered inwards: ``alpha =
    mask * blur(mask, sigma=feather)``, soft along the edge, 1 inside and exactly 0 outside (no
    pixel outside the object changes when composited as ``round(alpha * object + (1 - alpha) *
    background)``). ``gray`` converts the colours to ITU-R 601 luma (for gray backgrounds, so that
    colour alone does not give a pasted object away).
    """
    import cv2

    if int(height) != height or height < 2:
        raise ValueError(f"height: expected an integer >= 2, got {height!r}")
    _check_feather(feather)
    src_h, src_w = cutout.mask.shape
    width = max(1, round(src_w * height / src_h))
    size = (width, int(height))
    image = cutout.image
    if gray:
        image = np.repeat(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)[:, :, None], 3, axis=2)
    interp = cv2.INTER_AREA if height < src_h else cv2.INTER_LINEAR
    colour = cv2.resize(image.astype(np.float32), size, interpolation=interp)
    soft = cv2.resize(cutout.mask.astype(np.float32), size, interpolation=interp)
    binary = (soft >= 0.5).astype(np.float32)
    alpha = binary
    if feather > 0:
        alpha = binary * cv2.GaussianBlur(binary, (0, 0), sigmaX=float(feather),
                                          borderType=cv2.BORDER_CONSTANT)
    if flip:
        colour, alpha = colour[:, ::-1], alpha[:, ::-1]
    return np.ascontiguousarray(colour, np.float32), np.ascontiguousarray(alpha, np.float32)


def alpha_box(alpha: NDArray[np.float32], *, x: int, y: int) -> NDArray[np.float32]:
    """(4,) float32 xyxy tight box of the pixels with alpha > 0 of an (h, w) alpha placed with its
    top-left at ``(x, y)``."""
    rows, cols = np.flatnonzero((alpha > 0).any(1)), np.flatnonzero((alpha > 0).any(0))
    if rows.size == 0:
        raise ValueError("alpha: expected at least one pixel with alpha > 0")
    return np.array([x + cols[0], y + rows[0], x + cols[-1] + 1, y + rows[-1] + 1], np.float32)


def composite(background: NDArray[np.uint8], colour: NDArray[np.float32],
              alpha: NDArray[np.float32], *, x: int, y: int) -> NDArray[np.uint8]:
    """A copy of ``background`` (H, W, 3) with ``colour`` (h, w, 3) alpha-blended by ``alpha``
    (h, w) at top-left ``(x, y)``, which must fit inside; pixels with alpha 0 are kept exactly."""
    h, w = alpha.shape
    big_h, big_w = background.shape[:2]
    if x < 0 or y < 0 or x + w > big_w or y + h > big_h:
        raise ValueError(f"x, y: expected a {w} x {h} object inside the {big_w} x {big_h} "
                         f"image, got top-left ({x}, {y})")
    out = background.copy()
    region = out[y:y + h, x:x + w].astype(np.float32)
    a = alpha[:, :, None]
    blended = np.clip(np.rint(a * colour + (1 - a) * region), 0, 255).astype(np.uint8)
    out[y:y + h, x:x + w] = np.where(a > 0, blended, out[y:y + h, x:x + w])
    return out


def is_gray(image: NDArray[np.uint8]) -> bool:
    """True when all three channels of an (H, W, 3) image are equal."""
    return bool((image[..., 0] == image[..., 1]).all() and (image[..., 1] == image[..., 2]).all())


@dataclass(frozen=True)
class SynthOptions:
    """How objects are drawn and pasted.

    Attributes:
        new_objects: (min, max) new objects per pair, inclusive.
        distractors: (min, max) distractors per pair, inclusive.
        k: object height over camera height (:class:`GroundPlane`).
        horizon_fraction: horizon row as a fraction of the image height, when a pair gives none.
        min_height, max_height: pixel heights of pasted objects (max ``None``: as tall as the
            ground plane allows inside the image).
        feather: alpha edge blur sigma in pixels (0: hard edges).
        max_tries: placement attempts per object before it is left out.
    """

    new_objects: tuple[int, int] = (1, 2)
    distractors: tuple[int, int] = (1, 2)
    k: float = KITTI_PERSON_RATIO
    horizon_fraction: float = DEFAULT_HORIZON_FRACTION
    min_height: int = 48
    max_height: int | None = None
    feather: float = 1.0
    max_tries: int = 100

    def __post_init__(self) -> None:
        for name, (lo, hi), least in (("new_objects", self.new_objects, 1),
                                      ("distractors", self.distractors, 0)):
            if not (least <= lo <= hi <= MAX_OBJECTS):
                raise ValueError(f"{name}: expected {least} <= min <= max <= {MAX_OBJECTS}, "
                                 f"got {(lo, hi)}")
        _check_feather(self.feather)
        if not 0 <= self.horizon_fraction < 1:
            raise ValueError(f"horizon_fraction: expected a value in [0, 1), got "
                             f"{self.horizon_fraction}")
        if self.min_height < 2 or (self.max_height is not None
                                   and self.max_height < self.min_height):
            raise ValueError(f"min_height, max_height: expected 2 <= min <= max, got "
                             f"{self.min_height}, {self.max_height}")


@dataclass(frozen=True, eq=False)
class SynthPair:
    """One generated pair.

    Attributes:
        reference, query: (H, W, 3) uint8 images.
        changes: (K, 4) float32 boxes of the new objects in query pixels (K >= 1).
        distractors_reference, distractors_query: (D, 4) float32 distractor boxes in each view.
        objects: one record per pasted object (kind, cut-out name, boxes, foot row, height).
    """

    reference: NDArray[np.uint8]
    query: NDArray[np.uint8]
    changes: NDArray[np.float32]
    distractors_reference: NDArray[np.float32]
    distractors_query: NDArray[np.float32]
    objects: tuple[Mapping[str, Any], ...] = field(default_factory=tuple)


def _overlaps(box: NDArray[np.float32], others: list[NDArray[np.float32]]) -> bool:
    return any(min(box[2], o[2]) > max(box[0], o[0]) and min(box[3], o[3]) > max(box[1], o[1])
               for o in others)


def synthesize_pair(
    reference: NDArray[np.uint8], query: NDArray[np.uint8], cutouts: Sequence[Cutout], *,
    rng: np.random.Generator, options: SynthOptions = SynthOptions(),
    horizon_y: float | None = None, disparity_ratio: float = 0.0,
) -> SynthPair:
    """Paste new objects into ``query`` and distractors into both views (see :class:`Background`
    for ``horizon_y`` and ``disparity_ratio``).

    Objects do not overlap one another in either view. Raises ValueError when not one new object
    fits (e.g. an image too small for ``min_height``).
    """
    if reference.shape != query.shape or reference.ndim != 3 or reference.shape[2] != 3:
        raise ValueError(f"reference, query: expected RGB images of one size, got "
                         f"{reference.shape} and {query.shape}")
    if not cutouts:
        raise ValueError("cutouts: expected at least one cut-out, got none")
    big_h, big_w = query.shape[:2]
    plane = GroundPlane(big_h * options.horizon_fraction if horizon_y is None else horizon_y,
                        options.k)
    gray = is_gray(reference) and is_gray(query)
    tallest = min(plane.height_at(big_h), options.max_height or np.inf)
    n_new = int(rng.integers(options.new_objects[0], options.new_objects[1] + 1))
    n_dis = int(rng.integers(options.distractors[0], options.distractors[1] + 1))
    ref_img, qry_img = reference.copy(), query.copy()
    placed_ref: list[NDArray[np.float32]] = []
    placed_qry: list[NDArray[np.float32]] = []
    changes: list[NDArray[np.float32]] = []
    d_ref: list[NDArray[np.float32]] = []
    d_qry: list[NDArray[np.float32]] = []
    objects: list[dict[str, Any]] = []
    kinds = ["new"] * n_new + ["distractor"] * n_dis
    for kind in kinds if tallest >= options.min_height else []:
        for _ in range(options.max_tries):
            cut = cutouts[int(rng.integers(len(cutouts)))]
            height = int(rng.integers(options.min_height, int(np.floor(tallest)) + 1))
            foot = plane.foot_for(height)
            colour, alpha = scaled_cutout(cut, height, feather=options.feather,
                                          flip=bool(rng.integers(2)), gray=gray)
            top = round(foot) - height
            shift = round(disparity_ratio * (foot - plane.horizon_y)) \
                if kind == "distractor" else 0
            lo, hi = max(0, shift), big_w - alpha.shape[1] + min(0, shift)
            if top < 0 or top + height > big_h or hi < lo:
                continue
            x = int(rng.integers(lo, hi + 1))
            box_q = alpha_box(alpha, x=x - shift, y=top)
            box_r = alpha_box(alpha, x=x, y=top)
            if _overlaps(box_q, placed_qry) or (kind == "distractor"
                                                and _overlaps(box_r, placed_ref)):
                continue
            qry_img = composite(qry_img, colour, alpha, x=x - shift, y=top)
            placed_qry.append(box_q)
            record: dict[str, Any] = {"kind": kind, "cutout": cut.name, "height_px": height,
                                      "foot_y": round(foot, 3), "query_box": box_q.tolist()}
            if kind == "new":
                changes.append(box_q)
            else:
                ref_img = composite(ref_img, colour, alpha, x=x, y=top)
                placed_ref.append(box_r)
                d_ref.append(box_r)
                d_qry.append(box_q)
                record["reference_box"] = box_r.tolist()
            objects.append(record)
            break
    if not changes:
        raise ValueError(f"options: no new object of at least min_height={options.min_height} px "
                         f"fits a {big_w} x {big_h} image with the horizon at row "
                         f"{plane.horizon_y:.1f}")

    def stack(boxes: list[NDArray[np.float32]]) -> NDArray[np.float32]:
        return np.array(boxes, np.float32).reshape(-1, 4)

    return SynthPair(ref_img, qry_img, stack(changes), stack(d_ref), stack(d_qry),
                     tuple(objects))


@dataclass(frozen=True)
class Background:
    """A real pair of views of one place to paste into.

    ``horizon_y``: the horizon's row (None: ``options.horizon_fraction`` of the height).
    ``disparity_ratio``: the stereo baseline ``B`` over the camera height (KITTI: 0.54 / 1.65).
    An object on the ground has disparity ``(B / h_cam) (y_foot - horizon_y)``, so a distractor
    at column ``x`` in the reference (left view) is pasted at ``x - disparity`` in the query
    (right view). With 0 (t / t + k frames) it is pasted at the same place in both views, an
    approximation: a real static object would also grow and move outwards with the motion.
    """

    id: str
    reference: Path
    query: Path
    horizon_y: float | None = None
    disparity_ratio: float = 0.0


def _number(extra: Mapping[str, Any], key: str, default: float | None, pair_id: str
            ) -> float | None:
    value = extra.get(key, default)
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
        raise ValueError(f"backgrounds: pair {pair_id!r}: expected a number for {key!r}, got "
                         f"{value!r}")
    return None if value is None else float(value)


def backgrounds_of(manifest: Manifest, *, disparity_ratio: float = 0.0) -> list[Background]:
    """The backgrounds of a pair manifest's pairs (their changes are ignored): local image files
    (the benchmark records paths relative to its folder), each pair's optional ``horizon_y``
    and ``disparity_ratio`` keys overriding the default (``disparity_ratio``; the horizon
    default is :class:`SynthOptions`'). ValueError naming ``backgrounds`` otherwise."""
    backgrounds = []
    for pair in manifest.pairs:
        if not isinstance(pair.reference, Path) or not isinstance(pair.query, Path):
            raise ValueError(f"backgrounds: pair {pair.id!r}: expected local image files (the "
                             f"benchmark records paths relative to its folder), got "
                             f"{pair.reference} and {pair.query}")
        ratio = _number(pair.extra, "disparity_ratio", disparity_ratio, pair.id)
        backgrounds.append(Background(
            pair.id, pair.reference, pair.query,
            horizon_y=_number(pair.extra, "horizon_y", None, pair.id),
            disparity_ratio=0.0 if ratio is None else ratio,
        ))
    return backgrounds


def build_benchmark(
    backgrounds: Sequence[Background], cutouts: Sequence[Cutout], out: str | Path, *,
    seed: int = 0, options: SynthOptions = SynthOptions(),
) -> Path:
    """Generate one pair per background into folder ``out``: ``images/<name>_reference.png``,
    ``images/<name>_query.png`` (``<name>``: the id made a safe file name,
    :mod:`objchange.io.paths`) and ``manifest.json`` (returned). Pair ``i`` draws from
    ``SeedSequence([seed, i])``. Extra manifest keys per pair: ``distractors`` (query boxes),
    ``distractors_reference``, ``objects``, ``background`` (the source views) and ``seed``."""
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    ids = [b.id for b in backgrounds]
    if len(set(ids)) != len(ids):
        raise ValueError("backgrounds: expected unique ids")
    out_dir = Path(out)
    manifest_path = out_dir / "manifest.json"
    names = safe_names(ids)
    records = []
    for index, bg in enumerate(backgrounds):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), index]))
        pair = synthesize_pair(read_image(bg.reference, name="reference"),
                               read_image(bg.query, name="query"), cutouts, rng=rng,
                               options=options, horizon_y=bg.horizon_y,
                               disparity_ratio=bg.disparity_ratio)
        stem = out_dir / "images" / names[bg.id]
        ref_path = write_bytes(stem.with_name(f"{stem.name}_reference.png"),
                               encode_image(pair.reference))
        qry_path = write_bytes(stem.with_name(f"{stem.name}_query.png"), encode_image(pair.query))
        records.append(pair_record(
            bg.id, ref_path, qry_path, pair.changes, base=out_dir,
            distractors=pair.distractors_query.tolist(),
            distractors_reference=pair.distractors_reference.tolist(),
            objects=list(pair.objects),
            background={"reference": relative_posix(bg.reference, out_dir),
                        "query": relative_posix(bg.query, out_dir)},
            seed=[int(seed), index],
        ))
    return write_manifest(manifest_path, records)
