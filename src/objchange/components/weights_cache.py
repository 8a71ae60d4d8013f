"""VGG-16 weights kept in the user's cache as one flat float32 ``.npy``, so that a run reads
them without importing or parsing the file format they came in (``onnx`` alone takes longer to
import than the weights take to read).

The file is ``$XDG_CACHE_HOME/objchange/weights/vgg16-<sha256 of the source>-<preprocessing>.npy``:
the 13 kernels then the 13 biases, each flattened in :data:`~objchange.components.backbone.
VGG16_CONVS` order, written atomically the first time a source is read. The values are the
source's float32 values, so a network built from either gives bit-identical results. The cache
only saves time: a folder that cannot be written, or a file of the wrong size or dtype, means
reading the source as before.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from objchange.components.layers import VGG16_CONVS
from objchange.core.user_dirs import cache_home

if TYPE_CHECKING:
    from objchange.components.backbone import VGG16Weights

#: Float32 values of VGG-16's 13 kernels and biases, in order.
VGG16_VALUES = sum(cout * cin * 9 + cout for _, cin, cout in VGG16_CONVS)


def cache_folder() -> Path:
    """Where converted weights are kept: ``$XDG_CACHE_HOME/objchange/weights``."""
    return cache_home() / "objchange" / "weights"


def flatten(weights: VGG16Weights) -> NDArray[np.float32]:
    """The kernels then the biases, flattened and concatenated (:data:`VGG16_VALUES` values)."""
    parts = [np.ravel(k) for k in weights.kernels] + [np.ravel(b) for b in weights.biases]
    return np.concatenate(parts).astype(np.float32, copy=False)


def unflatten(values: NDArray[np.float32], preprocessing: str, source: str) -> VGG16Weights:
    """The inverse of :func:`flatten` (views into ``values``, no copy)."""
    from objchange.components.backbone import VGG16Weights

    if values.shape != (VGG16_VALUES,) or values.dtype != np.float32:
        raise ValueError(f"values: expected ({VGG16_VALUES},) float32, got {values.shape} "
                         f"{values.dtype}")
    kernels, biases, at = [], [], 0
    for _, cin, cout in VGG16_CONVS:
        kernels.append(values[at:at + cout * cin * 9].reshape(cout, cin, 3, 3))
        at += cout * cin * 9
    for _, _, cout in VGG16_CONVS:
        biases.append(values[at:at + cout])
        at += cout
    return VGG16Weights(tuple(kernels), tuple(biases), preprocessing, source)  # type: ignore[arg-type]


def _read_cached(path: Path) -> NDArray[np.float32] | None:
    try:
        values = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    ok = values.shape == (VGG16_VALUES,) and values.dtype == np.float32
    return values if ok else None


def cached_vgg16_weights(path: str | Path) -> VGG16Weights:
    """:func:`~objchange.components.backbone.read_vgg16_weights` of ``path``, from the cache
    when the source (by sha256) was read before; the first read fills the cache. The arrays of a
    cached read are views of one array read from the file."""
    from objchange.components.backbone import read_vgg16_weights
    from objchange.io.atomic import npy_bytes, write_bytes
    from objchange.io.weights import sha256_of

    source = Path(path)
    digest = sha256_of(source)
    folder = cache_folder()
    for known in folder.glob(f"vgg16-{digest}-*.npy") if folder.is_dir() else ():
        preprocessing = known.stem.rsplit("-", 1)[1]
        values = _read_cached(known)
        if values is not None:
            try:
                return unflatten(values, preprocessing, str(source))
            except ValueError:
                break
    weights = read_vgg16_weights(source)
    with contextlib.suppress(OSError):
        write_bytes(folder / f"vgg16-{digest}-{weights.preprocessing}.npy",
                    npy_bytes(flatten(weights)))
    return weights
