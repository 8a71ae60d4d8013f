"""``objchange demo``: the main job on the embedded default pair."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from objchange.cli.options import add_method_option, add_model_options, component_config
from objchange.datasets.demo import demo_pair
from objchange.detector import ChangeDetector
from objchange.eval.protocol import change_cells, pair_scores
from objchange.io.image_files import encode_image
from objchange.io.paths import check_output_folder
from objchange.render.info import result_lines
from objchange.render.outputs import OUTPUT_FILES, write_detection

#: The demo's input images, written beside the detection files.
DEMO_INPUTS = ("reference.png", "query.png")


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "demo", help="run change detection on the embedded demo pair",
        description="Detects a pasted cat in a real stereo pair (from scikit-image's sample "
        "photographs) and says whether the known change was found.")
    p.add_argument("--out", type=Path, default=Path("objchange-demo"),
                   help="output folder (default ./objchange-demo)")
    add_method_option(p)
    add_model_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_output_folder(args.out, name="--out", files=(*OUTPUT_FILES, *DEMO_INPUTS))
    pair = demo_pair()
    detector = ChangeDetector(args.method, config=component_config(args))
    result = detector.detect(pair.reference, pair.query)
    truth = change_cells(pair.change, result.grid)
    mask = result.mask(top=0.1)
    hit = int((mask & truth).sum())
    ap = pair_scores(result.loc, truth).ap
    paths, _ = write_detection(result, pair.reference, pair.query, args.out,
                            extra=dict(zip(DEMO_INPUTS, (encode_image(pair.reference),
                                                         encode_image(pair.query)), strict=True)))
    found = hit > 0
    print(f"demo pair: reference and query are the two views of scikit-image's motorcycle "
          f"stereo pair; a cat is pasted into the query at {[int(v) for v in pair.change[0]]}")
    print(f"method {args.method}: {hit} of the {int(truth.sum())} cells of the pasted cat are "
          f"among the top 10 % LOC cells; AP {ap:.3f}")
    for line in result_lines(result):
        print(line)
    print(f"known change {'FOUND' if found else 'NOT found'}")
    print(f"pictures: {paths['panel.png']}, {paths['overlay.png']}, {paths['top_cells.png']}, "
          f"{paths['mask.png']} "
          f"(inputs: {args.out / 'reference.png'}, {args.out / 'query.png'})")
    return 0 if np.isfinite(result.loc).all() else 1

