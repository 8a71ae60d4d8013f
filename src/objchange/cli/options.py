"""Command-line options shared by the commands that run models (index, detect, demo, ...)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from objchange.components.base import ComponentConfig
from objchange.components.bing.model import COLOR_CHOICES
from objchange.components.hardware import check_bf16_runs, resolve_device
from objchange.core.loc import DEFAULT_SOURCE_WEIGHTS, SourceWeights
from objchange.core.resize import DEFAULT_MULTIPLE, MAX_LONG_SIDE
from objchange.methods.options import COMPARE_WITH, LocOptions
from objchange.methods.registry import default_method, method_names


def add_model_options(p: argparse.ArgumentParser) -> None:
    """Options that choose the models (they decide what the store holds)."""
    g = p.add_argument_group("models")
    g.add_argument("--backbone", choices=["vgg16", "efficientnet-lite0"], default="vgg16")
    g.add_argument("--layer", default=None, help="feature layer (vgg16: pool5 | conv5_3)")
    g.add_argument("--lcf-weights", type=Path, default=None,
                   help="backbone weights (.onnx, torchvision .pth, Keras .h5)")
    g.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto")
    g.add_argument("--precision", choices=["auto", "fp32", "bf16"], default="auto")
    g.add_argument("--yolo-cfg", type=Path, default=None, help="darknet cfg (e.g. YOLOv2)")
    g.add_argument("--yolo-weights", type=Path, default=None, help="darknet weights")
    g.add_argument("--yolo-onnx", type=Path, default=None,
                   help="an ultralytics YOLOv5/v8/v11 ONNX export instead of darknet YOLO "
                        "(default $OBJCHANGE_YOLO_ONNX)")
    g.add_argument("--yolo-names", type=Path, default=None,
                   help="class-names file, one per line (default: COCO / the ONNX metadata)")
    g.add_argument("--yolo-confidence", type=float, default=0.25)
    g.add_argument("--yolo-backend", choices=["auto", "opencv", "torch"], default="auto",
                   help="YOLO through OpenCV DNN or our PyTorch port (auto: the port; the "
                   "same boxes in fp32)")
    g.add_argument("--yolo-precision", choices=["auto", "fp32", "bf16", "fp16"],
                   default="auto", help="the torch backend's precision (auto: fp16 on CUDA, "
                   "fp32 on the CPU; bf16 is 3x faster on an AMX CPU but moves mAP; fp16 on "
                   "CUDA only)")
    g.add_argument("--bing-model", type=Path, default=None,
                   help="folder of OpenCV-format BING model files (default: packaged)")
    g.add_argument("--color", dest="bing_color", choices=list(COLOR_CHOICES),
                   default="maxbgr", help="BING colour space")
    g.add_argument("--long-side", type=int, default=1024,
                   help=f"working size's longer side (a multiple of {DEFAULT_MULTIPLE}, at most "
                   f"{MAX_LONG_SIDE}; default 1024)")


def add_detector_options(p: argparse.ArgumentParser) -> None:
    """Options of the LOC stage."""
    g = p.add_argument_group("change detection")
    g.add_argument("--compare-with", choices=list(COMPARE_WITH), default="same-source",
                   help="reference objects a query object is compared with")
    g.add_argument("--unsupervised-weight", type=float,
                   default=DEFAULT_SOURCE_WEIGHTS["unsupervised"],
                   help="grid weight of BING objects (supervised: 1)")


def add_method_option(p: argparse.ArgumentParser) -> None:
    """``--method``, with the registry's names and default."""
    p.add_argument("--method", choices=list(method_names()), default=default_method().name,
                   help=f"change-detection method (default {default_method().name}; "
                   "`objchange methods` lists them)")


def component_config(args: argparse.Namespace) -> ComponentConfig:
    """The ComponentConfig the model options describe, each option checked (errors name the
    flag) before any model is loaded."""
    if not 0.0 <= args.yolo_confidence <= 1.0:
        raise ValueError(f"--yolo-confidence: expected a score in [0, 1], got "
                         f"{args.yolo_confidence:g}")
    if (not DEFAULT_MULTIPLE <= args.long_side <= MAX_LONG_SIDE
            or args.long_side % DEFAULT_MULTIPLE):
        raise ValueError(f"--long-side: expected a multiple of {DEFAULT_MULTIPLE} from "
                         f"{DEFAULT_MULTIPLE} to {MAX_LONG_SIDE}, got {args.long_side}")
    for flag, precision in (("--precision", args.precision),
                            ("--yolo-precision", args.yolo_precision)):
        if precision == "bf16":
            check_bf16_runs(resolve_device(args.device), name=flag)
    return ComponentConfig(
        long_side=args.long_side, backbone=args.backbone, layer=args.layer,
        lcf_weights=args.lcf_weights, device=args.device, precision=args.precision,
        yolo_cfg=args.yolo_cfg, yolo_weights=args.yolo_weights, yolo_onnx=args.yolo_onnx,
        yolo_names=args.yolo_names, yolo_confidence=args.yolo_confidence,
        yolo_backend=args.yolo_backend, yolo_precision=args.yolo_precision,
        bing_model=args.bing_model,
        bing_color=args.bing_color,
    )


def loc_options(args: argparse.Namespace) -> LocOptions:
    """The LOC stage's options, each checked (errors name the flag)."""
    if not (math.isfinite(args.unsupervised_weight) and args.unsupervised_weight >= 0):
        raise ValueError(f"--unsupervised-weight: expected a finite weight >= 0, got "
                         f"{args.unsupervised_weight:g}")
    return LocOptions(compare_with=args.compare_with,
                      weights=SourceWeights({"unsupervised": args.unsupervised_weight}))


def parse_methods(text: str) -> list[str]:
    """A comma-separated list of registered method names, each checked."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    valid = method_names()
    bad = [m for m in names if m not in valid]
    if bad or not names:
        raise ValueError(f"--methods: expected a comma-separated list of {list(valid)}, "
                         f"got {text!r}")
    return list(dict.fromkeys(names))

