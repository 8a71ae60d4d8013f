"""Per-stage seconds of one 1024 x 768 pair for every method, reference computed vs from the store.

The pair: the demo pair (scikit-image's motorcycle stereo views, a cat pasted into the query)
resized to 1024 x 768. Stages: prepare (decode, resize, hash), proposals (YOLO, BING), features
(VGG-16 LCF forward / dense descriptors), LOC (box features by integral image, NN search, grid).
Online time = query stages + reference (computed, or read from the store) + LOC; the last two
columns are the shares of the stored-reference online time that are not the VGG-16 forward pass,
and not the VGG-16 or YOLO forward passes.

Run: .venv/bin/python benchmarks/bench_detect.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from machine import describe
from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.core.resize import resize_rgb
from objchange.datasets.demo import demo_pair
from objchange.detector import ChangeDetector
from objchange.io.store import ReferenceStore
from objchange.methods.registry import all_methods


def best(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times) if repeats > 1 else statistics.fmean(times)


def component_time(components: ComponentSet, image: PreparedImage, comp: str,
                   repeats: int) -> float:
    """Seconds to compute one component of one image."""
    return best(lambda: components[comp].compute(image), repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    pair = demo_pair()
    ref_rgb = resize_rgb(pair.reference, (1024, 768))
    qry_rgb = resize_rgb(pair.query, (1024, 768))
    components = ComponentSet()
    cache = ComponentCache(components)
    t_prepare = best(lambda: prepare_image(qry_rgb), args.repeats)
    ref, qry = prepare_image(ref_rgb), prepare_image(qry_rgb)
    comps = ("lcf", "yolo", "bing", "sift", "opponentsift", "huesift")
    for c in comps:  # load the models and warm up
        components[c].compute(qry)
    t = {c: component_time(components, qry, c, args.repeats) for c in comps}

    with tempfile.TemporaryDirectory() as tmp:
        store = ReferenceStore(Path(tmp) / "store.sqlite")
        stored = ComponentCache(components, store)
        stored.ensure(ref, [components[c] for c in comps])

        def read_back(c: str) -> float:
            def run() -> None:
                stored.forget(ref)
                stored.get(ref, components[c])
            return best(run, args.repeats)

        t_store = {c: read_back(c) for c in comps}
        store.close()

    print(describe())
    print(f"pair: 1024 x 768 (demo pair resized); best of {args.repeats}; prepare "
          f"{1e3 * t_prepare:.1f} ms per image")
    print("per image: " + ", ".join(f"{c} {t[c]:.3f} s (store read {t_store[c] * 1e3:.1f} ms)"
                                    for c in comps))
    header = (f"{'method':<13}{'proposals':>10}{'features':>10}{'LOC':>9}"
              f"{'online, ref computed':>22}{'online, ref stored':>20}{'not VGG':>9}"
              f"{'not VGG/YOLO':>14}")
    print(header)
    print("-" * len(header))
    for spec in all_methods():
        method, needed = spec.name, spec.components
        det = ChangeDetector(method, cache=cache)
        det.analyse(ref)
        det.analyse(qry)
        t_loc = best(lambda d=det: d.detect(ref, qry), args.repeats)
        proposals = sum(t[c] for c in needed if c in ("yolo", "bing"))
        features = sum(t[c] for c in needed if c not in ("yolo", "bing"))
        query_side = t_prepare + proposals + features
        computed = query_side + (t_prepare + proposals + features) + t_loc
        from_store = query_side + t_prepare + sum(t_store[c] for c in needed) + t_loc
        vgg = t["lcf"] if "lcf" in needed else 0.0
        yolo = t["yolo"] if "yolo" in needed else 0.0
        print(f"{method:<13}{proposals:>10.3f}{features:>10.3f}{t_loc:>9.3f}"
              f"{computed:>22.3f}{from_store:>20.3f}"
              f"{100 * (from_store - vgg) / from_store:>8.1f}%"
              f"{100 * (from_store - vgg - yolo) / from_store:>13.1f}%")


if __name__ == "__main__":
    main()
