"""YOLO's network input on small frames: which input size finds the changed objects?

For the queries of development manifests (``--step``: every n-th pair), YOLOv3-tiny (OpenCV
DNN, confidence ``--confidence``, low to see the scores) on the image as decoded at each
``--sizes`` network input (``own``: its own size rounded to 32, what
:func:`objchange.change_stage.native_detections` runs; ``WxH``: that input, e.g. the 1024 x 768
the ``yolo`` component gets for a 320 x 240 frame enlarged to its working image). Prints per
size the recall of the counted ground-truth change boxes (those of at least 0.1 % of the image)
by a box at IoU >= 0.5, the best matching scores, the boxes per image and the seconds per
image (this machine, loaded).

Run: .venv/bin/python benchmarks/bench_yolo_input_size.py /work/devdata/traffic.json [--step 3]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from machine import describe
from objchange.components.yolo.detector import YoloDetector
from objchange.core.boxes import iou_matrix
from objchange.core.image import read_image
from objchange.io.manifest import load_manifest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("manifests", nargs="+", type=Path)
    parser.add_argument("--step", type=int, default=3)
    parser.add_argument("--confidence", type=float, default=0.05)
    parser.add_argument("--sizes", default="own,416x320,640x480,1024x768")
    args = parser.parse_args(argv)
    print(describe())
    for path in args.manifests:
        pairs = load_manifest(path).pairs[::args.step]
        for size in args.sizes.split(","):
            shape = None if size == "own" else tuple(int(v) for v in size.split("x"))
            network = YoloDetector(input_size=shape, confidence=args.confidence,  # type: ignore
                                   backend="opencv")
            found = total = boxes = 0
            scores: list[float] = []
            start = time.perf_counter()
            for pair in pairs:
                image = read_image(pair.query)
                height, width = image.shape[:2]
                truth = pair.changes.reshape(-1, 4).astype(np.float64)
                truth = truth[(truth[:, 2] - truth[:, 0]) * (truth[:, 3] - truth[:, 1])
                              >= 1e-3 * width * height]
                detected = network(image)
                boxes += len(detected)
                total += len(truth)
                if len(detected) and len(truth):
                    iou = iou_matrix(truth, detected.xyxy.astype(np.float64))
                    found += int((iou.max(axis=1) >= 0.5).sum())
                    scores += [round(float(detected.scores[row >= 0.5].max()), 2)
                               for row in iou if (row >= 0.5).any()]
            seconds = (time.perf_counter() - start) / max(1, len(pairs))
            print(f"{path.name} input {size}: recall {found}/{total}, matching scores "
                  f"{sorted(scores)}, {boxes / max(1, len(pairs)):.2f} boxes per image, "
                  f"{seconds:.3f} s per image; load average {os.getloadavg()[0]:.1f}",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
