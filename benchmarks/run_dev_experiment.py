"""The paper's experiment (Table I, Fig. 6) on the development benchmark, all seven methods.

Builds the benchmark with make_dev_benchmark.py when it is missing (outside the repository), runs
``objchange evaluate --methods ...`` twice: a first run that computes everything into a fresh
store, and a second run into a fresh output folder that reads every image's components from that
store; prints both wall times and the table.

Run: .venv/bin/python benchmarks/run_dev_experiment.py [--bench /tmp/objchange-dev-benchmark]
     [--out /tmp/objchange-dev-run] [--workers 0]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from machine import describe

ALL = "hybrid,supervised,unsupervised,pointwise,sift,opponentsift,huesift"
HERE = Path(__file__).resolve().parent


def evaluate(manifest: Path, out: Path, db: Path, workers: int) -> float:
    cmd = [sys.executable, "-m", "objchange", "evaluate", str(manifest), "--methods", ALL,
           "--db", str(db), "--out", str(out), "--workers", str(workers)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--bench", type=Path, default=Path("/tmp/objchange-dev-benchmark"))
    parser.add_argument("--out", type=Path, default=Path("/tmp/objchange-dev-run"))
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()
    manifest = args.bench / "manifest.json"
    if not manifest.is_file():
        subprocess.run([sys.executable, str(HERE / "make_dev_benchmark.py"), "--out",
                        str(args.bench)], check=True)
    if args.out.exists():
        shutil.rmtree(args.out)
    db = args.out / "store.sqlite"
    first = evaluate(manifest, args.out / "first", db, args.workers)
    second = evaluate(manifest, args.out / "second", db, args.workers)
    a = json.loads((args.out / "first" / "metrics.json").read_text())["methods"]
    b = json.loads((args.out / "second" / "metrics.json").read_text())["methods"]
    pairs = len(json.loads(manifest.read_text())["pairs"])
    print(describe())
    print(f"{pairs} pairs, 7 methods: first run {first:.1f} s (everything computed), second run "
          f"{second:.1f} s (components from the store); metrics identical: {a == b}")
    print(f"report: {args.out / 'first' / 'report.html'}")
    return 0 if a == b else 1


if __name__ == "__main__":
    sys.exit(main())
