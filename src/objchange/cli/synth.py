"""``objchange synth BACKGROUNDS --objects DIR --out DIR``: generate a real-image benchmark."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from objchange.datasets.synth import (
    DEFAULT_HORIZON_FRACTION,
    KITTI_PERSON_RATIO,
    MAX_FEATHER,
    MAX_OBJECTS,
    SynthOptions,
)


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "synth", help="paste real object cut-outs into real pairs of views (a benchmark)",
        description="For each pair of BACKGROUNDS (a pair manifest; its changes are ignored), "
        "paste new objects into the query and distractors into both views at ground-plane-"
        "consistent scale; write OUT/images/ and OUT/manifest.json. A pair's optional "
        "'horizon_y' and 'disparity_ratio' keys override the options below.",
    )
    p.add_argument("backgrounds", type=Path, help="pair manifest of real views of one place")
    p.add_argument("--objects", type=Path, required=True,
                   help="cut-out source in Penn-Fudan layout (PNGImages/, PedMasks/)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--new", type=int, nargs=2, default=(1, 2), metavar=("MIN", "MAX"),
                   help=f"new objects per pair (default 1 2; at most {MAX_OBJECTS})")
    p.add_argument("--distractors", type=int, nargs=2, default=(1, 2), metavar=("MIN", "MAX"),
                   help=f"distractors per pair (default 1 2; at most {MAX_OBJECTS})")
    p.add_argument("--horizon-fraction", type=float, default=DEFAULT_HORIZON_FRACTION,
                   help="horizon row / image height (default 0.5, KITTI)")
    p.add_argument("--k", type=float, default=KITTI_PERSON_RATIO,
                   help="object height / camera height (default 1.7/1.65)")
    p.add_argument("--disparity-ratio", type=float, default=0.0,
                   help="stereo baseline / camera height for distractor shifts (default 0: the "
                   "same pixel place in both views; KITTI stereo: 0.327)")
    p.add_argument("--min-height", type=int, default=48, help="pixels (default 48)")
    p.add_argument("--max-height", type=int, default=None,
                   help="pixels (default: as the ground plane allows)")
    p.add_argument("--feather", type=float, default=1.0,
                   help=f"mask edge blur sigma in pixels (default 1; at most {MAX_FEATHER:g})")
    p.add_argument("--min-cutout-height", type=int, default=100,
                   help="skip cut-outs shorter than this in their photo (default 100)")
    p.set_defaults(func=run)


def check_flags(args: argparse.Namespace) -> None:
    """ValueError naming the flag for a seed, object counts or feather out of range (before
    any work)."""
    if args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    for flag, (lo, hi), least in (("--new", args.new, 1), ("--distractors", args.distractors, 0)):
        if not least <= lo <= hi <= MAX_OBJECTS:
            raise ValueError(f"{flag}: expected MIN MAX with {least} <= MIN <= MAX <= "
                             f"{MAX_OBJECTS}, got {lo} {hi}")
    if not 0 <= args.feather <= MAX_FEATHER:  # also NaN
        raise ValueError(f"--feather: expected a sigma in [0, {MAX_FEATHER:g}] pixels, got "
                         f"{args.feather:g}")


def run(args: argparse.Namespace) -> int:
    from objchange.datasets.synth import backgrounds_of, build_benchmark, load_penn_fudan
    from objchange.io.manifest import load_manifest
    from objchange.io.paths import check_output_folder

    check_flags(args)
    check_output_folder(args.out, name="--out")
    backgrounds = backgrounds_of(load_manifest(args.backgrounds),
                                 disparity_ratio=args.disparity_ratio)
    options = SynthOptions(
        new_objects=tuple(args.new), distractors=tuple(args.distractors), k=args.k,
        horizon_fraction=args.horizon_fraction, min_height=args.min_height,
        max_height=args.max_height, feather=args.feather,
    )
    cutouts = load_penn_fudan(args.objects, min_height=args.min_cutout_height)
    path = build_benchmark(backgrounds, cutouts, args.out, seed=args.seed, options=options)
    out = load_manifest(path)
    print(f"{path}: {len(out)} pairs, {sum(len(p.changes) for p in out.pairs)} new objects, "
          f"{len(cutouts)} cut-outs")
    return 0
