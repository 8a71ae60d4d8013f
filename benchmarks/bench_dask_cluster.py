"""Serial against a Dask LocalCluster ``objchange evaluate``: the same pairs, each run cold (a
fresh store and output folder), the cluster's inputs through a ``file://`` manifest URL.

Takes the first ``--pairs`` pairs of a manifest (default: the development benchmark that
``benchmarks/make_dev_benchmark.py`` writes), runs ``--methods`` serially, then on a
LocalCluster of ``--workers`` worker processes (1 thread each; started before the clock runs,
their models load inside the timed run); prints both wall times, their ratio, and whether the
metrics are identical.

Run: .venv/bin/python benchmarks/bench_dask_cluster.py [--pairs 6] [--workers 2] [MANIFEST]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import machine
from bench_evaluate_warm import DEFAULT_MANIFEST, run, show, sub_manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path, nargs="?", default=DEFAULT_MANIFEST)
    parser.add_argument("--pairs", type=int, default=6, help="pairs taken from the manifest")
    parser.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    args = parser.parse_args()
    if not args.manifest.is_file():
        raise SystemExit(f"no manifest at {args.manifest}: run benchmarks/make_dev_benchmark.py")
    from distributed import LocalCluster

    print(machine.describe())
    with tempfile.TemporaryDirectory(prefix="objchange-dask-") as tmp:
        folder = Path(tmp)
        manifest = sub_manifest(args.manifest, args.pairs, folder)
        serial_s, serial = run(manifest, folder / "serial", folder / "serial.sqlite", [])
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            dask_s, dask = run(f"file://{manifest}", folder / "dask", folder / "dask.sqlite",
                               ["--dask", cluster.scheduler_address])
        same = (json.loads((folder / "dask" / "metrics.json").read_text())
                == json.loads((folder / "serial" / "metrics.json").read_text()))
    print(f"{args.pairs} pairs, {args.workers} workers")
    show("serial", serial_s, serial)
    show(f"LocalCluster ({args.workers} processes, file:// inputs)", dask_s, dask)
    print(f"  cluster / serial wall time: {dask_s / serial_s:.2f}; metrics identical: {same}")
    print("(2 cores shared with other work while measuring: figures are noisy)")


if __name__ == "__main__":
    main()
