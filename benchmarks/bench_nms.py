"""Greedy box NMS: objchange's vectorised numpy NMS (:func:`objchange.core.boxes.greedy_nms_sorted`)
against the same greedy loop compiled with numba (what 0.1.x ran), on random boxes; and what
loading numba for that loop costs a new process (a warm ``evaluate`` paid it once).

Run: .venv/bin/python benchmarks/bench_nms.py
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import cast

import numpy as np
from numpy.typing import NDArray

import machine
from objchange.core.boxes import greedy_nms_sorted

LOOP = '''
import numpy as np

def loop(boxes, iou_threshold):
    n = boxes.shape[0]
    suppressed = np.zeros(n, np.bool_)
    keep = np.empty(n, np.int64)
    k = 0
    for i in range(n):
        if suppressed[i]:
            continue
        keep[k] = i
        k += 1
        x1, y1, x2, y2 = boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3]
        area_i = (x2 - x1) * (y2 - y1)
        for j in range(i + 1, n):
            if suppressed[j]:
                continue
            iw = min(x2, boxes[j, 2]) - max(x1, boxes[j, 0])
            ih = min(y2, boxes[j, 3]) - max(y1, boxes[j, 1])
            if iw <= 0 or ih <= 0:
                continue
            inter = iw * ih
            union = area_i + (boxes[j, 2] - boxes[j, 0]) * (boxes[j, 3] - boxes[j, 1]) - inter
            if union > 0 and inter / union > iou_threshold:
                suppressed[j] = True
    return keep[:k]
'''


def compiled_loop() -> Callable[[NDArray[np.float64], float], NDArray[np.int64]]:
    import numba

    namespace: dict[str, object] = {}
    exec(LOOP, namespace)  # the benchmark's own reference loop
    return cast(Callable[[NDArray[np.float64], float], NDArray[np.int64]],
                numba.njit(nogil=True)(namespace["loop"]))


def random_boxes(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    xy = rng.uniform(0, 1000, (n, 2))
    return np.concatenate([xy, xy + rng.uniform(50, 150, (n, 2))], axis=1)


def main() -> None:
    print(machine.describe())
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import numba"], check=True)
    bare = time.perf_counter() - start
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import numpy"], check=True)
    print(f"a new process importing numba: {bare:.2f} s (numpy alone "
          f"{time.perf_counter() - start:.2f} s)")
    compiled = compiled_loop()
    rng = np.random.default_rng(0)
    for n in (300, 1000, 2500):
        boxes = random_boxes(rng, n)
        kept = greedy_nms_sorted(boxes, 0.5)
        assert kept.tolist() == compiled(boxes, 0.5).tolist()
        ours = machine.best_of(partial(greedy_nms_sorted, boxes, 0.5), 20)
        theirs = machine.best_of(partial(compiled, boxes, 0.5), 20)
        print(f"{n} boxes ({kept.size} kept): numpy {1e3 * ours:.2f} ms, numba loop "
              f"{1e3 * theirs:.2f} ms (same boxes kept)")


if __name__ == "__main__":
    main()
