"""What the pixel-level refinement costs of an online query (issue 21).

For a TSUNAMI pair (1024 x 224, the working size itself) and the demo pair resized to 1024 x 768,
a detector of the default method with the reference's components in memory detects the query
(an array: its components computed each time, as online) with and without the refinement,
interleaved; the refinement alone (:func:`objchange.detector.query_pixel_map`) is timed on the
same grid. Medians of ``--repeats``; the share is the refinement's median over the median
query with it.

Run: PYTHONPATH=src .venv/bin/python benchmarks/bench_refine.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import machine
from objchange.core.image import read_image
from objchange.core.prepare import prepare_image
from objchange.core.resize import resize_rgb
from objchange.datasets.demo import demo_pair
from objchange.detector import DEFAULT_REFINE, ChangeDetector, query_pixel_map

TSUNAMI = machine.SHARED / "data/pcd/TSUNAMI-dev"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(machine.describe())
    print(f"load average before: {os.getloadavg()}")
    demo = demo_pair()
    pairs = {
        "TSUNAMI 1024 x 224": (read_image(TSUNAMI / "t0/00000050.jpg"),
                               read_image(TSUNAMI / "t1/00000050.jpg")),
        "demo 1024 x 768": (resize_rgb(demo.reference, (1024, 768)),
                            resize_rgb(demo.query, (1024, 768))),
    }
    for label, (reference, query) in pairs.items():
        with_refine = ChangeDetector()
        without = ChangeDetector(components=with_refine.components, refine=None)
        ref = with_refine.prepare(reference, name="reference")
        for detector in (with_refine, without):
            detector.detect(ref, query)  # the reference's components, once per cache
        times: dict[str, list[float]] = {"with": [], "without": [], "refine": []}
        for _ in range(args.repeats):
            for name, detector in (("with", with_refine), ("without", without)):
                start = time.perf_counter()
                result = detector.detect(ref, query)
                times[name].append(time.perf_counter() - start)
            prepared = prepare_image(query)
            start = time.perf_counter()
            query_pixel_map(result.loc, prepared, DEFAULT_REFINE)
            times["refine"].append(time.perf_counter() - start)
        med = {k: statistics.median(v) for k, v in times.items()}
        print(f"{label}: query with refinement {1000 * med['with']:.0f} ms, without "
              f"{1000 * med['without']:.0f} ms, refinement alone {1000 * med['refine']:.1f} ms "
              f"({min(times['refine']) * 1000:.1f} - {max(times['refine']) * 1000:.1f}) = "
              f"{100 * med['refine'] / med['with']:.1f} % of the query")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
