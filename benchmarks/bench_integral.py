"""Box means of 2,500 boxes x 512 channels on a 32 x 24 map: integral image vs brute force.

Run: .venv/bin/python benchmarks/bench_integral.py
"""

from __future__ import annotations

import os
import time

import numpy as np

from machine import cpu_model
from objchange.core.integral import FeatureMap


def brute_force_means(data: np.ndarray, stride: float, boxes: np.ndarray) -> np.ndarray:
    """Exact area-weighted means by looping over boxes and their overlapped cells."""
    c, h, w = data.shape
    out = np.zeros((len(boxes), c))
    for n, (x1, y1, x2, y2) in enumerate(boxes / stride):
        total, area = np.zeros(c), 0.0
        for i in range(max(0, int(np.floor(y1))), min(h, int(np.ceil(y2)))):
            fy = min(y2, i + 1) - max(y1, i)
            for j in range(max(0, int(np.floor(x1))), min(w, int(np.ceil(x2)))):
                a = fy * (min(x2, j + 1) - max(x1, j))
                total += a * data[:, i, j]
                area += a
        out[n] = total / area
    return out


def main() -> None:
    rng = np.random.default_rng(0)
    data = rng.standard_normal((512, 24, 32)).astype(np.float32)
    fmap = FeatureMap(data, 32.0)
    xy = rng.uniform(0, [900, 650], size=(2500, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(20, 200, size=(2500, 2))], axis=1)
    repeats = 20
    t0 = time.perf_counter()
    for _ in range(repeats):
        got = fmap.integral().box_means(boxes)
    t_integral = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    ii = fmap.integral()
    t_table = time.perf_counter() - t0
    t0 = time.perf_counter()
    want = brute_force_means(data, 32.0, boxes)
    t_brute = time.perf_counter() - t0
    err = float(np.abs(got - want).max())
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, numpy {np.__version__}")
    print(f"integral table alone:           {1e3 * t_table:8.2f} ms")
    print(f"integral image, 2500 x 512:     {1e3 * t_integral:8.2f} ms (incl. table)")
    print(f"brute force, 2500 x 512:        {1e3 * t_brute:8.2f} ms")
    print(f"speed-up {t_brute / t_integral:.0f}x, max |difference| {err:.2e}")
    assert ii.table.shape == (25, 33, 512)


if __name__ == "__main__":
    main()
