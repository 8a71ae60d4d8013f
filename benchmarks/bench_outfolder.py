"""The output folder (issues 19 / 20): the time to write one detection's set, and batch
``detect`` against one process per pair.

1. A set of detect's size (six files, about 600 kB: loc.npy, three PNGs, mask.png, result.json)
   written into a folder that holds ``--others`` other files, repeated, the variants
   interleaved: :func:`objchange.io.atomic.write_set` (files written in place, journal, marker
   last), plain per-file :func:`objchange.io.atomic.write_bytes` (no set guarantee: the
   baseline) and, with ``--old PATH`` (an older ``atomic.py``, e.g. main's before this change),
   its folder-swapping ``write_folder``.
2. ``--pairs N``: N CDnet pairs with ``--method`` by ``detect --pairs`` in one process against N
   ``objchange detect`` processes (model loading and start-up paid per pair), in turn.

    python benchmarks/bench_outfolder.py --others 0 1000 --repeat 30 [--old OLD_ATOMIC.py]
    python benchmarks/bench_outfolder.py --pairs 8 --method pointwise
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

import machine
from objchange.io import atomic

FRAMES = machine.SHARED / "data/cdnet2014/baseline/pedestrians/input"


def detection_set(rng: np.random.Generator) -> dict[str, bytes]:
    """Six files of detect's sizes (incompressible bytes; the contents do not matter)."""
    sizes = {"loc.npy": 2_816, "mask.png": 1_237, "overlay.png": 111_583,
             "panel.png": 269_744, "top_cells.png": 124_231, "result.json": 88_103}
    return {n: rng.integers(0, 256, s, dtype=np.uint8).tobytes() for n, s in sizes.items()}


def load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location("old_atomic", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench_writes(others: int, repeat: int, old: ModuleType | None) -> None:
    rng = np.random.default_rng(0)
    files = detection_set(rng)
    record = {"method": "bench"}
    data = {n: d for n, d in files.items() if n != "result.json"}
    variants: dict[str, Callable[[Path], object]] = {
        "write_set": lambda out: atomic.write_set(out, data, record),
        "write_bytes each": lambda out: [atomic.write_bytes(out / n, d)
                                         for n, d in files.items()],
    }
    if old is not None:
        variants["old write_folder"] = lambda out: old.write_folder(out, files)
    with tempfile.TemporaryDirectory(prefix="bench-outfolder-") as tmp:
        folders = {}
        for name in variants:
            out = Path(tmp) / name.replace(" ", "_")
            out.mkdir()
            for k in range(others):
                (out / f"other{k}.txt").write_bytes(b"x" * 100)
            folders[name] = out
        times: dict[str, list[float]] = {n: [] for n in variants}
        for _ in range(repeat):
            for name, fn in variants.items():
                start = time.perf_counter()
                fn(folders[name])
                times[name].append(time.perf_counter() - start)
    base = statistics.median(times["write_bytes each"])
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"  others {others:5d}  {name:18s} median {1000 * med:7.2f} ms  min "
              f"{1000 * min(ts):7.2f} ms  ratio to write_bytes each {med / base:5.2f}")


def bench_pairs(count: int, method: str, long_side: int | None) -> None:
    images = sorted(FRAMES.glob("in*.jpg"))[300:300 + count + 1]
    pairs = [(images[0], q) for q in images[1:count + 1]]
    extra = ["--method", method, "--quiet", "--no-pictures"]
    if long_side:
        extra += ["--long-side", str(long_side)]
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2")}
    with tempfile.TemporaryDirectory(prefix="bench-outfolder-") as tmp:
        csv = Path(tmp) / "pairs.csv"
        csv.write_text("reference,query\n" + "".join(f"{r},{q}\n" for r, q in pairs))
        for turn in range(2):
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "objchange", "detect", "--pairs", str(csv),
                            "--out", f"{tmp}/batch{turn}", *extra], check=True, env=env)
            batch = time.perf_counter() - start
            start = time.perf_counter()
            for k, (r, q) in enumerate(pairs):
                subprocess.run([sys.executable, "-m", "objchange", "detect", str(r), str(q),
                                "--out", f"{tmp}/single{turn}-{k}", *extra], check=True, env=env)
            single = time.perf_counter() - start
            print(f"  turn {turn}: {count} pairs, {method}: one process {batch:6.1f} s "
                  f"({batch / count:5.2f} s a pair), {count} processes {single:6.1f} s "
                  f"({single / count:5.2f} s a pair); ratio {single / batch:4.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--others", type=int, nargs="*", default=[0, 1000])
    parser.add_argument("--repeat", type=int, default=30)
    parser.add_argument("--old", type=Path, default=None, help="an older atomic.py to compare")
    parser.add_argument("--pairs", type=int, default=0)
    parser.add_argument("--method", default="pointwise")
    parser.add_argument("--long-side", type=int, default=None)
    args = parser.parse_args()
    print(machine.describe())
    print(f"load average {os.getloadavg()[0]:.2f}")
    if args.pairs:
        bench_pairs(args.pairs, args.method, args.long_side)
    else:
        old = load(args.old) if args.old else None
        for others in args.others:
            bench_writes(others, args.repeat, old)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
