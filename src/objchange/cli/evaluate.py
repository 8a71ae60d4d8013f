"""``objchange evaluate``: score LOC grids against a manifest's ground truth."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange import atomic
from objchange.evaluate import MeanAP
from objchange.ground_truth import truth_grid
from objchange.manifest import Manifest, load_manifest
from objchange.tables import metrics_table


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "evaluate",
        help="score LOC grids against a manifest (mAP, mAP@10/20/50/100)",
        description="Score LOC grids (DIR/<pair id>.npy, any grid shape) with the paper's "
        "protocol and write OUT/metrics.json.",
    )
    p.add_argument("manifest", type=Path, help="pair manifest JSON")
    p.add_argument("--predictions", type=Path, required=True,
                   help="folder of LOC grids, one <pair id>.npy per pair")
    p.add_argument("--name", default=None, help="method name in the table and metrics.json "
                   "(default: the predictions folder's name)")
    p.add_argument("--min-fraction", type=float, default=0.0,
                   help="a cell is a change cell when ground truth covers more than this "
                   "fraction of it (default 0: any overlap)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run)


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
) -> dict[str, object]:
    """Metrics of the grids in ``predictions`` over every pair of ``manifest``."""
    acc = MeanAP()
    for pair in manifest.pairs:
        loc = load_prediction(predictions / f"{pair.id}.npy", pair.id)
        acc.update(pair.id, loc, truth_grid(pair, loc.shape, min_fraction=min_fraction))
    return acc.compute()


def write_metrics(out: Path, methods: dict[str, dict[str, object]]) -> Path:
    """Write ``OUT/metrics.json`` atomically, keeping other methods already recorded there."""
    path = out / "metrics.json"
    recorded: dict[str, Any] = {}
    if path.is_file():
        try:
            recorded = json.loads(path.read_text(encoding="utf-8")).get("methods", {})
        except (json.JSONDecodeError, AttributeError) as exc:
            raise ValueError(f"--out: {path} exists and is not a metrics file ({exc})") from exc
    recorded.update(methods)
    return atomic.write_json(path, {"methods": recorded})


def run(args: argparse.Namespace) -> int:
    manifest = load_manifest(args.manifest)
    if not args.predictions.is_dir():
        raise FileNotFoundError(f"--predictions: no such folder: {args.predictions}")
    name = args.name or args.predictions.resolve().name
    metrics = score_predictions(manifest, args.predictions, min_fraction=args.min_fraction)
    path = write_metrics(args.out, {name: metrics})
    print(metrics_table({name: metrics}))
    print(f"wrote {path}")
    return 0
