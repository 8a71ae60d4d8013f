"""Seconds to draw a detection's overlay and panel without change objects (``changes=None``, the
top proposals) and with five, and the ground-truth picture against the plain truth mask it
replaced (drawn and encoded: PNG as before, JPEG as now), on the demo pair scaled to 1024 x 691
and on its 480 px thumbnails (what ``evaluate`` draws on). Variants interleaved, median of the
repeats, the load average printed.

    PYTHONPATH=src:benchmarks python benchmarks/bench_pictures.py [--repeats 15]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from machine import describe
from objchange.changes import ChangeObject, Changes
from objchange.components.thumbnail import shrink
from objchange.core.boxes import Boxes
from objchange.core.resize import resize_rgb
from objchange.datasets.demo import CHANGE_BOX, demo_pair
from objchange.io.image_files import encode_image
from objchange.render.outputs import overlay_picture, panel_picture, truth_picture
from objchange.render.pictures import mask_image
from objchange.result import ChangeResult


def result_for(size: tuple[int, int], rng: np.random.Generator) -> ChangeResult:
    """A result over a ``size`` image: random LOC, 200 random proposals."""
    w, h = size
    xy = rng.uniform(0, [w, h], (200, 2))
    wh = rng.uniform(30, 200, (200, 2))
    boxes = np.clip(np.hstack([xy, xy + wh]), 0, [w, h, w, h]).astype(np.float32)
    loc = rng.uniform(0, 1, 200).astype(np.float32)
    objects = Boxes(boxes, np.ones(200, np.float32), np.full(200, -1, np.int64),
                    np.zeros(200, np.int8), data={"loc": loc})
    grid = rng.uniform(0, 1, (max(1, round(h / 32)), max(1, round(w / 32)))).astype(np.float32)
    return ChangeResult("aligned", grid, objects, size, size, size)


def five(size: tuple[int, int]) -> Changes:
    s = size[0] / 741
    boxes = [CHANGE_BOX, (420, 100, 520, 260), (560, 60, 700, 200), (100, 20, 220, 120),
             (300, 350, 400, 460)]
    kinds = ["appeared", "changed", "disappeared", "appeared", "appeared"]
    return Changes(tuple(ChangeObject(tuple(v * s for v in b), k,  # type: ignore[arg-type]
                                      "reference" if k == "disappeared" else "query", "person",
                                      0.9 - 0.1 * n)
                         for n, (b, k) in enumerate(zip(boxes, kinds, strict=True))), 0.9, 0.5)


def variants_for(reference: NDArray[np.uint8], query: NDArray[np.uint8],
                 rng: np.random.Generator) -> dict[str, Callable[[], object]]:
    """{name: what it draws} on this pair."""
    size = (int(query.shape[1]), int(query.shape[0]))
    result = result_for(size, rng)
    changes = five(size)
    truth = result.loc > 0.8

    def pictures(c: Changes | None) -> Callable[[], NDArray[np.uint8]]:
        return lambda: panel_picture(reference, query, overlay_picture(
            result, query, changes=c), changes=c)

    return {
        "overlay + panel, changes=None": pictures(None),
        "overlay + panel, 5 change objects": pictures(changes),
        "truth.png: the mask (before), drawn and encoded": lambda: encode_image(
            mask_image(truth, *size)),
        "truth.png: boxes over the query, drawn and encoded": lambda: encode_image(
            truth_picture(query, truth, [CHANGE_BOX], size)),
        "truth.jpg: boxes over the query, drawn and encoded": lambda: encode_image(
            truth_picture(query, truth, [CHANGE_BOX], size), image_format="JPEG"),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    print(describe())
    rng = np.random.default_rng(0)
    pair = demo_pair()
    for label, reference, query in (
            ("1024 x 691", resize_rgb(pair.reference, (1024, 691)),
             resize_rgb(pair.query, (1024, 691))),
            ("480 px thumbnails", shrink(pair.reference), shrink(pair.query))):
        variants = variants_for(reference, query, rng)
        times: dict[str, list[float]] = {k: [] for k in variants}
        for _ in range(args.repeats):
            for name, draw in variants.items():
                start = time.perf_counter()
                draw()
                times[name].append(time.perf_counter() - start)
        base = statistics.median(times["overlay + panel, changes=None"])
        print(f"{label} (load average {os.getloadavg()[0]:.1f}):")
        for name, ts in times.items():
            m = statistics.median(ts)
            print(f"  {name}: {1000 * m:.1f} ms ({m / base:.2f}x overlay + panel without)")


if __name__ == "__main__":
    main()
