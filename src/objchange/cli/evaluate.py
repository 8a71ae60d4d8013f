"""``objchange evaluate``: score LOC grids, or run methods, against a manifest's ground truth."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from objchange.cli.options import (
    add_detector_options,
    add_model_options,
    component_config,
    loc_options,
    parse_methods,
)
from objchange.core.locations import is_url, local_path
from objchange.core.timings import add_up, speed_line
from objchange.eval.tables import metrics_table, table_one
from objchange.io.manifest import load_manifest
from objchange.io.mirror import OutputMirror
from objchange.io.paths import check_output_folder
from objchange.run.executors import MAX_WORKERS


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "evaluate",
        help="score LOC grids or methods against a manifest (mAP, mAP@10/20/50/100; change "
        "objects' box AP and the verdict's AUROC)",
        description="Either score LOC grids another method computed (--predictions DIR with "
        "DIR/<name>.npy, where <name> is the pair id made a safe file name (the id itself "
        "when it is plain; see docs/store-and-scale-out.md), any grid shape up to one cell per "
        "query pixel) or run --methods on every pair; writes OUT/metrics.json (and, with "
        "--methods, OUT/timings.json with the stage seconds, OUT/pr_curves.png and "
        "OUT/report.html).",
    )
    p.add_argument("manifest", help="pair manifest JSON: a path or a URL (s3://, gs://, "
                   "memory://, file://...; its images too)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--predictions", type=Path,
                      help="folder of LOC grids, one <name>.npy per pair (<name>: the pair id "
                      "made a safe file name), and optionally each pair's result.json as "
                      "<name>.json (its change objects and verdict are then scored too)")
    what.add_argument("--methods",
                      help="comma-separated methods to run, e.g. hybrid,supervised,sift "
                      "(`objchange methods` lists them)")
    p.add_argument("--name", default=None, help="with --predictions: the method name "
                   "(default: the predictions folder's name)")
    p.add_argument("--min-fraction", type=float, default=0.0,
                   help="a cell is a change cell when ground truth covers more than this "
                   "fraction of it (default 0: any overlap)")
    p.add_argument("--db", default=None,
                   help="store of image components, a local file (default OUT/store.sqlite, "
                   "in OUT's local mirror when OUT is a URL)")
    p.add_argument("--workers", type=int, default=0,
                   help=f"local worker processes (0: serial; at most {MAX_WORKERS})")
    p.add_argument("--batch", type=int, default=4,
                   help="images that go through the CNNs together (default 4)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="address of a Dask distributed scheduler to run the tasks on")
    p.add_argument("--no-pictures", dest="pictures", action="store_false",
                   help="with --methods: write no pair pictures (overlays, ground truth, "
                   "panel), only the grids, each pair's info.json and the report without "
                   "pictures; a run whose components are all stored then decodes no image")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true",
                   help="print the metrics as JSON instead of the table")
    p.add_argument("--out", required=True,
                   help="output folder: a local path, or a URL (s3://, gs://, memory://, "
                   "file://...) whose local mirror this process writes, synced from the URL "
                   "before the run and uploaded after it")
    add_model_options(p)
    add_detector_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.db is not None:
        args.db = local_path(args.db, name="--db",
                             why="the store is one SQLite file, which needs a local disk")
    if not 0 <= args.min_fraction < 1:
        raise ValueError(f"--min-fraction: expected a value in [0, 1), got {args.min_fraction}")
    if not 0 <= args.workers <= MAX_WORKERS:
        raise ValueError(f"--workers: expected 0 to {MAX_WORKERS}, got {args.workers}")
    if args.batch < 1:
        raise ValueError(f"--batch: expected 1 or more, got {args.batch}")
    if args.predictions is not None and not args.predictions.is_dir():
        raise FileNotFoundError(f"--predictions: no such folder: {args.predictions}")
    if args.methods is not None:
        args.methods = parse_methods(args.methods)
        component_config(args)
        loc_options(args)
    if not is_url(args.out):
        args.out = Path(args.out)
        return run_in(args)
    mirror = OutputMirror(args.out, name="--out")
    args.out = mirror.pull()
    try:
        return run_in(args)
    finally:
        uploaded = mirror.push()
        if not args.quiet:
            print(f"uploaded {uploaded} files to {mirror.url} (local mirror {mirror.local})",
                  file=sys.stderr)


def run_in(args: argparse.Namespace) -> int:
    """Score or run into the local output folder ``args.out``."""
    from objchange.run.evaluation import recorded_metrics, score_folder

    check_output_folder(args.out, name="--out")
    recorded_metrics(args.out, name="--out")
    manifest = load_manifest(args.manifest, progress=not (args.quiet or args.json))
    if args.predictions is not None:
        name = args.name or args.predictions.resolve().name
        metrics, path = score_folder(manifest, args.predictions, args.out, name=name,
                                     min_fraction=args.min_fraction)
        if args.json:
            print(json.dumps({"methods": {name: metrics.to_json()}}))
        else:
            print(metrics_table({name: metrics}))
            print(f"wrote {path}")
        return 0
    return run_methods(args, manifest)


def run_methods(args: argparse.Namespace, manifest: Any) -> int:
    from objchange.run.evaluation import evaluate_methods
    from objchange.run.spec import ExperimentSpec

    spec = ExperimentSpec(
        methods=tuple(args.methods), config=component_config(args), options=loc_options(args),
        store=(args.db or args.out / "store.sqlite").resolve(), out=args.out.resolve(),
        min_fraction=args.min_fraction, batch_size=args.batch, pictures=args.pictures,
    )
    done = evaluate_methods(spec, manifest, workers=args.workers, dask_address=args.dask,
                            progress=not (args.quiet or args.json))
    times, metrics, files = done.times, done.metrics, done.files
    if not args.quiet:
        if times.images:
            print(speed_line(times.image_stages, count=times.images, unit="image task"),
                  file=sys.stderr)
        if times.pairs:
            print(speed_line(times.pair_stages, count=times.pairs, unit="pair task"),
                  file=sys.stderr)
    if args.json:
        print(json.dumps({"methods": {n: m.to_json() for n, m in metrics.items()}}))
        return 0
    print(table_one(metrics))
    print(f"{len(manifest)} pairs ({times.pairs} computed now, {len(manifest) - times.pairs} "
          f"already done) in {done.wall_s:.1f} s")
    print(f"stage totals (s): {_totals(times.image_stages, times.pair_stages)}")
    print(f"wrote {args.out / 'metrics.json'}, {args.out / 'timings.json'}, "
          f"{files['pr_curves.png']}, {files['report.html']}")
    return 0


def _totals(*stage_sets: dict[str, float]) -> str:
    total = add_up(stage_sets)
    return ", ".join(f"{name} {seconds:.2f}" for name, seconds in total.items() if seconds > 0)
