"""Command-line options shared by the commands that run models (index, detect, demo, ...)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, cast

from objchange.analysis import AnalysisConfig
from objchange.detector import COMPARE_WITH, METHODS, Method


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
    g.add_argument("--yolo-confidence", type=float, default=0.25)
    g.add_argument("--bing-model", type=Path, default=None,
                   help="folder of OpenCV-format BING model files (default: packaged)")
    g.add_argument("--color", dest="bing_color", choices=["maxbgr", "hsv", "i", "all"],
                   default="maxbgr", help="BING colour space")
    g.add_argument("--long-side", type=int, default=1024, help="working size's longer side")


def add_detector_options(p: argparse.ArgumentParser) -> None:
    """Options of the LOC stage."""
    g = p.add_argument_group("change detection")
    g.add_argument("--compare-with", choices=list(COMPARE_WITH), default="same-source",
                   help="reference objects a query object is compared with")
    g.add_argument("--unsupervised-weight", type=float, default=1 / 20,
                   help="grid weight of BING objects (supervised: 1)")


def analysis_config(args: argparse.Namespace) -> AnalysisConfig:
    """The AnalysisConfig the model options describe."""
    return AnalysisConfig(
        long_side=args.long_side, backbone=args.backbone, layer=args.layer,
        lcf_weights=args.lcf_weights, device=args.device, precision=args.precision,
        yolo_cfg=args.yolo_cfg, yolo_weights=args.yolo_weights,
        yolo_confidence=args.yolo_confidence, bing_model=args.bing_model,
        bing_color=args.bing_color,
    )


def detector_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword options of ChangeDetector for the LOC stage."""
    return {"compare_with": args.compare_with,
            "weights": {"unsupervised": args.unsupervised_weight}}


def parse_methods(text: str) -> list[Method]:
    """A comma-separated list of method names, each checked."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in METHODS]
    if bad or not names:
        raise ValueError(f"--methods: expected a comma-separated list of {list(METHODS)}, "
                         f"got {text!r}")
    return [cast(Method, m) for m in names]

