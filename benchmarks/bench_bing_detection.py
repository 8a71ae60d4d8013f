"""Detection rate of BING proposals on held-out Penn-Fudan pedestrians: our packaged model vs the
VOC 2007 reference model (../shared/models/bing-voc2007).

Run: .venv/bin/python benchmarks/bench_bing_detection.py [--color maxbgr] [--long-side 1024]

The held-out images are Penn-Fudan's positions 0, 5, 10, ... by file name
(:func:`objchange.datasets.pennfudan_annotations.split_heldout`), which neither model was trained
on (ours: scripts/make_bing_training_set.py trains on the others; the reference: PASCAL VOC 2007).
Images and boxes are resized to the working size (longer side ``--long-side``; 0 keeps them as
they are). Detection rate = fraction of ground-truth boxes some proposal among the first N
overlaps with IoU >= 0.5, for N = 100, 1,000 and all.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from objchange.components.bing.detect import load_bing
from objchange.components.bing.model import COLOR_CHOICES
from objchange.core.image import read_image
from objchange.core.resize import resize_rgb, working_size
from objchange.datasets.pennfudan_annotations import read_annotations, split_heldout

# Test oracles live in tests/.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from recall import detection_rate

SHARED = Path(__file__).resolve().parents[2] / "shared"
TOPS: tuple[int | None, ...] = (100, 1000, None)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--color", choices=COLOR_CHOICES, default="maxbgr")
    parser.add_argument("--long-side", type=int, default=1024)
    args = parser.parse_args()
    _, heldout = split_heldout(read_annotations(SHARED / "data" / "PennFudanPed"))
    sources = {
        "objchange (packaged)": load_bing(None, color=args.color),
        "VOC 2007 reference": load_bing(SHARED / "models" / "bing-voc2007", color=args.color),
    }
    images = []
    for a in heldout:
        rgb = read_image(a.image)
        if args.long_side:
            h, w = rgb.shape[:2]
            size = working_size(w, h, long_side=args.long_side)
            scale = np.array([size[0] / w, size[1] / h] * 2, np.float32)
            images.append((resize_rgb(rgb, size), a.xyxy * scale))
        else:
            images.append((rgb, a.xyxy))
    n_gt = sum(len(gt) for _, gt in images)
    res = f"long side {args.long_side}" if args.long_side else "native size"
    print(f"{len(images)} held-out Penn-Fudan images, {n_gt} pedestrians, {res}, colour "
          f"{args.color}, IoU >= 0.5")
    print(f"{'model':22} {'DR@100':>7} {'DR@1000':>8} {'DR@all':>7} {'boxes/image':>12}")
    for name, source in sources.items():
        hits = np.zeros(len(TOPS), int)
        counts = []
        for image, gt in images:
            boxes = source(image)
            counts.append(len(boxes))
            for k, top in enumerate(TOPS):
                hits[k] += detection_rate(boxes.xyxy, gt, top=top)[0]
        rates = " ".join(f"{h / n_gt:{w}.3f}" for h, w in zip(hits, (7, 8, 7), strict=True))
        print(f"{name:22} {rates} {np.mean(counts):12.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
