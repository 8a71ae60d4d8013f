"""Cold against warm ``objchange evaluate``: the same pairs twice, the second time with the store
filled (a fresh output folder, so every pair task runs again), and what each stage cost.

Takes the first ``--pairs`` pairs of a manifest (default: all 40 of the development benchmark
that ``benchmarks/make_dev_benchmark.py`` writes to /tmp/objchange-dev-benchmark) and runs the
object methods on them serially, each run a new ``objchange evaluate`` process as a user runs it
(so model loading and imports count); prints both wall times, their ratio and the stage totals
of the image and pair tasks (OUT/timings.json), so the part that dominates a warm run is
visible. Extra evaluate options (e.g. ``--no-pictures``) go after ``--``.

Run: .venv/bin/python benchmarks/bench_evaluate_warm.py [--pairs 40] [MANIFEST] [-- OPTIONS]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import machine

METHODS = "hybrid,supervised,unsupervised,pointwise"
DEFAULT_MANIFEST = Path("/tmp/objchange-dev-benchmark/manifest.json")


def sub_manifest(source: Path, count: int, folder: Path) -> Path:
    """The first ``count`` pairs of ``source`` with absolute image paths, written to
    ``folder``."""
    data = json.loads(source.read_text(encoding="utf-8"))
    pairs = data["pairs"][:count]
    for pair in pairs:
        for side in ("reference", "query"):
            pair[side] = str((source.parent / pair[side]).resolve())
    path = folder / "manifest.json"
    path.write_text(json.dumps({"pairs": pairs}), encoding="utf-8")
    return path


def run(manifest: str | Path, out: Path, store: Path,
        extra: list[str]) -> tuple[float, dict[str, object]]:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "objchange", "evaluate", str(manifest),
                           "--methods", METHODS, "--out", str(out), "--db", str(store),
                           "--quiet", *extra], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"evaluate failed with exit code {done.returncode}: {done.stderr}")
    wall = time.perf_counter() - start
    return wall, json.loads((out / "timings.json").read_text(encoding="utf-8"))


def show(label: str, wall: float, times: dict[str, object]) -> None:
    print(f"  {label}: {wall:7.2f} s wall")
    for kind in ("image", "pair"):
        stages = times[f"{kind}_stages_s"]
        assert isinstance(stages, dict)
        parts = ", ".join(f"{k} {v:.2f}" for k, v in stages.items() if v > 0)
        print(f"    {kind} tasks ({times[f'{kind}s']}): {parts or '-'}")


def main() -> None:
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path, nargs="?", default=DEFAULT_MANIFEST)
    parser.add_argument("--pairs", type=int, default=40, help="pairs taken from the manifest")
    args = parser.parse_args(argv)
    if not args.manifest.is_file():
        raise SystemExit(f"no manifest at {args.manifest}: run benchmarks/make_dev_benchmark.py")
    print(machine.describe())
    with tempfile.TemporaryDirectory(prefix="objchange-warm-") as tmp:
        folder = Path(tmp)
        manifest = sub_manifest(args.manifest, args.pairs, folder)
        store = folder / "store.sqlite"
        cold_s, cold = run(manifest, folder / "cold", store, extra)
        warm_s, warm = run(manifest, folder / "warm", store, extra)
    print(f"{args.pairs} pairs, methods {METHODS}, options {extra or '-'}")
    show("cold (empty store)", cold_s, cold)
    show("warm (store filled)", warm_s, warm)
    print(f"  warm is {cold_s / warm_s:.1f}x faster than cold")
    print("(2 cores shared with other work while measuring: figures are noisy)")


if __name__ == "__main__":
    main()
