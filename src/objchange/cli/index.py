"""``objchange index``: compute and store reference images' proposals and features (offline), and
put each image into the store's reference map (path, descriptor, optional position) for
``objchange drive``."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from objchange.cli.options import add_model_options, component_config, parse_methods
from objchange.core.image import check_image_file
from objchange.core.locations import local_path
from objchange.drive.indexing import DEFAULT_BATCH, index_references
from objchange.drive.positions import read_positions
from objchange.io.progress import progress_bar
from objchange.io.store import ReferenceStore
from objchange.methods.registry import default_method


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "index", help="store reference images' proposals and features",
        description="Computes each reference image's proposals and features once and stores "
        "them (keyed by image content and model fingerprint); already stored ones are skipped.")
    p.add_argument("references", type=Path, nargs="+", metavar="REFERENCE", help="images")
    p.add_argument("--db", required=True, help="store file (SQLite, a local file)")
    p.add_argument("--methods", default=default_method().name,
                   help="comma-separated methods whose components to store (default "
                   f"{default_method().name})")
    p.add_argument("--batch", type=int, default=DEFAULT_BATCH,
                   help=f"images that go through the CNNs together (default {DEFAULT_BATCH})")
    p.add_argument("--positions", type=Path, default=None, metavar="CSV",
                   help="CSV of each image's position: header image plus x,y (metres) or "
                   "lat,lon (degrees), optional heading (degrees); paths relative to the CSV")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary (images, entries added, entries in the store)")
    add_model_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    args.db = local_path(args.db, name="--db",
                         why="the store is one SQLite file, which needs a local disk")
    methods = parse_methods(args.methods)
    if args.batch < 1:  # before the store file is created
        raise ValueError(f"--batch: expected 1 or more, got {args.batch}")
    for path in args.references:
        check_image_file(path, name="REFERENCE")
    positions = (None if args.positions is None
                 else read_positions(args.positions, args.references))
    config = component_config(args)
    with ReferenceStore(args.db) as store:
        summary = index_references(
            store, args.references, methods=methods, config=config, positions=positions,
            batch_size=args.batch,
            progress=progress_bar("index", enabled=not (args.quiet or args.json)))
    if args.json:
        print(json.dumps({**asdict(summary), "db": str(args.db)}))
    elif not args.quiet:
        print(f"{summary.images} images, {summary.added} entries added to {args.db}; "
              f"{summary.mapped} new in its reference map ({summary.reference_map} images"
              + (", with positions)" if args.positions is not None else ")"))
    return 0
