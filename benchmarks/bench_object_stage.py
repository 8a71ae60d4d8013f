"""Online cost of the object stage against the whole query.

For the demo pair, a KITTI stereo pair and a CDnet traffic pair (320 x 240 frames, which the
working size enlarges), ``--repeats`` times, interleaved: one online query
(``ChangeDetector.detect`` with the reference's components in memory and the query's computed:
prepare, LCF, YOLO, BING, the method and the object stage), and the object stage alone on the
same pair (:func:`objchange.change_stage.detect_changes` after the method's run, the components
cached), without and with the detector (a YOLO pass per labelled crop, and one on each image
the working size enlarged: the query's every time, the reference's once). Prints the
medians, their ratio, the CPU and the load average.

Run: .venv/bin/python benchmarks/bench_object_stage.py [--repeats 3] [--method aligned]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from machine import describe
from objchange.change_stage import detect_changes
from objchange.datasets.demo import demo_pair
from objchange.detector import ChangeDetector
from objchange.methods.registry import MethodInputs

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
KITTI = DATA / "kitti-odometry-stereo" / "KITTI_sequence_1"
TRAFFIC = DATA / "cdnet2014" / "cameraJitter" / "traffic" / "input"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--method", default="aligned")
    args = parser.parse_args(argv)
    demo = demo_pair()
    pairs = {"demo": (demo.reference, demo.query),
             "kitti": (KITTI / "image_l/000010.png", KITTI / "image_r/000010.png"),
             "traffic": (TRAFFIC / "in000900.jpg", TRAFFIC / "in001104.jpg")}
    print(describe())
    for name, (reference, query) in pairs.items():
        detector = ChangeDetector(args.method)
        ref = detector.prepare(reference, name="reference")
        detector.analyse(ref)
        whole: list[float] = []
        stage: list[float] = []
        labelled: list[float] = []
        network = detector.components["yolo"].detector  # type: ignore[attr-defined]
        for _ in range(args.repeats):
            qry = detector.prepare(query, name="query")
            start = time.perf_counter()
            detector.detect(ref, qry)
            whole.append(time.perf_counter() - start)
            qry = detector.prepare(query, name="query")
            detector.analyse(qry)
            inputs = MethodInputs(detector.method, detector.components, detector.cache, ref, qry)
            output = detector.method.run(inputs, detector.options)
            start = time.perf_counter()
            detect_changes(inputs, output)
            stage.append(time.perf_counter() - start)
            start = time.perf_counter()
            detect_changes(inputs, output, detector=network)
            labelled.append(time.perf_counter() - start)
            detector.cache.forget(qry)
        w, s = statistics.median(whole), statistics.median(stage)
        c = statistics.median(labelled)
        print(f"{name}: query {w:.3f} s (range {min(whole):.3f}-{max(whole):.3f}), object "
              f"stage {1000 * s:.1f} ms (range {1000 * min(stage):.1f}-{1000 * max(stage):.1f}),"
              f" {100 * s / w:.1f} % of the query; with the detector {1000 * c:.1f} ms, "
              f"{100 * c / w:.1f} %; load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
