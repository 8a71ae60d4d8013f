"""``objchange bing train IMAGES_AND_BOXES --out MODEL_DIR``: train BING models (OpenCV format).

IMAGES_AND_BOXES is a JSON list ``[{"image": PATH, "boxes": [[x1, y1, x2, y2], ...]}, ...]``:
paths relative to the list's folder, half-open pixel boxes in each image's own pixels (see
:mod:`objchange.components.bing.train`). MODEL_DIR receives ``ObjNessB2W8<COLOR>.{wS1,idx,wS2}
.yml.gz`` per colour space, readable by ``cv2.saliency.ObjectnessBING`` and by
``objchange proposals --source bing --bing-model MODEL_DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from objchange.cli import EXIT_OK
from objchange.components.bing.model import COLOR_CHOICES
from objchange.components.bing.train import (
    DEFAULT_LONG_SIDES,
    DEFAULT_MIN_POSITIVES,
    DEFAULT_NEGATIVES_PER_IMAGE,
    DEFAULT_STAGE2_PER_SIZE,
)


def _long_sides(text: str) -> list[int] | None:
    """``--long-sides``: comma-separated positive multiples of 32, or ``native``."""
    if text.strip() == "native":
        return None
    try:
        sides = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        sides = []
    if not sides or any(s < 32 or s % 32 for s in sides):
        raise argparse.ArgumentTypeError(
            f"expected comma-separated multiples of 32 (e.g. 1024,512,256) or 'native', "
            f"got {text!r}")
    return sides


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "bing", help="BING objectness models: train",
        description="BING objectness models in OpenCV's file format.")
    actions = p.add_subparsers(dest="bing_action", metavar="ACTION", required=True)
    t: argparse.ArgumentParser = actions.add_parser(
        "train", help="train BING models from images and object boxes",
        description="Train BING (stage I filter, stage II per-size calibration) on a JSON list "
                    "of images and half-open pixel boxes; writes OpenCV's .yml.gz model files.")
    t.add_argument("images_and_boxes", type=Path, metavar="IMAGES_AND_BOXES",
                   help='JSON list of {"image": path, "boxes": [[x1, y1, x2, y2], ...]}')
    t.add_argument("--out", type=Path, required=True, metavar="MODEL_DIR",
                   help="folder for the model files")
    t.add_argument("--color", choices=list(COLOR_CHOICES), default="all",
                   help="colour space(s) to train (default: all three)")
    sides = ",".join(str(s) for s in DEFAULT_LONG_SIDES)
    t.add_argument("--long-sides", type=_long_sides, default=list(DEFAULT_LONG_SIDES),
                   help=f"train at the working size of each longer side (default {sides}; "
                        "'native' keeps the images' own size)")
    t.add_argument("--seed", type=int, default=0, help="seed of the negative sampling")
    t.add_argument("--negatives-per-image", type=int, default=DEFAULT_NEGATIVES_PER_IMAGE,
                   help="random background windows tried per training image (default "
                        f"{DEFAULT_NEGATIVES_PER_IMAGE})")
    t.add_argument("--min-positives", type=int, default=DEFAULT_MIN_POSITIVES,
                   help="positive windows a size needs to become active (default "
                        f"{DEFAULT_MIN_POSITIVES})")
    t.add_argument("--stage2-per-size", type=int, default=DEFAULT_STAGE2_PER_SIZE,
                   help="stage-I windows per size used to fit stage II (default "
                        f"{DEFAULT_STAGE2_PER_SIZE})")
    t.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from objchange.components.bing.model import COLOR_SPACES
    from objchange.components.bing.train import train_bing_files
    from objchange.io.paths import check_output_folder

    for flag, value, low in (("--negatives-per-image", args.negatives_per_image, 0),
                             ("--min-positives", args.min_positives, 1),
                             ("--stage2-per-size", args.stage2_per_size, 1)):
        if value < low:
            raise ValueError(f"{flag}: expected {low} or more, got {value}")
    check_output_folder(args.out, name="--out")
    items, reports = train_bing_files(
        args.images_and_boxes, args.out,
        colors=COLOR_SPACES if args.color == "all" else (args.color,),
        long_sides=args.long_sides, seed=args.seed,
        negatives_per_image=args.negatives_per_image, min_positives=args.min_positives,
        stage2_per_size=args.stage2_per_size,
    )
    n_boxes = sum(len(it.xyxy) for it in items)
    print(f"trained on {len(items)} images with {n_boxes} boxes at long sides "
          f"{args.long_sides or 'native'}")
    for report in reports:
        s1 = report.stage1
        print(f"{report.model.color}: {int(s1.positives_per_size.sum())} positive and "
              f"{s1.num_negatives} negative windows, {s1.size_indices.size} active sizes "
              f"{s1.size_indices.tolist()}")
        for path in report.files.values():
            print(f"  wrote {path}")
    return EXIT_OK
