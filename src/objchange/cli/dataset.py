"""``objchange dataset NAME ROOT --out manifest.json``: write a pair manifest from a data set."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path
from typing import Any

from objchange.datasets import DATASETS


def _min_area(p: argparse.ArgumentParser) -> None:
    p.add_argument("--min-area", type=int, default=0,
                   help="smallest mask component (pixels) that becomes a change box (default 0)")


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "dataset", help="write a pair manifest from a data set on disk",
        description="Write a pair manifest (paths relative to it) from a data set's own layout. "
        "Mask data sets also write binary masks to <manifest stem>_masks/ beside it.",
    )
    names = p.add_subparsers(dest="dataset", metavar="NAME", required=True)
    helps = {
        "malaga": "Malaga urban extract: loop-closure pairs by GPS position",
        "vl-cmu-cd": "VL-CMU-CD: raw <seq>/RGB/1_k, 2_k, GT/gtk; or binary255 t0/, t1/, mask/",
        "pcd": "PCD (TSUNAMI / GSV): t0/, t1/, mask/*.png or ground_truth/*.bmp",
        "cdnet": "CDnet 2014: reference frame vs frames with motion",
        "folder": "two folders of images paired by file name, boxes from CSV/JSON",
    }
    parsers = {}
    for name in DATASETS:
        q = names.add_parser(name, help=helps[name], description=helps[name])
        q.add_argument("root", type=Path, help="data set folder")
        q.add_argument("--out", type=Path, required=True, help="manifest JSON to write")
        q.set_defaults(func=run)
        parsers[name] = q
    m = parsers["malaga"]
    m.add_argument("--max-place-distance", type=float, default=5.0,
                   help="metres between the two views of a pair, at most (default 5)")
    m.add_argument("--min-travel", type=float, default=100.0,
                   help="metres travelled between the two visits, at least (default 100)")
    m.add_argument("--travel-step", type=float, default=2.0,
                   help="GPS jitter filter: moves under this many metres are not counted "
                   "(default 2)")
    m.add_argument("--min-query-spacing", type=float, default=0.0,
                   help="metres of travel between successive queries, at least (default 0)")
    m.add_argument("--camera", choices=["left", "right"], default="left")
    m.add_argument("--query", choices=["later", "earlier"], default="later",
                   help="which visit is the query (default: later)")
    m.add_argument("--annotations", type=Path, default=None,
                   help="JSON {image name: [[x1, y1, x2, y2], ...]} of change boxes")
    m.add_argument("--annotated-only", action="store_true",
                   help="keep only queries listed in --annotations")
    m.add_argument("--images-dir", type=Path, default=None,
                   help="image folder (default: found below ROOT)")
    m.add_argument("--gps", type=Path, default=None,
                   help="GPS log (default: the *_GPS.txt below ROOT)")
    _min_area(parsers["vl-cmu-cd"])
    parsers["vl-cmu-cd"].add_argument(
        "--no-rotations", action="store_true",
        help="binary255 layout: keep only the unrotated pairs (angle 0)")
    _min_area(parsers["pcd"])
    parsers["pcd"].add_argument(
        "--change-value", choices=["black", "white"], default=None,
        help="mask colour that marks change (default: from the layout: white for mask/*.png, "
        "black for ground_truth/ and .bmp masks)")
    c = parsers["cdnet"]
    _min_area(c)
    c.add_argument("--reference-frame", type=int, default=None,
                   help="frame number of the reference (default: the first motion-free frame "
                   "of the temporal ROI)")
    c.add_argument("--frame-step", type=int, default=1,
                   help="use every N-th frame of the temporal ROI as a query (default 1)")
    c.add_argument("--video", action="append", default=[],
                   help="keep only this video (folder name); repeatable")
    c.add_argument("--pairs", type=Path, default=None,
                   help="pair list: lines 'reference query ground-truth' relative to ROOT "
                   "(as in CD2014 peer papers); replaces the reference-frame pairing")
    f = parsers["folder"]
    f.add_argument("--reference-dir", type=Path, default=Path("reference"),
                   help="reference images, relative to ROOT (default: reference)")
    f.add_argument("--query-dir", type=Path, default=Path("query"),
                   help="query images, relative to ROOT (default: query)")
    f.add_argument("--boxes", type=Path, default=None,
                   help="change boxes: CSV name,x1,y1,x2,y2 or JSON {name: [[...]]}")


def build(args: argparse.Namespace) -> Path:
    """Write the manifest that ``args`` ask for; returns its path."""
    name, root, out = args.dataset, args.root, args.out
    if name == "malaga":
        from objchange.datasets import malaga

        return malaga.build_manifest(
            root, out, max_place_distance=args.max_place_distance, min_travel=args.min_travel,
            travel_step=args.travel_step, min_query_spacing=args.min_query_spacing,
            camera=args.camera, query=args.query, annotations=args.annotations,
            annotated_only=args.annotated_only, images_dir=args.images_dir, gps=args.gps,
        )
    if name == "vl-cmu-cd":
        from objchange.datasets import vl_cmu_cd

        return vl_cmu_cd.build_manifest(root, out, min_area=args.min_area,
                                        rotations=not args.no_rotations)
    if name == "pcd":
        from objchange.datasets import pcd

        return pcd.build_manifest(root, out, change_value=args.change_value,
                                  min_area=args.min_area)
    if name == "cdnet":
        from objchange.datasets import cdnet

        if args.pairs is not None:
            if args.reference_frame is not None or args.frame_step != 1 or args.video:
                raise ValueError("--pairs: expected no --reference-frame, --frame-step or "
                                 "--video with a pair list")
            return cdnet.build_from_pairs(root, args.pairs, out, min_area=args.min_area)
        return cdnet.build_manifest(root, out, reference_frame=args.reference_frame,
                                    frame_step=args.frame_step, min_area=args.min_area,
                                    videos=args.video)
    from objchange.datasets import folder

    return folder.build_manifest(root / args.reference_dir, root / args.query_dir, out,
                                 boxes=args.boxes)


def run(args: argparse.Namespace) -> int:
    from objchange.datasets.masks import PolarityWarning
    from objchange.io.manifest import load_manifest
    from objchange.io.paths import check_output_file

    check_output_file(args.out, name="--out")
    with warnings.catch_warnings():
        warnings.simplefilter("always", PolarityWarning)  # shown by objchange.cli.main
        path = build(args)
    manifest = load_manifest(path)
    boxes = sum(len(p.changes) for p in manifest.pairs)
    print(f"{path}: {len(manifest)} pairs, {boxes} change boxes")
    return 0
