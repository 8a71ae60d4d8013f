"""Sliced (SAHI-style) YOLO inference: does it find more of the small changed objects?

For the queries of development manifests (``--pairs`` per manifest, evenly spaced): YOLO on the
working image as the product runs it (the ``yolo`` component), and that plus ``--tiles`` x
``--tiles`` overlapping tiles (``--overlap`` of a tile) of the working image, each enlarged
``--scale`` times, their boxes mapped back and merged with the whole image's by class-wise NMS
(IoU 0.5). Prints, per manifest, the recall of the ground-truth change boxes (the object
metrics' counted boxes: :func:`objchange.eval.objects.split_truth`) by any box at IoU >= 0.5,
the boxes per image, and the YOLO seconds of each variant (this machine, loaded).

Run: .venv/bin/python benchmarks/bench_sliced_yolo.py MANIFEST... [--pairs 15]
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
from objchange.eval.objects import split_truth
from objchange.io.manifest import load_manifest


def sliced(detector: object, working: np.ndarray, tiles: int, overlap: float,
           scale: float) -> Boxes:
    h, w = working.shape[:2]
    tw, th = int(np.ceil(w / (tiles - (tiles - 1) * overlap))), int(
        np.ceil(h / (tiles - (tiles - 1) * overlap)))
    parts = []
    for i in range(tiles):
        for j in range(tiles):
            x0 = min(w - tw, round(j * tw * (1 - overlap)))
            y0 = min(h - th, round(i * th * (1 - overlap)))
            tile = working[y0:y0 + th, x0:x0 + tw]
            big = cv2.resize(tile, (round(tw * scale), round(th * scale)),
                             interpolation=cv2.INTER_LINEAR)
            boxes = detector(np.ascontiguousarray(big))  # type: ignore[operator]
            b = boxes.scaled(1 / scale, 1 / scale)
            parts.append(Boxes(b.xyxy + np.array([x0, y0, x0, y0], np.float32), b.scores,
                               b.labels, b.sources, b.class_names, dict(b.data)))
    return concatenate(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("manifests", nargs="+", type=Path)
    parser.add_argument("--pairs", type=int, default=15)
    parser.add_argument("--tiles", type=int, default=2)
    parser.add_argument("--overlap", type=float, default=0.2)
    parser.add_argument("--scale", type=float, default=2.0)
    args = parser.parse_args(argv)
    print(describe())
    component = ComponentSet(ComponentConfig())["yolo"]
    detector = component.detector  # type: ignore[attr-defined]
    for path in args.manifests:
        manifest = load_manifest(path)
        picks = np.linspace(0, len(manifest) - 1, min(args.pairs, len(manifest))).round()
        found = {"whole": 0, "sliced": 0}
        count = {"whole": 0, "sliced": 0}
        seconds = {"whole": 0.0, "sliced": 0.0}
        total = 0
        for k in sorted(set(picks.astype(int).tolist())):
            pair = manifest.pairs[k]
            image = prepare_image(pair.query, long_side=1024)
            truth, _ = split_truth(pair.changes, image.image_size)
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
            for name, boxes in (("whole", whole), ("sliced", merged)):
                count[name] += len(boxes)
                if len(boxes):
                    found[name] += int((iou_matrix(truth, boxes.xyxy).max(axis=1) >= 0.5).sum())
        images = len(set(picks.astype(int).tolist()))
        print(f"{path.name}: {total} change boxes; recall whole {found['whole'] / total:.3f}, "
              f"whole + {args.tiles}x{args.tiles} tiles x{args.scale:g} "
              f"{found['sliced'] / total:.3f}; boxes per image {count['whole'] / images:.1f} / "
              f"{count['sliced'] / images:.1f}; YOLO s per image "
              f"{seconds['whole'] / images:.3f} / +{seconds['sliced'] / images:.3f}; "
              f"load {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
