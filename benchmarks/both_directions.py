"""Temporal consistency: every method on a manifest's pairs in both directions (issue 21).

Writes the reversed manifest (each pair's reference and query swapped, the same change mask:
PCD's masks mark the places that changed, in the panorama both images share), runs
``objchange evaluate`` on both (``OUT/forward``, ``OUT/backward``; a folder already evaluated
is resumed, nothing recomputed) and prints per method the cell mAP and the pixel F1 before
(each pixel its cell's LOC) and after the refinement (the pixel-level maps), in both directions,
and the difference of the refined pixel F1 between them.

    PYTHONPATH=src python benchmarks/both_directions.py MANIFEST OUT --db STORE \\
        [--methods aligned,hybrid,unsupervised,pointwise] [--json table.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from objchange.eval.scoring import score_prediction_sets
from objchange.io.manifest import load_manifest


def reversed_manifest(manifest: Path, out: Path) -> Path:
    """``out``: ``manifest`` with every pair's reference and query swapped (ids suffixed
    ``-back``, paths made absolute)."""
    data = json.loads(manifest.read_text())
    base = manifest.resolve().parent

    def absolute(value: Any) -> Any:
        return str((base / value).resolve()) if isinstance(value, str) and "://" not in value \
            else value

    pairs = []
    for pair in data["pairs"]:
        record = {k: absolute(v) if k in ("reference", "query", "change_mask", "ignore_mask")
                  else v for k, v in pair.items()}
        record["reference"], record["query"] = record["query"], record["reference"]
        record["id"] = f"{pair['id']}-back"
        pairs.append(record)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({**data, "pairs": pairs}, indent=1))
    return out


def evaluate(manifest: Path, out: Path, methods: str, db: Path) -> None:
    subprocess.run([sys.executable, "-m", "objchange", "evaluate", str(manifest), "--methods",
                    methods, "--db", str(db), "--out", str(out), "--no-pictures"], check=True)


def scores(manifest: Path, out: Path, methods: list[str]) -> dict[str, dict[str, float | None]]:
    """Per method: cell mAP, pixel F1 and F1 per image of the cells and of the refined maps."""
    m = load_manifest(manifest)
    grids = {k: out / "predictions" / k for k in methods}
    cells = score_prediction_sets(m, grids)
    refined = score_prediction_sets(m, grids, pixel_folders={k: out / "pixels" / k
                                                             for k in methods})
    table: dict[str, dict[str, float | None]] = {}
    for k in methods:
        c, r = cells[k], refined[k]
        table[k] = {"mAP": c.mean_ap,
                    "F1_cells": None if c.pixel.best is None else c.pixel.best.F1,
                    "F1_img_cells": c.pixel.f1_per_image,
                    "F1": None if r.pixel.best is None else r.pixel.best.F1,
                    "F1_img": r.pixel.f1_per_image}
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--db", type=Path, required=True)
    parser.add_argument("--methods", default="aligned,hybrid,unsupervised,pointwise")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--no-run", action="store_true", help="score folders already evaluated")
    args = parser.parse_args()
    methods = args.methods.split(",")
    backward = reversed_manifest(args.manifest, args.out / "backward.json")
    if not args.no_run:
        evaluate(args.manifest, args.out / "forward", args.methods, args.db)
        evaluate(backward, args.out / "backward", args.methods, args.db)
    fwd = scores(args.manifest, args.out / "forward", methods)
    bwd = scores(backward, args.out / "backward", methods)
    print("| method | mAP t0->t1 | mAP t1->t0 | pixel F1 cells ->/<- | pixel F1 refined ->/<- "
          "| F1/img refined ->/<- | F1 difference |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for k in methods:
        f, b = fwd[k], bwd[k]
        diff = abs((f["F1"] or 0.0) - (b["F1"] or 0.0))
        print(f"| {k} | {100 * (f['mAP'] or 0):.1f} | {100 * (b['mAP'] or 0):.1f} | "
              f"{f['F1_cells']:.3f} / {b['F1_cells']:.3f} | {f['F1']:.3f} / {b['F1']:.3f} | "
              f"{f['F1_img']:.3f} / {b['F1_img']:.3f} | {diff:.3f} |")
    if args.json is not None:
        args.json.write_text(json.dumps({"forward": fwd, "backward": bwd}, indent=1))


if __name__ == "__main__":
    main()
