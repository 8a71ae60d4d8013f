"""Images per second through ``objchange index`` (the CNN components), batch 1 against larger
batches.

Indexes the same 8 development images (KITTI frames, 1226 x 370, working size 1024 x 320) into a
fresh store for each batch size, with the supervised method's components (LCF and YOLO) and the
YOLO backend given (default: both "opencv", which runs one image per pass, and "torch", which
batches). Batch sizes are timed in interleaved rounds (the best of each kept); each figure is
also a ratio to batch 1 of the same backend in the same run.

Run: .venv/bin/python benchmarks/bench_throughput.py [--rounds 2] [--backends opencv,torch]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import machine
from objchange.cli import main as cli

BATCHES = (1, 2, 4, 8)


def index_seconds(images: list[Path], batch: int, backend: str, folder: Path) -> float:
    store = folder / f"store-{backend}-{batch}-{time.perf_counter_ns()}.sqlite"
    start = time.perf_counter()
    code = cli(["index", *map(str, images), "--db", str(store), "--methods", "supervised",
                "--batch", str(batch), "--yolo-backend", backend, "--quiet"])
    if code != 0:
        raise SystemExit(f"index failed with exit code {code}")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2, help="interleaved timing rounds")
    parser.add_argument("--backends", default="opencv,torch", help="YOLO backends to run")
    args = parser.parse_args()
    print(machine.describe())
    frames = sorted((machine.SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1/image_l")
                    .glob("*.png"))[:8]
    if len(frames) < 8:
        raise SystemExit("expected 8 KITTI frames under ../shared/data")
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    with tempfile.TemporaryDirectory(prefix="objchange-throughput-") as tmp:
        folder = Path(tmp)
        index_seconds(frames[:1], 1, backends[0], folder)  # load the models' files once
        best = {(b, k): float("inf") for b in backends for k in BATCHES}
        for _ in range(args.rounds):
            for key in best:
                best[key] = min(best[key], index_seconds(frames, key[1], key[0], folder))
    for backend in backends:
        base = len(frames) / best[(backend, 1)]
        for batch in BATCHES:
            rate = len(frames) / best[(backend, batch)]
            print(f"  yolo {backend:<6} batch {batch}: {rate:5.2f} images/s "
                  f"({rate / base:4.2f}x batch 1; model loading included)")
    print("(2 cores shared with other work while measuring: figures are noisy)")


if __name__ == "__main__":
    main()
