"""Sliced (SAHI-style) YOLO inference: does it find more of the small changed objects?

For the queries of development manifests (``--pairs`` per manifest, evenly spaced): YOLO on the
working image as the product runs it (the ``yolo`` component), and that plus ``--tiles`` x
``--tiles`` overlapping tiles (``--overlap`` of a tile) of the working image, each enlarged
``--scale`` times, their boxes mapped back and merged with the whole image's by class-wise NMS
(IoU 0.5). Prints, per manifest and per ``--scores`` threshold on the boxes' scores, the recall
of the ground-truth change boxes (the object metrics' counted boxes:
:func:`objchange.eval.objects.split_truth`) by any box at IoU >= 0.5, the boxes per image, and
the YOLO seconds of each variant (this machine, loaded). ``--side reference`` measures the
references against the manifest's disappeared boxes instead.

Run: .venv/bin/python benchmarks/bench_sliced_yolo.py MANIFEST... [--pairs 15]
     [--side reference] [--scores 0.25,0.05]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np

from machine import describe
from objchange.components.base import ComponentSet
from objchange.components.config import ComponentConfig
from objchange.core.boxes import Boxes, batched_nms, concatenate, iou_matrix
from objchange.core.prepare import prepare_image
from objchange.core.slices import tile_windows
from objchange.eval.objects import split_truth
from objchange.io.manifest import load_manifest


def sliced(detector: object, working: np.ndarray, tiles: int, overlap: float,
           scale: float) -> Boxes:
    parts = []
    for x0, y0, x1, y1 in tile_windows(working.shape[1], working.shape[0], (tiles, tiles),
                                       overlap).tolist():
        big = cv2.resize(working[y0:y1, x0:x1], (round((x1 - x0) * scale),
                                                 round((y1 - y0) * scale)),
                         interpolation=cv2.INTER_LINEAR)
        boxes = detector(np.ascontiguousarray(big))  # type: ignore[operator]
        parts.append(boxes.scaled(1 / scale, 1 / scale).shifted(x0, y0))
    return concatenate(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("manifests", nargs="+", type=Path)
    parser.add_argument("--pairs", type=int, default=15)
    parser.add_argument("--tiles", type=int, default=2)
    parser.add_argument("--overlap", type=float, default=0.2)
    parser.add_argument("--scale", type=float, default=2.0)
    parser.add_argument("--side", choices=("query", "reference"), default="query")
    parser.add_argument("--scores", default="0.25",
                        help="thresholds on the boxes' scores (comma-separated)")
    args = parser.parse_args(argv)
    print(describe())
    component = ComponentSet(ComponentConfig())["yolo"]
    detector = component.detector  # type: ignore[attr-defined]
    for path in args.manifests:
        manifest = load_manifest(path)
        picks = np.linspace(0, len(manifest) - 1, min(args.pairs, len(manifest))).round()
        thresholds = [float(t) for t in args.scores.split(",")]
        found = {(n, t): 0 for n in ("whole", "sliced") for t in thresholds}
        count = {(n, t): 0 for n in ("whole", "sliced") for t in thresholds}
        seconds = {"whole": 0.0, "sliced": 0.0}
        total = 0
        for k in sorted(set(picks.astype(int).tolist())):
            pair = manifest.pairs[k]
            image = prepare_image(pair.query if args.side == "query" else pair.reference,
                                  long_side=1024)
            truth, _ = split_truth(pair.changes if args.side == "query" else pair.disappeared,
                                   image.image_size)
            if not len(truth):
                continue
            sx = image.working_size[0] / image.image_size[0]
            sy = image.working_size[1] / image.image_size[1]
            truth = truth * [sx, sy, sx, sy]
            start = time.perf_counter()
            whole = component.compute(image)
            seconds["whole"] += time.perf_counter() - start
            start = time.perf_counter()
            more = concatenate([whole, sliced(detector, image.working, args.tiles, args.overlap,
                                              args.scale)])
            merged = more[batched_nms(more.xyxy, more.scores, more.labels, iou_threshold=0.5)]
            seconds["sliced"] += time.perf_counter() - start
            total += len(truth)
            for (name, t) in found:
                boxes = {"whole": whole, "sliced": merged}[name]
                boxes = boxes[boxes.scores >= t]
                count[name, t] += len(boxes)
                if len(boxes):
                    hit = iou_matrix(truth, boxes.xyxy).max(axis=1) >= 0.5
                    found[name, t] += int(hit.sum())
        images = len(set(picks.astype(int).tolist()))
        for t in thresholds:
            print(f"{path.name} {args.side} scores >= {t:g}: {total} boxes; recall whole "
                  f"{found['whole', t] / total:.3f}, whole + {args.tiles}x{args.tiles} tiles "
                  f"x{args.scale:g} {found['sliced', t] / total:.3f}; boxes per image "
                  f"{count['whole', t] / images:.1f} / {count['sliced', t] / images:.1f}")
        print(f"{path.name}: YOLO s per image {seconds['whole'] / images:.3f} / "
              f"+{seconds['sliced'] / images:.3f}; load {os.getloadavg()[0]:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
