"""``objchange demo``: the main job on the embedded default pair."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from objchange.cli.options import add_method_option, add_model_options, component_config
from objchange.io.paths import check_output_folder
from objchange.render.info import result_lines
from objchange.render.outputs import OUTPUT_FILES
from objchange.run.demo import DEMO_INPUTS, DEMO_TOP, run_demo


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
    demo = run_demo(args.out, method=args.method, config=component_config(args))
    result, paths = demo.result, demo.files
    print(f"demo pair: reference and query are the two views of scikit-image's motorcycle "
          f"stereo pair; a cat is pasted into the query at "
          f"{[int(v) for v in demo.pair.change[0]]}")
    print(f"method {args.method}: {demo.hit} of the {demo.cells} cells of the pasted cat are "
          f"among the top {100 * DEMO_TOP:g} % LOC cells; AP {demo.ap:.3f}")
    for line in result_lines(result):
        print(line)
    print(f"known change {'FOUND' if demo.found else 'NOT found'}")
    print(f"pictures: {paths['panel.png']}, {paths['overlay.png']}, {paths['top_cells.png']}, "
          f"{paths['mask.png']} "
          f"(inputs: {paths['reference.png']}, {paths['query.png']})")
    return 0 if np.isfinite(result.loc).all() else 1
