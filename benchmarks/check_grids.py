"""Are this checkout's LOC grids bit-identical to an earlier evaluation's?

For every ``--step``-th pair of a manifest and each method, runs the method on the stored
components (computing and storing the missing ones) and compares its LOC grid with the
``.npy`` that ``objchange evaluate`` wrote (``EVALUATION/predictions/METHOD/ID.npy``). Prints
the pairs checked and those that differ; exits 1 if any differs. ``--write`` writes the grids
in that layout instead (e.g. with another checkout's sources, to compare with later).

Run: .venv/bin/python benchmarks/check_grids.py --db /work/devdata/store.sqlite
     --evaluation /work/devdata/final22-traffic /work/devdata/traffic.json [--step 8]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from objchange.detector import ChangeDetector
from objchange.io.manifest import load_manifest
from objchange.io.store import ReferenceStore
from objchange.methods.registry import MethodInputs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("manifest", type=Path)
    parser.add_argument("--db", type=Path, required=True)
    parser.add_argument("--evaluation", type=Path, required=True)
    parser.add_argument("--methods", default="aligned,hybrid,supervised")
    parser.add_argument("--step", type=int, default=8)
    parser.add_argument("--write", action="store_true",
                        help="write the grids under --evaluation instead of comparing")
    args = parser.parse_args(argv)
    differ = 0
    with ReferenceStore(args.db) as store:
        base = ChangeDetector(None, store=store)
        pairs = load_manifest(args.manifest).pairs[::args.step]
        for method in args.methods.split(","):
            detector = base.for_method(method)
            bad = []
            for pair in pairs:
                ref = detector.prepare(pair.reference, name="reference")
                qry = detector.prepare(pair.query, name="query")
                for image in (ref, qry):
                    detector.analyse(image)
                inputs = MethodInputs(detector.method, detector.components, detector.cache,
                                      ref, qry)
                loc = detector.method.run(inputs, detector.options).loc
                target = args.evaluation / "predictions" / method / f"{pair.id}.npy"
                if args.write:
                    target.parent.mkdir(parents=True, exist_ok=True)
                    np.save(target, loc)
                    continue
                before = np.load(target)
                if loc.dtype != before.dtype or not np.array_equal(loc, before):
                    bad.append(pair.id)
            differ += len(bad)
            print(f"{args.manifest.name} {method}: {len(pairs) - len(bad)} of {len(pairs)} "
                  f"grids {'written' if args.write else 'bit-identical'}; differ: {bad}",
                  flush=True)
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
