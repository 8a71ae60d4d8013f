"""The online query as ``objchange detect --db`` runs it, split into the CNN forward passes and
everything else (decode, resize, hashing, store reads, BING, LOC, rendering, writing).

A reference image is indexed into a fresh store; then each repeat detects a new query frame
from its file against it and writes the result folder (``render.outputs.write_detection``),
exactly as the CLI does: with the pictures, and without them (``detect --no-pictures``: the
grid, result.json and the mask, what a machine reads). The stage seconds come from the
result's own ``timings_s``; the forward passes (the packed VGG-16 stack, the YOLO network's
``forward``) are timed in place, inside each query (:class:`ForwardTimer`), so "outside the
forward passes" = the query's wall time - its two forward passes (each query's own share;
the median is reported with the range). Pairs: the demo pair resized to 1024 x 768 (written as
JPEG files, like a dash cam's) and a KITTI stereo pair (PNG, 1242 x 375).

Run: .venv/bin/python benchmarks/bench_online.py [--repeats 5] [--methods hybrid,aligned]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image

import machine
from objchange.core.resize import resize_rgb
from objchange.datasets.demo import demo_pair
from objchange.detector import ChangeDetector
from objchange.io.store import ReferenceStore
from objchange.render.outputs import write_detection

KITTI = machine.SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1"


def pairs(folder: Path) -> dict[str, tuple[Path, Path]]:
    demo = demo_pair()
    out = {}
    for side, rgb in (("reference", demo.reference), ("query", demo.query)):
        Image.fromarray(resize_rgb(rgb, (1024, 768))).save(folder / f"demo_{side}.jpg",
                                                           quality=90)
    out["demo 1024 x 768 JPEG"] = (folder / "demo_reference.jpg", folder / "demo_query.jpg")
    if KITTI.is_dir():
        out["KITTI 1242 x 375 PNG"] = (KITTI / "image_l/000000.png", KITTI / "image_r/000000.png")
    return out


def new_frame(source: Path, path: Path, k: int) -> Path:
    """A copy of ``source`` with one pixel changed (a new frame: a new content key, so that
    nothing of it is in the cache or the store)."""
    rgb = np.asarray(Image.open(source).convert("RGB")).copy()
    rgb[0, 0] = (k * 37) % 256
    Image.fromarray(rgb).save(path, quality=90)
    return path


class TimedNet:
    """An OpenCV DNN network whose ``forward`` is timed (cv2's objects take no new attributes)."""

    def __init__(self, net: Any, timed: Callable[[Callable[..., Any]], Callable[..., Any]]) -> None:
        self.net = net
        self.setInput = net.setInput
        self.forward = timed(net.forward)


class ForwardTimer:
    """Times the two CNN forward passes where the pipeline runs them: wraps the LCF's VGG-16
    stack (packed or OpenCV) and the YOLO network's ``forward`` (torch or OpenCV) of
    ``detector`` in place; ``seconds``
    sums their wall time (CUDA work waited for) since the last :meth:`take`."""

    def __init__(self, detector: ChangeDetector) -> None:
        lcf = detector.components["lcf"].extractor  # type: ignore[attr-defined]
        yolo = detector.components["yolo"].detector  # type: ignore[attr-defined]
        yolo._load()
        self.seconds = 0.0
        if lcf.engine == "opencv":
            stack, preprocessing = lcf._opencv_stack()
            lcf._stack = (self._timed(stack), preprocessing)
        else:
            lcf.net  # noqa: B018 - loads the network (and its packed stack)
            if lcf._packed is None:
                raise SystemExit("bench_online measures the packed or the opencv LCF engine")
            lcf._packed = self._timed(lcf._packed)
        if yolo._runner is not None:
            yolo._runner.net.forward = self._timed(yolo._runner.net.forward)
        else:
            yolo._net = TimedNet(yolo._net, self._timed)

    def _timed(self, run: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any) -> Any:
            start = time.perf_counter()
            out = run(*args)
            if torch.cuda.is_available():
                torch.cuda.synchronize()
            self.seconds += time.perf_counter() - start
            return out
        return timed

    def take(self) -> float:
        seconds, self.seconds = self.seconds, 0.0
        return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--methods", default="hybrid,aligned")
    args = parser.parse_args()
    print(machine.describe())
    with tempfile.TemporaryDirectory(prefix="objchange-online-") as tmp:
        folder = Path(tmp)
        for label, (ref_path, qry_path) in pairs(folder).items():
            for method, pictures in [(m, p) for m in args.methods.split(",")
                                     for p in (False, True)]:
                store = ReferenceStore(folder / f"{method}.sqlite")
                detector = ChangeDetector(method, store=store)
                detector.analyse(detector.prepare(ref_path))
                forward = ForwardTimer(detector)
                runs: list[dict[str, float]] = []
                for k in range(args.repeats + 1):  # the first run loads what is lazy
                    frame = new_frame(qry_path, folder / f"frame{k}{qry_path.suffix}", k)
                    forward.take()
                    start = time.perf_counter()
                    reference = detector.prepare(ref_path, name="reference")
                    query = detector.prepare(frame, name="query")
                    result = detector.detect(reference, query)
                    _, result = write_detection(result, reference.rgb if pictures else None,
                                                query.rgb if pictures else None,
                                                folder / "out", top=0.1)
                    wall = time.perf_counter() - start
                    detector.cache.forget(query)
                    if k:
                        runs.append({**result.timings, "wall": wall, "forward": forward.take()})
                store.close()
                stages = {name: statistics.median(r[name] for r in runs) for name in runs[0]}
                outside = [(r["wall"] - r["forward"]) / r["wall"] for r in runs]
                parts = ", ".join(f"{name} {1e3 * s:.0f}" for name, s in stages.items()
                                  if name not in ("total", "wall", "forward") and s > 0)
                kind = "with" if pictures else "no"
                print(f"{label}, {method}, {kind} pictures: online {1e3 * stages['wall']:.0f} ms "
                      f"(medians of {args.repeats}; stages ms: {parts}); the two forward "
                      f"passes, timed where they run: {1e3 * stages['forward']:.0f} ms; outside "
                      f"them {1e3 * (stages['wall'] - stages['forward']):.0f} ms = "
                      f"{100 * statistics.median(outside):.1f} % (per query: "
                      f"{min(outside) * 100:.1f} - {max(outside) * 100:.1f} %)")
    print("(2 cores shared with other work while measuring: figures are noisy)")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
