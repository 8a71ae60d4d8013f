"""Cell mAP of fusions of written LOC grids, per development set and over their union (issue 21).

Each ``NAME=MANIFEST:OUT`` names a development set and the ``objchange evaluate`` folder of its
methods' grids (``OUT/predictions/<method>/<pair>.npy``). A fusion is ``aligned`` and
``pointwise`` each divided by its own maximum per image and summed with weights ``w`` and
``1 - w`` (:func:`objchange.core.local_loc.fuse_normalised`, as ``aligned`` fuses its own
grids), for every ``w`` of ``--weights``; the union's figure is the mean of the sets' mAPs.
``--backward NAME=MANIFEST:OUT`` adds the symmetric LOC of a set evaluated in both directions
(each pair's grid the mean of its two directions' grids, cell by cell).

    PYTHONPATH=src python benchmarks/grid_fusions.py tsunami=/work/devdata/tsunami.json:OUT ...
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from objchange.core.local_loc import fuse_normalised
from objchange.eval.scoring import load_prediction, score_prediction_sets
from objchange.io.manifest import Manifest, load_manifest


def parse(spec: str) -> tuple[str, Path, Path]:
    name, rest = spec.split("=", 1)
    manifest, out = rest.rsplit(":", 1)
    return name, Path(manifest), Path(out)


def grid(out: Path, method: str, file_name: str, pair_id: str) -> np.ndarray:
    return load_prediction(out / "predictions" / method / f"{file_name}.npy", pair_id)


def fused_map(manifest: Manifest, out: Path, weights: list[float], folder: Path) -> None:
    for w in weights:
        target = folder / f"w{w:g}"
        target.mkdir(parents=True, exist_ok=True)
        for pair in manifest.pairs:
            grids = [grid(out, m, pair.file_name, pair.id).astype(np.float32)
                     for m in ("aligned", "pointwise")]
            np.save(target / f"{pair.file_name}.npy", fuse_normalised(grids, [w, 1.0 - w]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="+", help="NAME=MANIFEST:OUT")
    parser.add_argument("--weights", default="0,0.25,0.5,0.75,1")
    parser.add_argument("--backward", default=None, help="NAME=MANIFEST:OUT of the reversed "
                        "pairs of set NAME (ids suffixed -back)")
    parser.add_argument("--methods", default="aligned,pointwise")
    args = parser.parse_args()
    weights = [float(w) for w in args.weights.split(",")]
    table: dict[str, dict[str, float | None]] = {}
    with tempfile.TemporaryDirectory(prefix="fusions-") as tmp:
        for spec in args.sets:
            name, manifest_path, out = parse(spec)
            manifest = load_manifest(manifest_path)
            fused_map(manifest, out, weights, Path(tmp) / name)
            folders = {m: out / "predictions" / m for m in args.methods.split(",")}
            folders.update({f"aligned {w:g} + pointwise {1 - w:g}": Path(tmp) / name / f"w{w:g}"
                            for w in weights})
            if args.backward is not None and parse(args.backward)[0] == name:
                _, _, back = parse(args.backward)
                sym = Path(tmp) / name / "symmetric"
                sym.mkdir()
                for pair in manifest.pairs:
                    for m in args.methods.split(","):
                        (sym / m).mkdir(exist_ok=True)
                        both = (grid(out, m, pair.file_name, pair.id)
                                + grid(back, m, f"{pair.file_name}-back", pair.id))
                        np.save(sym / m / f"{pair.file_name}.npy", both / 2)
                folders.update({f"{m} symmetric": sym / m for m in args.methods.split(",")})
            scores = score_prediction_sets(manifest, folders)
            table[name] = {k: v.mean_ap for k, v in scores.items()}
    names = list(table)
    rows = list(dict.fromkeys(r for t in table.values() for r in t))
    print("| grid | " + " | ".join(names) + " | mean |")
    print("|---|" + "---:|" * (len(names) + 1))
    for row in rows:
        values = [table[n].get(row) for n in names]
        shown = [f"{100 * v:.1f}" if v is not None else "-" for v in values]
        known = [v for v in values if v is not None]
        mean = f"{100 * float(np.mean(known)):.1f}" if len(known) == len(values) else "-"
        print(f"| {row} | " + " | ".join(shown) + f" | {mean} |")


if __name__ == "__main__":
    main()
