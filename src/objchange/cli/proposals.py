"""``objchange proposals IMAGE --source NAME [--json]``: object proposals of one image.

The boxes are in the pixels of IMAGE as given, best score first. ``--json`` prints
``{"image": [W, H], "boxes": [{"xyxy": [x1, y1, x2, y2], "score": s, "label": name or null,
"source": "supervised" | ...}]}``; otherwise a table.

The ``--source`` choices are the library's proposal sources
(:data:`objchange.components.proposals.PROPOSAL_SOURCES`). A source with options has its flags
in :data:`SOURCE_FLAGS` (prefixed with its name, e.g. ``--yolo-cfg``), read back as the source's
options; ``--confidence`` and ``--nms`` are shared: None means the source's own default.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from objchange.cli import EXIT_OK
from objchange.components.proposals import PROPOSAL_SOURCES
from objchange.components.yolo.options import DEFAULT_CONFIDENCE, DEFAULT_NMS_IOU
from objchange.core.boxes import Boxes


@dataclass(frozen=True)
class SourceFlags:
    """The flags of one proposal source: adding them, and reading the parsed arguments back as
    the source's options (its ``build`` keyword arguments)."""

    add_arguments: Callable[[argparse.ArgumentParser], None]
    options: Callable[[argparse.Namespace], dict[str, Any]]


def _yolo_arguments(parser: argparse.ArgumentParser) -> None:
    from objchange.components.yolo.options import DEFAULT_INPUT_LONG_SIDE, YOLO_BACKENDS

    g = parser.add_argument_group("yolo (supervised; darknet YOLO through OpenCV DNN or "
                                  "PyTorch)")
    g.add_argument("--yolo-cfg", metavar="CFG", default=None,
                   help="darknet .cfg (v2/v3/v4; default $OBJCHANGE_YOLO_CFG or the packaged "
                        "YOLOv3-tiny); give --yolo-weights too")
    g.add_argument("--yolo-weights", metavar="WEIGHTS", default=None,
                   help="darknet .weights matching --yolo-cfg")
    g.add_argument("--yolo-onnx", metavar="ONNX", default=None,
                   help="an ultralytics YOLOv5/v8/v11 ONNX export instead of darknet YOLO "
                        "(default $OBJCHANGE_YOLO_ONNX)")
    g.add_argument("--yolo-names", metavar="NAMES", default=None,
                   help="class-names file, one per line (default: the 80 COCO classes / the "
                        "ONNX file's metadata)")
    g.add_argument("--yolo-input-long-side", metavar="PX", type=int,
                   default=DEFAULT_INPUT_LONG_SIDE,
                   help="longer side of the network input, a multiple of 32, aspect kept "
                        f"(default {DEFAULT_INPUT_LONG_SIDE})")
    g.add_argument("--yolo-backend", choices=list(YOLO_BACKENDS), default="auto",
                   help="OpenCV DNN or our PyTorch port (auto: torch on CUDA, OpenCV on the CPU)")


def _yolo_options(args: argparse.Namespace) -> dict[str, Any]:
    from objchange.core.resize import DEFAULT_MULTIPLE

    if (args.yolo_cfg is None) != (args.yolo_weights is None):
        raise ValueError(f"--yolo-cfg, --yolo-weights: expected both or neither, got "
                         f"--yolo-cfg={args.yolo_cfg!r}, --yolo-weights={args.yolo_weights!r}")
    for option, value, what in (("--confidence", args.confidence, "a score"),
                                ("--nms", args.nms, "an IoU")):
        if value is not None and not 0.0 <= value <= 1.0:
            raise ValueError(f"{option}: expected {what} in [0, 1], got {value:g}")
    side = args.yolo_input_long_side
    if side < DEFAULT_MULTIPLE or side % DEFAULT_MULTIPLE:
        raise ValueError(f"--yolo-input-long-side: expected a positive multiple of "
                         f"{DEFAULT_MULTIPLE}, got {side}")
    thresholds = {"confidence": args.confidence, "nms_iou": args.nms}
    return {"cfg": args.yolo_cfg, "weights": args.yolo_weights, "onnx": args.yolo_onnx,
            "names": args.yolo_names, "input_long_side": args.yolo_input_long_side,
            "backend": args.yolo_backend,
            **{k: v for k, v in thresholds.items() if v is not None}}


def _bing_arguments(parser: argparse.ArgumentParser) -> None:
    from objchange.components.bing.detect import DEFAULT_PER_SIZE
    from objchange.components.bing.model import COLOR_CHOICES
    from objchange.components.bing.options import BingOptions

    g = parser.add_argument_group("bing (unsupervised; BING objectness)")
    g.add_argument("--bing-model", metavar="DIR", default=None,
                   help="folder of OpenCV-format ObjNessB2W8<COLOR>.*.yml.gz files (default: "
                        "the packaged model)")
    g.add_argument("--color", choices=list(COLOR_CHOICES), default=BingOptions.color,
                   help="BING colour space; all: the three, ranked together (default "
                   f"{BingOptions.color})")
    g.add_argument("--bing-per-size", metavar="N", type=int, default=DEFAULT_PER_SIZE,
                   help=f"windows kept per quantised size (default {DEFAULT_PER_SIZE})")


def _no_thresholds(args: argparse.Namespace, why: str) -> None:
    """Refuse ``--confidence`` and ``--nms`` for a source that takes neither."""
    for option, value in (("--confidence", args.confidence), ("--nms", args.nms)):
        if value is not None:
            raise ValueError(f"{option}: not an option of --source {args.source}{why}, "
                             f"got {value}")


def _bing_options(args: argparse.Namespace) -> dict[str, Any]:
    _no_thresholds(args, " (its scores are calibrated objectness, not in [0, 1])")
    if args.bing_per_size < 1:
        raise ValueError(f"--bing-per-size: expected 1 or more, got {args.bing_per_size}")
    return {"model_dir": args.bing_model, "color": args.color, "per_size": args.bing_per_size}


#: The flags of the sources that have options.
SOURCE_FLAGS: dict[str, SourceFlags] = {
    "yolo": SourceFlags(_yolo_arguments, _yolo_options),
    "bing": SourceFlags(_bing_arguments, _bing_options),
}


def source_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of ``--source`` from the parsed arguments (none for a source without
    flags)."""
    flags = SOURCE_FLAGS.get(args.source)
    if flags is None:
        _no_thresholds(args, "")
        return {}
    return flags.options(args)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "proposals",
        help="object proposals of one image (boxes in its pixels)",
        description="Object proposals of one image, best first, in the image's own pixels.",
    )
    p.add_argument("image", metavar="IMAGE", help="image file (any size; gray, RGB, RGBA)")
    p.add_argument("--source", choices=sorted(PROPOSAL_SOURCES.names()), default="yolo",
                   help="; ".join(f"{k}: {v.description}"
                                  for k, v in sorted(PROPOSAL_SOURCES.items()))
                   + " (default yolo)")
    p.add_argument("--confidence", type=float, default=None,
                   help="minimum score kept, in [0, 1] (default: the source's; yolo "
                   f"{DEFAULT_CONFIDENCE})")
    p.add_argument("--nms", type=float, default=None,
                   help="NMS IoU threshold, in [0, 1] (default: the source's; yolo "
                   f"{DEFAULT_NMS_IOU})")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    for name in PROPOSAL_SOURCES.names():
        if name in SOURCE_FLAGS:
            SOURCE_FLAGS[name].add_arguments(p)
    p.set_defaults(func=run)


def boxes_json(boxes: Boxes, image_size: tuple[int, int]) -> dict[str, object]:
    """The ``--json`` document for ``boxes`` of an image of ``image_size`` = (W, H)."""
    return {
        "image": [int(image_size[0]), int(image_size[1])],
        "boxes": [
            {"xyxy": [float(v) for v in xyxy], "score": float(score), "label": label,
             "source": source}
            for xyxy, score, label, source in zip(boxes.xyxy, boxes.scores, boxes.label_names(),
                                                  boxes.source_names, strict=True)
        ],
    }


def run(args: argparse.Namespace) -> int:
    from objchange.core.image import read_image

    image = read_image(args.image, name="IMAGE")
    size = (int(image.shape[1]), int(image.shape[0]))
    proposer = PROPOSAL_SOURCES.get(args.source).build(**source_options(args))
    boxes = proposer(image).sorted_by_score()
    if args.json:
        print(json.dumps(boxes_json(boxes, size), indent=2))
        return EXIT_OK
    print(f"{args.image}: {size[0]} x {size[1]}, {len(boxes)} {args.source} proposals")
    print(f"{'#':>4}  {'x1':>7} {'y1':>7} {'x2':>7} {'y2':>7}  {'score':>6}  label  source")
    for k, (xyxy, score, label, source) in enumerate(zip(
            boxes.xyxy, boxes.scores, boxes.label_names(), boxes.source_names, strict=True)):
        x1, y1, x2, y2 = (float(v) for v in xyxy)
        print(f"{k:>4}  {x1:7.1f} {y1:7.1f} {x2:7.1f} {y2:7.1f}  {float(score):6.3f}  "
              f"{label or '-'}  {source}")
    return EXIT_OK
