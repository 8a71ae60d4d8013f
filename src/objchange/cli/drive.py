"""``objchange drive``: each query frame matched to its reference of the store, then its changes."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from objchange.cli.options import (
    add_detector_options,
    add_method_option,
    add_model_options,
    component_config,
    loc_options,
)
from objchange.core.image import check_image_file
from objchange.core.locations import local_path
from objchange.drive.batch import DRIVE_FILES, FRAME_FILE, drive_queries, frame_names
from objchange.drive.matching import (
    DEFAULT_HEADING_TOLERANCE_DEG,
    DEFAULT_RADIUS_M,
    MatchOptions,
)
from objchange.drive.positions import read_positions
from objchange.io.paths import check_output_folder
from objchange.io.progress import progress_bar
from objchange.io.store import ReferenceStore
from objchange.render.outputs import OUTPUT_FILES


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "drive", help="match each query frame to its stored reference and detect changes",
        description="For each QUERY: the references of the store within --radius of its "
        "position (heading within --heading-tolerance when both have one), the most similar "
        "by global descriptor; without --positions the most similar reference of the store. "
        "A query with no reference is skipped with the reason. Writes OUT/<frame>/ (detect's "
        "outputs), OUT/drive.json, OUT/drive.csv and OUT/index.html (frames ranked by change); "
        "frames already done are not processed again.")
    p.add_argument("queries", type=Path, nargs="+", metavar="QUERY", help="query images")
    p.add_argument("--db", required=True,
                   help="reference store made by objchange index (SQLite, a local file)")
    p.add_argument("--positions", type=Path, default=None, metavar="CSV",
                   help="CSV of each query's position, as for index --positions")
    p.add_argument("--out", required=True, help="output folder, a local path")
    p.add_argument("--radius", type=float, default=DEFAULT_RADIUS_M, metavar="METRES",
                   help=f"search radius around a query's position (default {DEFAULT_RADIUS_M:g})")
    p.add_argument("--heading-tolerance", type=float, default=DEFAULT_HEADING_TOLERANCE_DEG,
                   metavar="DEG", help="largest heading difference when both have one "
                   f"(default {DEFAULT_HEADING_TOLERANCE_DEG:g})")
    add_method_option(p)
    p.add_argument("--top", type=float, default=0.1,
                   help="fraction of cells in each frame's mask (default 0.1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--json", action="store_true", help="print drive.json to stdout")
    add_model_options(p)
    add_detector_options(p)
    p.set_defaults(func=run)


def check_distinct(queries: list[Path]) -> None:
    """ValueError naming the first query image given twice (the same file, maybe by two
    paths)."""
    first: dict[Path, int] = {}
    for k, path in enumerate(queries):
        i = first.setdefault(path.resolve(), k)
        if i != k:
            given = (f"{path} twice" if path == queries[i] else
                     f"{queries[i]} and {path}, the same image")
            raise ValueError(f"QUERY: expected distinct query images, got {given} (arguments "
                             f"{i + 1} and {k + 1})")


def run(args: argparse.Namespace) -> int:
    if not 0 < args.top <= 1:
        raise ValueError(f"--top: expected a fraction in (0, 1], got {args.top}")
    matching = MatchOptions(radius_m=args.radius, heading_tolerance_deg=args.heading_tolerance)
    args.db = local_path(args.db, name="--db",
                         why="the store is one SQLite file, which needs a local disk")
    args.out = check_output_folder(args.out, name="--out", files=DRIVE_FILES)
    for name in frame_names([str(q) for q in args.queries]).values():
        check_output_folder(args.out / name, name="--out",
                            files=(*OUTPUT_FILES, FRAME_FILE))
    for path in args.queries:
        check_image_file(path, name="QUERY")
    check_distinct(args.queries)
    config, options = component_config(args), loc_options(args)
    positions = (None if args.positions is None
                 else read_positions(args.positions, args.queries))
    with ReferenceStore(args.db, create=False) as store:
        records = drive_queries(store, args.queries, args.out, positions=positions,
                                method=args.method, config=config, options=options,
                                matching=matching, top=args.top,
                                progress=progress_bar("drive",
                                                      enabled=not (args.quiet or args.json)))
    if args.json:
        print((args.out / "drive.json").read_text(encoding="utf-8"), end="")
    elif not args.quiet:
        skipped = [r for r in records if r["skipped"] is not None]
        print(f"{len(records)} frames: {len(records) - len(skipped)} matched, {len(skipped)} "
              f"skipped; wrote {args.out / 'drive.json'}, drive.csv, index.html")
        if records and records[0]["skipped"] is None:
            top = records[0]
            print(f"most change: {top['query']} (max LOC {top['max_loc']:.3f}) against "
                  f"{top['reference']}")
        for r in skipped:
            print(f"skipped {r['query']}: {r['skipped']}")
    return 0
