"""``objchange detect``: changes of a query image against a reference image, or of many pairs
in one process (``--pairs FILE``, or ``--references DIR --queries DIR``)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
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
from objchange.core.timings import speed_line
from objchange.detector import ChangeDetector
from objchange.io.pairs import DetectPair, folder_pairs, read_pairs
from objchange.io.paths import check_output_folder
from objchange.io.progress import progress_bar
from objchange.io.runs import DETECT_RUNS, next_run_folder
from objchange.io.store import ReferenceStore
from objchange.render.info import result_lines
from objchange.render.outputs import OUTPUT_FILES
from objchange.run.detect_batch import SUMMARY, detect_files, detect_pairs

_MODES = "REFERENCE QUERY, --pairs FILE, or --references DIR with --queries DIR"


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "detect", help="detect changes of QUERY against REFERENCE (or of many pairs)",
        description="Writes loc.npy, result.json, mask.png, overlay.png, panel.png and "
                    "top_cells.png into OUT (result.json last, listing the others' sizes and "
                    "SHA-256); with --pairs or --references/--queries into OUT/<pair>/ for "
                    f"each pair, and OUT/{SUMMARY}. Without --out, OUT is the next "
                    f"{DETECT_RUNS}/N.")
    p.add_argument("reference", nargs="?", default=None, help="reference image")
    p.add_argument("query", nargs="?", default=None, help="query image")
    p.add_argument("--pairs", type=Path, default=None, metavar="FILE",
                   help="many pairs: a CSV with the columns reference,query (optional name; "
                   "paths relative to it) or a pair manifest (.json)")
    p.add_argument("--references", type=Path, default=None, metavar="DIR",
                   help="many pairs: reference images, each paired with the image of --queries "
                   "of the same name without the suffix")
    p.add_argument("--queries", type=Path, default=None, metavar="DIR",
                   help="many pairs: query images (see --references)")
    add_method_option(p)
    p.add_argument("--db", default=None,
                   help="reference store (SQLite, a local file); used and filled when given")
    p.add_argument("--out", default=None,
                   help=f"output folder, a local path (default: the next {DETECT_RUNS}/N)")
    p.add_argument("--top", type=float, default=0.1,
                   help="fraction of cells in mask.png / top_cells.png (default 0.1)")
    p.add_argument("--no-pictures", dest="pictures", action="store_false",
                   help="write loc.npy, result.json and mask.png only (no overlay, panel or "
                   "top-cells picture: the images are then not decoded again for them)")
    p.add_argument("--json", action="store_true",
                   help="print result.json to stdout (many pairs: each pair's row of "
                   f"{SUMMARY} as a JSON list)")
    p.add_argument("--quiet", action="store_true",
                   help="print nothing but errors (no progress bar or 'Speed: ...' line on "
                   "stderr either)")
    add_model_options(p)
    add_detector_options(p)
    p.set_defaults(func=run)


@contextmanager
def _run_folder(args: argparse.Namespace, out: Path) -> Iterator[Path]:
    """``out`` as given by --out, else the next run folder in it, removed again when the block
    fails before writing anything into it."""
    if args.out is not None:
        yield out
        return
    made = next_run_folder(out)
    try:
        yield made
    except BaseException:
        if not any(made.iterdir()):
            made.rmdir()
        raise


def _pairs(args: argparse.Namespace) -> list[DetectPair] | None:
    """The batch's pairs, or None for one pair given as REFERENCE QUERY."""
    single = args.reference is not None or args.query is not None
    folders = args.references is not None or args.queries is not None
    if single + folders + (args.pairs is not None) != 1 or (
            single and args.query is None) or (
            folders and (args.references is None or args.queries is None)):
        given = [n for n, v in (("REFERENCE", args.reference), ("QUERY", args.query),
                                ("--pairs", args.pairs), ("--references", args.references),
                                ("--queries", args.queries)) if v is not None]
        raise ValueError(f"REFERENCE QUERY: expected one of {_MODES}, got "
                         f"{' '.join(given) or 'none of them'}")
    if single:
        return None
    if args.pairs is not None:
        return read_pairs(args.pairs)
    pairs, alone = folder_pairs(args.references, args.queries)
    if alone and not args.quiet:
        print(f"objchange detect: warning: {len(alone)} images without a partner of the same "
              f"name are left out (first: {alone[0]})", file=sys.stderr)
    return pairs


def run(args: argparse.Namespace) -> int:
    if not 0 < args.top <= 1:
        raise ValueError(f"--top: expected a fraction in (0, 1], got {args.top}")
    if args.db is not None:
        args.db = local_path(args.db, name="--db",
                             why="the store is one SQLite file, which needs a local disk")
    pairs = _pairs(args)
    files = () if args.out is None else OUTPUT_FILES if pairs is None else (SUMMARY,)
    out = check_output_folder(DETECT_RUNS if args.out is None else args.out, name="--out",
                              files=files)
    for pair in pairs or ():
        if args.out is not None:
            check_output_folder(out / pair.name, name="--out", files=OUTPUT_FILES)
        check_image_file(pair.reference, name=f"pair {pair.name!r} reference")
        check_image_file(pair.query, name=f"pair {pair.name!r} query")
    if pairs is None:
        check_image_file(args.reference, name="reference")
        check_image_file(args.query, name="query")
    config, options = component_config(args), loc_options(args)
    with ExitStack() as stack:
        store = stack.enter_context(ReferenceStore(args.db)) if args.db else None
        detector = ChangeDetector(args.method, config=config, options=options, store=store)
        if pairs is not None:
            return _run_pairs(args, detector, pairs, out)
        with _run_folder(args, out) as out:
            paths, result = detect_files(detector, args.reference, args.query, out,
                                         top=args.top, pictures=args.pictures)
    if not args.quiet:
        print(speed_line(result.timings), file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
        if args.out is None and not args.quiet:
            print(f"wrote {out}", file=sys.stderr)
    elif not args.quiet:
        mask = result.mask(top=args.top)
        print(f"{args.method}: LOC grid {result.loc.shape[0]} x {result.loc.shape[1]}, "
              f"{len(result.objects)} query objects, {int(mask.sum())} cells in the top "
              f"{100 * args.top:g} %")
        for line in result_lines(result, label="top object"):
            print(line)
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0


def _run_pairs(args: argparse.Namespace, detector: ChangeDetector, pairs: list[DetectPair],
               out: Path) -> int:
    """Detect every pair into ``out`` (the next run folder without --out) and report."""
    with _run_folder(args, out) as out:
        records, timings = detect_pairs(
            detector, pairs, out, top=args.top, pictures=args.pictures,
            progress=progress_bar("detect", enabled=not (args.quiet or args.json)))
    if not args.quiet:
        print(speed_line(timings, count=len(pairs)), file=sys.stderr)
    if args.json:
        print(json.dumps(records, indent=2))
        if args.out is None and not args.quiet:
            print(f"wrote {out}", file=sys.stderr)
    elif not args.quiet:
        ranked = sorted((r for r in records if r["max_loc"] is not None),
                        key=lambda r: -r["max_loc"])
        if ranked:
            print(f"most change: {ranked[0]['name']} (max LOC {ranked[0]['max_loc']:.3f}): "
                  f"{ranked[0]['query']} against {ranked[0]['reference']}")
        print(f"{len(pairs)} pairs: wrote {out}/<pair>/ and {out / SUMMARY}")
    return 0
