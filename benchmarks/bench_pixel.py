"""Pixel-level metrics of 50 pairs of 1024 x 768 masks with 24 x 32 LOC grids: the histogram
counts of objchange.eval.pixel vs thresholding every pixel at every distinct LOC value.

Run: .venv/bin/python benchmarks/bench_pixel.py
"""

from __future__ import annotations

import os
import time

import numpy as np

from machine import cpu_model
from objchange.eval.pixel import PixelF1, pixel_cells


def per_threshold(pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> float:
    """The set-level best F1 by thresholding every pixel at each distinct LOC value."""
    images = [(loc.ravel()[pixel_cells((c.shape[1], c.shape[0]), loc.shape)], c, v)
              for loc, c, v in pairs]
    best = 0.0
    for t in np.unique(np.concatenate([loc.ravel() for loc, _, _ in pairs])):
        tp = fp = fn = 0
        for img, c, v in images:
            pred = img >= t
            tp += int((pred & c & v).sum())
            fp += int((pred & ~c & v).sum())
            fn += int((~pred & c & v).sum())
        best = max(best, 2 * tp / (2 * tp + fp + fn))
    return best


def main() -> None:
    rng = np.random.default_rng(0)
    pairs = []
    for _ in range(50):
        change = np.zeros((768, 1024), bool)
        y, x = rng.integers(0, 600), rng.integers(0, 800)
        change[y:y + 150, x:x + 200] = True
        valid = rng.random((768, 1024)) > 0.05
        pairs.append((np.round(rng.random((24, 32)), 2), change, valid))
    t0 = time.perf_counter()
    acc = PixelF1()
    for k, (loc, change, valid) in enumerate(pairs):
        acc.update(str(k), loc, change, valid)
    fast = acc.compute()
    t1 = time.perf_counter()
    slow = per_threshold(pairs[:2])
    t2 = time.perf_counter()
    check = PixelF1()
    for k, (loc, change, valid) in enumerate(pairs[:2]):
        check.update(str(k), loc, change, valid)
    pixel, overall = check.compute().best, fast.best
    assert pixel is not None and overall is not None
    assert abs(pixel.F1 - slow) < 1e-12
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, numpy {np.__version__}")
    print(f"histogram counts: 50 pairs in {t1 - t0:.2f} s ({1000 * (t1 - t0) / 50:.1f} ms a pair)"
          f"; F1 {overall.F1:.4f}")
    print(f"every threshold, every pixel: 2 pairs in {t2 - t1:.2f} s "
          f"({1000 * (t2 - t1) / 2:.0f} ms a pair); the same F1 on those 2 pairs")


if __name__ == "__main__":
    main()
