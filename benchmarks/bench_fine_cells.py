"""Cost of ``aligned``'s local cells on the finer map (issue 21, third round): the two windows
(1 and :data:`~objchange.methods.aligned.WIDE_RADIUS` grid cells) on the stride-32 pool5 map
(:func:`~objchange.core.local_loc.aligned_cell_distance`) against the stride-16 conv5_3 map
(:func:`~objchange.core.local_loc.fine_cell_distances`, both windows from one
matrix product), interleaved, medians of ``--repeats``,
on random unit maps of the working sizes given (the identity map only; a found homography
doubles both).

    PYTHONPATH=src python benchmarks/bench_fine_cells.py --sizes 1024x224,1024x768 --repeats 5
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from machine import describe
from objchange.core.integral import FeatureMap
from objchange.core.local_loc import aligned_cell_distance
from objchange.methods.aligned import WIDE_RADIUS, WINDOW_RADIUS


def unit_map(rng: np.random.Generator, h: int, w: int, stride: float) -> FeatureMap:
    x = np.maximum(rng.normal(size=(512, h, w)), 0).astype(np.float32)
    return FeatureMap(x / np.linalg.norm(x, axis=0, keepdims=True), stride)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1024x224,1024x768")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--coarse-only", action="store_true",
                        help="time the pool5 windows only (e.g. on an older checkout)")
    args = parser.parse_args()
    print(describe(), "load", os.getloadavg())
    rng = np.random.default_rng(0)
    eye = [np.eye(3)]
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        q, r = unit_map(rng, h // 32, w // 32, 32.0), unit_map(rng, h // 32, w // 32, 32.0)
        qf, rf = unit_map(rng, h // 16, w // 16, 16.0), unit_map(rng, h // 16, w // 16, 16.0)
        times: dict[str, list[float]] = {"pool5": [], "conv5_3": []}
        for _ in range(args.repeats):
            t = time.perf_counter()
            for radius in (WINDOW_RADIUS, WIDE_RADIUS):
                aligned_cell_distance(q, r, eye, radius=radius)
            times["pool5"].append(time.perf_counter() - t)
            if args.coarse_only:
                continue
            from objchange.core.local_loc import fine_cell_distances

            t = time.perf_counter()
            fine_cell_distances(qf, rf, eye, q.grid_shape, (WINDOW_RADIUS, WIDE_RADIUS))
            times["conv5_3"].append(time.perf_counter() - t)
        med = {k: 1000 * float(np.median(v)) if v else float("nan") for k, v in times.items()}
        print(f"{size}: pool5 {med['pool5']:.0f} ms, conv5_3 {med['conv5_3']:.0f} ms "
              f"({med['conv5_3'] / med['pool5']:.1f}x)", flush=True)
    print("load", os.getloadavg())


if __name__ == "__main__":
    main()
