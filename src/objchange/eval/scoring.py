"""Scoring LOC grids written to disk (``DIR/<pair id>.npy``) against a manifest's ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.eval.ground_truth import cell_truth, pixel_truth
from objchange.eval.metrics import MeanAP, Metrics
from objchange.eval.pixel import PixelF1
from objchange.io.manifest import Manifest


def load_prediction(path: Path, pair_id: str) -> NDArray[np.float64]:
    """A pair's (h, w) LOC grid from ``path``; errors name the pair id."""
    if not path.is_file():
        raise FileNotFoundError(f"pair {pair_id!r}: no LOC grid at {path}")
    try:
        grid = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise ValueError(f"pair {pair_id!r}: cannot read {path} as .npy ({exc})") from exc
    if grid.ndim != 2 or min(grid.shape) < 1:
        raise ValueError(f"pair {pair_id!r}: expected a 2-D (h, w) LOC grid, got {grid.shape}")
    if not np.issubdtype(grid.dtype, np.floating) and not np.issubdtype(grid.dtype, np.integer):
        raise ValueError(f"pair {pair_id!r}: expected a numeric LOC grid, got {grid.dtype}")
    if not np.isfinite(grid).all():
        raise ValueError(f"pair {pair_id!r}: expected finite LOC values in {path}")
    return np.asarray(grid, dtype=np.float64)


def score_predictions(
    manifest: Manifest, predictions: Path, *, min_fraction: float = 0.0
) -> Metrics:
    """Metrics of the grids in ``predictions`` over every pair of ``manifest``: the cell
    protocol's and the pixel-level ones (:class:`objchange.eval.pixel.PixelF1`)."""
    cells, pixels = MeanAP(), PixelF1()
    for pair in manifest.pairs:
        loc = load_prediction(predictions / f"{pair.id}.npy", pair.id)
        truth = pixel_truth(pair)
        cells.update(pair.id, loc, *cell_truth(pair, truth, loc.shape, min_fraction=min_fraction))
        pixels.update(pair.id, loc, truth.change, truth.valid)
    return cells.compute().with_pixel(pixels.compute())
