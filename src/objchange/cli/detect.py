"""``objchange detect``: changes of a query image against a reference image."""

from __future__ import annotations

import argparse
import json
import sys
from contextlib import ExitStack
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
from objchange.detector import ChangeDetector
from objchange.io.paths import check_output_folder
from objchange.io.store import ReferenceStore
from objchange.render.info import result_lines
from objchange.render.outputs import write_detection
from objchange.run.timings import speed_line


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "detect", help="detect changes of QUERY against REFERENCE",
        description="Writes loc.npy, result.json, mask.png, overlay.png, panel.png and "
                    "top_cells.png.")
    p.add_argument("reference", type=Path, help="reference image")
    p.add_argument("query", type=Path, help="query image")
    add_method_option(p)
    p.add_argument("--db", type=Path, default=None,
                   help="reference store (SQLite); used and filled when given")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--top", type=float, default=0.1,
                   help="fraction of cells in mask.png / top_cells.png (default 0.1)")
    p.add_argument("--no-pictures", dest="pictures", action="store_false",
                   help="write loc.npy, result.json and mask.png only (no overlay, panel or "
                   "top-cells picture: the images are then not decoded again for them)")
    p.add_argument("--json", action="store_true", help="print result.json to stdout")
    p.add_argument("--quiet", action="store_true",
                   help="print nothing but errors (no 'Speed: ...' line on stderr either)")
    add_model_options(p)
    add_detector_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not 0 < args.top <= 1:
        raise ValueError(f"--top: expected a fraction in (0, 1], got {args.top}")
    check_output_folder(args.out, name="--out")
    check_image_file(args.reference, name="reference")
    check_image_file(args.query, name="query")
    config, options = component_config(args), loc_options(args)
    with ExitStack() as stack:
        store = stack.enter_context(ReferenceStore(args.db)) if args.db else None
        detector = ChangeDetector(args.method, config=config, options=options, store=store)
        reference = detector.prepare(args.reference, name="reference")
        query = detector.prepare(args.query, name="query")
        result = detector.detect(reference, query)
    paths, result = write_detection(result, reference.rgb if args.pictures else None,
                                    query.rgb if args.pictures else None, args.out,
                                    top=args.top)
    if not args.quiet:
        print(speed_line(result.timings), file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    elif not args.quiet:
        mask = result.mask(top=args.top)
        print(f"{args.method}: LOC grid {result.loc.shape[0]} x {result.loc.shape[1]}, "
              f"{len(result.objects)} query objects, {int(mask.sum())} cells in the top "
              f"{100 * args.top:g} %")
        for line in result_lines(result, label="top object"):
            print(line)
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0
