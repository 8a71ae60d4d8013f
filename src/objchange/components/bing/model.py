"""BING models in OpenCV's file format, and the window-size quantisation they index.

A model for one colour space (``<COLOR>``: ``MAXBGR``, ``HSV`` or ``I``) is three gzipped OpenCV
YAML files in one folder, named as ``cv2.saliency.ObjectnessBING`` names them, each one matrix
under the key ``ObjNessB2W8<COLOR>``: ``ObjNessB2W8<COLOR>.wS1.yml.gz`` (the stage-I filter,
8 x 8 float32), ``.idx.yml.gz`` (the active size indices, (K, 1) int32) and ``.wS2.yml.gz``
(the stage-II calibration, (K, 2) float32 rows ``(weight, bias)``). Sizes are quantised on a
log2 grid (:func:`size_of_index`).
"""

from __future__ import annotations

import gzip
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.io.atomic import write_bytes

ColorSpace = Literal["maxbgr", "hsv", "i"]
COLOR_SPACES: tuple[ColorSpace, ...] = get_args(ColorSpace)
#: A colour space, or "all": the three together.
ColorChoice = Literal["maxbgr", "hsv", "i", "all"]
COLOR_CHOICES: tuple[ColorChoice, ...] = (*COLOR_SPACES, "all")

BASE = 2
WINDOW = 8
MIN_T = 4
MAX_T = 9
NUM_T = MAX_T - MIN_T + 1
NUM_SIZES = NUM_T * NUM_T

_OPENCV_COLOR = {"maxbgr": "MAXBGR", "hsv": "HSV", "i": "I"}
_PARTS = ("wS1", "idx", "wS2")


def check_color(color: str, *, name: str = "color") -> ColorSpace:
    """``color`` as a :data:`ColorSpace`; ValueError listing the valid ones otherwise."""
    if color not in COLOR_SPACES:
        raise ValueError(f"{name}: expected one of {list(COLOR_SPACES)}, got {color!r}")
    return color


def model_stem(color: ColorSpace) -> str:
    """OpenCV's model name for ``color``, e.g. ``ObjNessB2W8MAXBGR``."""
    return f"ObjNessB{BASE}W{WINDOW}{_OPENCV_COLOR[check_color(color)]}"


def model_files(directory: str | Path, color: ColorSpace) -> dict[str, Path]:
    """The three file paths of the ``color`` model in ``directory``, keyed wS1 / idx / wS2."""
    stem = model_stem(color)
    return {part: Path(directory) / f"{stem}.{part}.yml.gz" for part in _PARTS}


def size_of_index(index: int) -> tuple[int, int]:
    """(width, height) in pixels of quantised size ``index`` in ``[0, 36)``: ``2**(r % 6 + 4)``
    wide and ``2**(r // 6 + 4)`` high, 16 ... 512 pixels per side (OpenCV's ``_minT = 4``,
    ``_maxT = 9``, ``_numT = 6``)."""
    if not 0 <= index < NUM_SIZES:
        raise ValueError(f"index: expected a size index in [0, {NUM_SIZES}), got {index}")
    return BASE ** (index % NUM_T + MIN_T), BASE ** (index // NUM_T + MIN_T)


def index_of_size(log_width: int, log_height: int) -> int:
    """Size index of a ``2**log_width`` x ``2**log_height`` window (logs in [4, 9])."""
    for name, v in (("log_width", log_width), ("log_height", log_height)):
        if not MIN_T <= v <= MAX_T:
            raise ValueError(f"{name}: expected an integer in [{MIN_T}, {MAX_T}], got {v}")
    return (log_height - MIN_T) * NUM_T + (log_width - MIN_T)


@dataclass(frozen=True, eq=False)
class BingModel:
    """A BING model for one colour space.

    Attributes:
        color: the colour space the normed gradients are computed in.
        filter: (8, 8) float32 stage-I linear filter over normed gradients (row-major window).
        size_indices: (K,) int32 active quantised sizes (see :func:`size_of_index`), K >= 2.
        calibration: (K, 2) float32 stage-II ``(weight, bias)`` per active size.
    """

    color: ColorSpace
    filter: NDArray[np.float32]
    size_indices: NDArray[np.int32]
    calibration: NDArray[np.float32]

    def __post_init__(self) -> None:
        check_color(self.color)
        if self.filter.dtype != np.float32 or self.filter.shape != (WINDOW, WINDOW):
            raise ValueError(
                f"filter: expected float32 ({WINDOW}, {WINDOW}), got "
                f"{self.filter.dtype} {self.filter.shape}"
            )
        if not np.isfinite(self.filter).all():
            raise ValueError("filter: expected finite values, got NaN or inf")
        k = self.size_indices.shape[0] if self.size_indices.ndim == 1 else -1
        if self.size_indices.dtype != np.int32 or k < 2:
            raise ValueError(
                f"size_indices: expected int32 (K,) with K >= 2, got "
                f"{self.size_indices.dtype} {self.size_indices.shape}"
            )
        if self.size_indices.min() < 0 or self.size_indices.max() >= NUM_SIZES:
            raise ValueError(
                f"size_indices: expected values in [0, {NUM_SIZES}), got "
                f"{self.size_indices.tolist()}"
            )
        if self.calibration.dtype != np.float32 or self.calibration.shape != (k, 2):
            raise ValueError(
                f"calibration: expected float32 ({k}, 2), got "
                f"{self.calibration.dtype} {self.calibration.shape}"
            )
        if not np.isfinite(self.calibration).all():
            raise ValueError("calibration: expected finite values, got NaN or inf")
        for arr in (self.filter, self.size_indices, self.calibration):
            arr.flags.writeable = False

    @classmethod
    def create(
        cls, *, color: ColorSpace, filter: ArrayLike, size_indices: ArrayLike,
        calibration: ArrayLike,
    ) -> BingModel:
        """A model from array-likes (copied and cast to the stored dtypes)."""
        return cls(
            check_color(color),
            np.array(filter, dtype=np.float32).reshape(WINDOW, WINDOW),
            np.array(size_indices, dtype=np.int32).reshape(-1),
            np.array(calibration, dtype=np.float32).reshape(-1, 2),
        )


def packaged_model_dir() -> Path:
    """The folder of the BING model shipped in the package (``objchange/data/bing``)."""
    return Path(str(resources.files("objchange") / "data" / "bing"))


def _read_matrix(path: Path, key: str) -> NDArray[np.generic]:
    import cv2

    if not path.is_file():
        raise FileNotFoundError(f"model_dir: no BING model file {path}")
    try:
        text = gzip.decompress(path.read_bytes()).decode("utf-8")
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise ValueError(f"model_dir: cannot read {path} as gzipped OpenCV YAML ({exc})") from exc
    fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    try:
        node = fs.getNode(key)
        mat = None if node.empty() else node.mat()
    finally:
        fs.release()
    if mat is None:
        raise ValueError(f"model_dir: expected a matrix named {key!r} in {path}, found none")
    return np.asarray(mat)


def load_model(directory: str | Path, color: ColorSpace) -> BingModel:
    """Read the ``color`` model from ``directory`` (OpenCV's ``ObjNessB2W8<COLOR>.*.yml.gz``)."""
    color = check_color(color)
    folder = Path(directory)
    if not folder.is_dir():
        raise FileNotFoundError(f"model_dir: no such folder: {folder}")
    stem = model_stem(color)
    files = model_files(folder, color)
    w1 = _read_matrix(files["wS1"], stem)
    idx = _read_matrix(files["idx"], stem)
    w2 = _read_matrix(files["wS2"], stem)
    if w1.shape != (WINDOW, WINDOW) or w1.dtype != np.float32:
        raise ValueError(
            f"model_dir: expected an 8 x 8 float32 filter in {files['wS1']}, got "
            f"{w1.dtype} {w1.shape}"
        )
    if idx.dtype != np.int32 or idx.ndim != 2 or 1 not in idx.shape:
        raise ValueError(
            f"model_dir: expected a (K, 1) int32 size index in {files['idx']}, got "
            f"{idx.dtype} {idx.shape}"
        )
    if w2.dtype != np.float32 or w2.shape != (idx.size, 2):
        raise ValueError(
            f"model_dir: expected a ({idx.size}, 2) float32 calibration in {files['wS2']}, got "
            f"{w2.dtype} {w2.shape}"
        )
    return BingModel.create(color=color, filter=w1, size_indices=idx.reshape(-1), calibration=w2)


def available_colors(directory: str | Path) -> tuple[ColorSpace, ...]:
    """The colour spaces whose three model files all exist in ``directory``."""
    return tuple(c for c in COLOR_SPACES
                 if all(p.is_file() for p in model_files(directory, c).values()))


def _yaml_matrix(key: str, mat: NDArray[np.int32] | NDArray[np.float32]) -> bytes:
    import cv2

    fs = cv2.FileStorage(".yml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write(key, mat)
    text: str = fs.releaseAndGetString()
    return gzip.compress(text.encode("utf-8"), mtime=0)


def save_model(model: BingModel, directory: str | Path) -> dict[str, Path]:
    """Write ``model`` to ``directory`` in OpenCV's format (atomically, byte-reproducibly).

    Returns the three written paths keyed wS1 / idx / wS2.
    """
    stem = model_stem(model.color)
    files = model_files(directory, model.color)
    mats: dict[str, NDArray[np.int32] | NDArray[np.float32]] = {
        "wS1": np.ascontiguousarray(model.filter),
        "idx": np.ascontiguousarray(model.size_indices.reshape(-1, 1)),
        "wS2": np.ascontiguousarray(model.calibration),
    }
    for part, path in files.items():
        write_bytes(path, _yaml_matrix(stem, mats[part]))
    return files
