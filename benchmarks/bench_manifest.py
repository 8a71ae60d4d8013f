"""Validation time of a large pair manifest (``load_manifest``): CPU and wall seconds, and CPU
microseconds a pair (the CPU time of this process: on a loaded machine the wall time mostly
measures the other processes).

Writes, once, a manifest of ``--pairs`` pairs over ``--images`` distinct small PNG images (each
pair: the next image as the query, two change boxes; a change mask every ``--mask-every`` pairs,
one of 8 shared masks) under ``--folder``, then times ``load_manifest`` with and without the image
checks. Run with the sources to measure first on the path (``PYTHONPATH=src``; main's checkout
for the baseline, in the same session), e.g.::

    PYTHONPATH=src python benchmarks/bench_manifest.py --pairs 1000000 --images 1000
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from PIL import Image

from machine import describe


def make_manifest(folder: Path, pairs: int, images: int, mask_every: int) -> Path:
    path = folder / f"m{pairs}-{images}.json"
    if path.exists():
        return path
    (folder / "img").mkdir(parents=True, exist_ok=True)
    for k in range(images):
        Image.fromarray(np.zeros((48, 64), np.uint8)).save(folder / f"img/{k}.png")
    for k in range(8):
        Image.fromarray(np.zeros((48, 64), np.uint8)).save(folder / f"img/mask{k}.png")
    records = []
    for i in range(pairs):
        rec: dict[str, object] = {"id": f"p{i}", "reference": f"img/{i % images}.png",
                                  "query": f"img/{(i + 1) % images}.png",
                                  "changes": [[1, 1, 10, 10], [5, 5, 20.5, 30]]}
        if mask_every and i % mask_every == 0:
            rec["change_mask"] = f"img/mask{i % 8}.png"
        records.append(rec)
    path.write_text(json.dumps({"pairs": records}))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=100_000)
    parser.add_argument("--images", type=int, default=1000)
    parser.add_argument("--mask-every", type=int, default=10)
    parser.add_argument("--folder", type=Path, default=Path("/tmp/objchange-bench-manifest"))
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    from objchange.io.manifest import load_manifest

    path = make_manifest(args.folder, args.pairs, args.images, args.mask_every)
    print(describe())
    print(f"manifest {path}: {args.pairs} pairs, {args.images} distinct images, "
          f"{path.stat().st_size / 1e6:.0f} MB; load average {os.getloadavg()[0]:.1f}")
    for _ in range(args.repeat):
        for check_images in (False, True):
            start, cpu = time.perf_counter(), time.process_time()
            manifest = load_manifest(path, check_images=check_images)
            cpu, wall = time.process_time() - cpu, time.perf_counter() - start
            print(f"check_images={check_images}: CPU {cpu:.1f} s ({cpu / len(manifest) * 1e6:.1f} "
                  f"us a pair), wall {wall:.1f} s (load average {os.getloadavg()[0]:.1f})",
                  flush=True)


if __name__ == "__main__":
    main()
