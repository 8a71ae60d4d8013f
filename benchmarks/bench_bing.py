"""Seconds per 1024 x 768 image: our BING vs OpenCV's cv2.saliency.ObjectnessBING, same model
(the VOC 2007 reference in ../shared/models/bing-voc2007) and colour space, in one run.

Run: .venv/bin/python benchmarks/bench_bing.py [--repeats 7]

OpenCV re-reads the model files and writes bb.txt on every call; besides its wall time, its own
"predicting" timer (printed by OpenCV, model loading and file writing excluded) is reported.
Each figure is the median over the repeats, after one warm-up call (which compiles our numba
NMS). Both use one thread (cv2.setNumThreads(1)) so the ratio does not depend on the core count.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from objchange.components.bing.detect import load_bing
from objchange.components.bing.model import COLOR_SPACES
from objchange.core.image import read_image
from objchange.core.resize import resize_rgb

# Test oracles live in tests/.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bing_opencv import opencv_bing

SHARED = Path(__file__).resolve().parents[2] / "shared"
IMAGE = SHARED / "data" / "PennFudanPed" / "PNGImages" / "FudanPed00001.png"
MODELS = SHARED / "models" / "bing-voc2007"
_TIMER = re.compile(r"Average time for predicting an image \((\w+)\) is ([0-9.eE+-]+)s")


def opencv_timed(image: np.ndarray, color: str, folder: Path) -> tuple[float, float, int]:
    """(wall seconds, OpenCV's own predict seconds, boxes) of one OpenCV call, its C-level
    stdout captured through a file."""
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / "stdout.txt"
    saved = os.dup(1)
    with open(log, "wb") as fh:
        os.dup2(fh.fileno(), 1)
        try:
            t0 = time.perf_counter()
            boxes, _ = opencv_bing(image, MODELS, (color,), folder)  # type: ignore[arg-type]
            wall = time.perf_counter() - t0
        finally:
            os.dup2(saved, 1)
            os.close(saved)
    found = _TIMER.search(log.read_text())
    return wall, float(found.group(2)) if found else float("nan"), len(boxes)


def main() -> int:
    import cv2

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    image = resize_rgb(read_image(IMAGE), (1024, 768))
    print(f"image: {IMAGE.name} resized to 1024 x 768; model: {MODELS}; "
          f"median of {args.repeats} runs, 1 thread")
    print(f"{'colour':7} {'ours s':>8} {'opencv wall s':>14} {'opencv predict s':>17} "
          f"{'ours/wall':>10} {'ours/predict':>13} {'boxes':>6}")
    with tempfile.TemporaryDirectory(prefix="bench-bing-") as tmp:
        for color in COLOR_SPACES:
            folder = Path(tmp) / color
            ours = load_bing(MODELS, color=color)
            ours(image)
            opencv_timed(image, color, folder)
            t_ours, t_wall, t_pred = [], [], []
            n = 0
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                n = len(ours(image))
                t_ours.append(time.perf_counter() - t0)
                wall, pred, _ = opencv_timed(image, color, folder)
                t_wall.append(wall)
                t_pred.append(pred)
            mo, mw, mp = (statistics.median(t) for t in (t_ours, t_wall, t_pred))
            print(f"{color:7} {mo:8.4f} {mw:14.4f} {mp:17.4f} {mo / mw:10.2f} {mo / mp:13.2f} "
                  f"{n:6d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
