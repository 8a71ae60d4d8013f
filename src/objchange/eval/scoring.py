"""Scoring LOC grids written to disk (``DIR/<pair file name>.npy``) against a manifest's ground
truth, the pixel-level metrics from pixel-level maps where a method has them, and the
change objects beside the grids (``DIR/<pair file name>.json``, when there)."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format
from numpy.typing import NDArray

from objchange.changes import Changes, changes_from_json
from objchange.core.image import image_size
from objchange.eval.ground_truth import cell_truth, pixel_truth
from objchange.eval.metrics import MeanAP, Metrics
from objchange.eval.objects import ObjectScores
from objchange.eval.pixel import CellPixels, PixelF1, map_counts
from objchange.io.jsonfile import read_json
from objchange.io.manifest import Manifest

#: A pair's (h, w) change cells and valid cells (None: all valid), as :func:`cell_truth` gives.
CellTruth = tuple[NDArray[np.bool_], NDArray[np.bool_] | None]

#: The first bytes of every .npy file.
NPY_MAGIC = b"\x93NUMPY"


def _npy_header(path: Path, pair_id: str) -> tuple[tuple[int, ...], np.dtype[Any], int]:
    """(shape, dtype, bytes of data after the header) of the ``.npy`` file ``path``, read from
    its header only."""
    with path.open("rb") as fh:
        magic = fh.read(6)
        if magic[:4] == b"PK\x03\x04":
            raise ValueError(f"pair {pair_id!r}: {path} is a .npz archive (numpy.savez), "
                             "expected one .npy array (numpy.save)")
        if magic != NPY_MAGIC:
            raise ValueError(f"pair {pair_id!r}: {path} is not a .npy file (numpy.save format: "
                             f"it starts with {magic!r}, expected {NPY_MAGIC!r})")
        fh.seek(0)
        try:
            version = npy_format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = npy_format.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = npy_format.read_array_header_2_0(fh)
            else:
                raise ValueError(f"expected .npy format version 1.0 or 2.0, got {version}")
        except (ValueError, OSError, EOFError) as exc:
            raise ValueError(f"pair {pair_id!r}: cannot read {path} as .npy ({exc})") from exc
        data = os.fstat(fh.fileno()).st_size - fh.tell()
    return tuple(shape), np.dtype(dtype), data


def load_prediction(path: Path, pair_id: str, *, max_shape: tuple[int, int] | None = None
                    ) -> NDArray[np.float64]:
    """A pair's (h, w) LOC grid from the ``.npy`` file ``path`` (``numpy.save`` format); errors
    name the pair id. The header is checked before the array is read: two dimensions, a
    numeric dtype, the data it describes all in the file, and, with ``max_shape`` (the query
    image's (H, W) pixels), no more cells than pixels in either direction."""
    if not path.is_file():
        raise FileNotFoundError(f"pair {pair_id!r}: no LOC grid at {path}")
    shape, dtype, data = _npy_header(path, pair_id)
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"pair {pair_id!r}: expected a 2-D (h, w) LOC grid, got {shape}")
    if dtype.kind not in "iuf":
        raise ValueError(f"pair {pair_id!r}: expected a numeric LOC grid, got {dtype}")
    if max_shape is not None and (shape[0] > max_shape[0] or shape[1] > max_shape[1]):
        height, width = max_shape
        raise ValueError(f"pair {pair_id!r}: expected a LOC grid of at most {max_shape} cells, "
                         f"one per pixel of the {width} x {height} query image, got {shape} "
                         f"in {path}")
    needed = math.prod(shape) * dtype.itemsize
    if data < needed:
        raise ValueError(f"pair {pair_id!r}: {path} holds {data} bytes of data, its header says "
                         f"{shape} {dtype.str} = {needed} bytes (a truncated file)")
    try:
        grid = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise ValueError(f"pair {pair_id!r}: cannot read {path} as .npy ({exc})") from exc
    if not np.isfinite(grid).all():
        raise ValueError(f"pair {pair_id!r}: expected finite LOC values in {path}")
    return np.asarray(grid, dtype=np.float64)


def score_predictions(
    manifest: Manifest, predictions: Path, *, min_fraction: float = 0.0
) -> Metrics:
    """Metrics of the grids ``predictions/<pair file name>.npy`` over every pair of
    ``manifest`` (:attr:`objchange.io.manifest.Pair.file_name`: the id itself when it is a
    plain name): the cell protocol's and the pixel-level ones
    (:class:`objchange.eval.pixel.PixelF1`)."""
    return score_prediction_sets(manifest, {"": predictions}, min_fraction=min_fraction)[""]


def score_prediction_sets(
    manifest: Manifest, folders: Mapping[str, Path], *, min_fraction: float = 0.0,
    pixel_folders: Mapping[str, Path] | None = None,
) -> dict[str, Metrics]:
    """:func:`score_predictions` of several folders of grids (one per method, say), each pair's
    ground truth read, and made into cell truth and per-cell pixel counts, once for all of them
    (per grid shape). A name with a folder in ``pixel_folders`` has its pixel-level metrics from
    the (H, W) pixel-level maps there (``<pair file name>.npy``, of the query's size; every pair
    needs one)."""
    maps = dict(pixel_folders or {})
    unknown = sorted(set(maps) - set(folders))
    if unknown:
        raise ValueError(f"pixel_folders: expected names among {sorted(folders)}, got {unknown}")
    cells = {name: MeanAP() for name in folders}
    pixels = {name: PixelF1(source="loc_pixels" if name in maps else "loc")
              for name in folders}
    objects = {name: _object_scores(manifest, folder) for name, folder in folders.items()}
    for pair in manifest.pairs:
        truth = pixel_truth(pair)
        pixel_shape = (truth.change.shape[0], truth.change.shape[1])
        per_shape: dict[tuple[int, int], tuple[CellTruth, CellPixels]] = {}
        for name, folder in folders.items():
            loc = load_prediction(folder / f"{pair.file_name}.npy", pair.id,
                                  max_shape=pixel_shape)
            shape = (loc.shape[0], loc.shape[1])
            if shape not in per_shape:
                per_shape[shape] = (cell_truth(pair, truth, shape, min_fraction=min_fraction),
                                    CellPixels.of(truth.change, truth.valid, shape))
            cell, counted = per_shape[shape]
            cells[name].update(pair.id, loc, *cell)
            if name in maps:
                values = load_prediction(maps[name] / f"{pair.file_name}.npy", pair.id)
                if values.shape != truth.change.shape:
                    raise ValueError(f"pair {pair.id!r}: expected a pixel-level map of the "
                                     f"query's shape {truth.change.shape}, got {values.shape}")
                pixels[name].update_counts(pair.id, map_counts(values, truth.change,
                                                               truth.valid))
            else:
                pixels[name].update_cells(pair.id, loc, counted)
    out = {}
    for name in folders:
        metrics = cells[name].compute().with_pixel(pixels[name].compute())
        scored = objects[name]
        out[name] = metrics if scored is None else metrics.with_objects(scored.objects(),
                                                                        scored.verdict())
    return out


def load_changes(path: Path, pair_id: str) -> Changes:
    """A pair's change objects and verdict from ``path``: a JSON object with ``"changes"`` as
    result.json holds it (result.json itself, or the ``{"changes": ...}`` evaluate writes);
    errors name the pair id."""
    raw = read_json(path, name=f"pair {pair_id!r} changes")
    if not isinstance(raw, dict) or not isinstance(raw.get("changes"), dict):
        raise ValueError(f"pair {pair_id!r}: expected {path} to hold a 'changes' object as "
                         "result.json writes it")
    return changes_from_json(raw["changes"], name=f"pair {pair_id!r} changes in {path}")


def _object_scores(manifest: Manifest, folder: Path) -> ObjectScores | None:
    """The object metrics' accumulator of ``folder``'s ``<pair file name>.json`` files (None
    when it holds none of them; a folder that holds some must hold every pair's)."""
    paths = [folder / f"{p.file_name}.json" for p in manifest.pairs]
    present = [p.is_file() for p in paths]
    if not any(present):
        return None
    scores = ObjectScores()
    for pair, path, there in zip(manifest.pairs, paths, present, strict=True):
        if not there:
            raise FileNotFoundError(f"pair {pair.id!r}: no change objects at {path} (the "
                                    "folder holds other pairs' .json files)")
        scores.update(pair.id, load_changes(path, pair.id), query_truth=pair.changes,
                      reference_truth=pair.disappeared, has_change=pair.has_change,
                      query_size=image_size(pair.query, name=f"pair {pair.id!r} query"),
                      reference_size=image_size(pair.reference,
                                                name=f"pair {pair.id!r} reference"))
    return scores
