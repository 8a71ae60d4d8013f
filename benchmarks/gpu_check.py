"""One prepared check for a lent CUDA machine: LCF and YOLO timings on the GPU, and CPU vs GPU
feature agreement.

For VGG-16 (pool5) and EfficientNet-Lite0 (stage7) at 1024 x 768: seconds per image on CUDA in
fp32 (cuDNN may use TF32) and bf16, single images and a batch of 8, and the per-cell cosine
between the GPU features and the CPU fp32 features (ok when min > 0.98 and mean > 0.998).
YOLOv3-tiny at 416 x 416 and at the default size through our PyTorch port on the device (fp16),
single frames and batches of 8, its boxes checked against OpenCV DNN's on the CPU. Hybrid pairs
per second with the reference's components computed beforehand: 32 new query frames prepared,
their components computed in batches (``ComponentCache.ensure_many``: the CNNs on the device, BING
on the CPU) and each compared with the reference (the issue's goal: 200 pairs/s on one H100).

Exit code: 0 all checks ok, 1 a check failed, 2 no CUDA device (nothing was run on a GPU).
Results also go to OUT/gpu_check.json (OUT: --out, else $OUT, else nothing is written).

Run: .venv/bin/python benchmarks/gpu_check.py [--repeat 5] [--out DIR] [--device cpu]
(``--device cpu`` dry-runs the same checks on the CPU, to test the script without a GPU.)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

import machine
from objchange.components.lcf import LCFExtractor
from objchange.components.yolo.detector import YoloDetector
from objchange.core.image import read_image
from objchange.core.prepare import prepare_image

# bf16 (and TF32) features: VGG-16 measured min 0.9994 / mean 0.99994 on the CPU, Lite0 0.9945 /
# 0.9991; a wrong layout or channel order gives about 0.8.
MIN_CELL_COSINE, MEAN_CELL_COSINE = 0.98, 0.998


def kitti_frame() -> np.ndarray:
    path = machine.SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1/image_l/000000.png"
    return read_image(path) if path.is_file() else machine.photo((1226, 370))


def check_lcf(image: np.ndarray, repeat: int, device: str) -> list[dict[str, Any]]:
    rows = []
    work = prepare_image(image).working
    for backbone in ("vgg16", "efficientnet-lite0"):
        cpu = LCFExtractor(backbone=backbone, device="cpu", precision="fp32")  # type: ignore[arg-type]
        reference = cpu.feature_maps([work])[0].data
        cpu_s = machine.best_of(lambda cpu=cpu: cpu.feature_maps([work]), max(1, repeat // 2))
        for precision in ("fp32", "bf16"):
            gpu = LCFExtractor(backbone=backbone, device=device,  # type: ignore[arg-type]
                               precision=precision, batch_size=8)  # type: ignore[arg-type]
            feats = gpu.feature_maps([work])[0].data
            cos = (feats * reference).sum(axis=0)
            single = machine.best_of(lambda gpu=gpu: gpu.feature_maps([work]), repeat)
            batch = machine.best_of(lambda gpu=gpu: gpu.feature_maps([work] * 8), repeat) / 8
            ok = bool(cos.min() > MIN_CELL_COSINE and cos.mean() > MEAN_CELL_COSINE)
            rows.append({"backbone": backbone, "layer": gpu.layer, "precision": precision,
                         "shape": list(feats.shape), "device_s_per_image": single,
                         "device_batch8_s_per_image": batch, "cpu_fp32_s_per_image": cpu_s,
                         "cell_cosine_vs_cpu_min": float(cos.min()),
                         "cell_cosine_vs_cpu_mean": float(cos.mean()), "ok": ok})
            print(f"  {backbone:<18} {precision}: {device} {single:.4f} s/image, batch of 8 "
                  f"{batch:.4f} s/image (cpu fp32 {cpu_s:.3f}); cosine vs cpu min "
                  f"{cos.min():.6f} mean {cos.mean():.6f} -> {'ok' if ok else 'MISMATCH'}")
    return rows


def check_yolo(frame: np.ndarray, repeat: int, device: str) -> list[dict[str, Any]]:
    """YOLOv3-tiny through our PyTorch port on ``device`` (fp16 on CUDA, fp32 on the CPU),
    single frames and batches of 8, against OpenCV DNN on the CPU (ok when every box is matched
    with IoU > 0.9 and the same label)."""
    from objchange.core.boxes import iou_matrix

    rows = []
    target: Literal["cpu", "cuda"] = "cuda" if device == "cuda" else "cpu"
    settings: list[tuple[str, dict[str, Any]]] = [("416 x 416", {"input_size": (416, 416)}),
                                                  ("default", {})]
    for label, options in settings:
        cpu = YoloDetector(backend="opencv", device="cpu", **options)
        cpu_boxes = cpu(frame)
        cpu_s = machine.best_of(lambda cpu=cpu: cpu(frame), repeat)
        dev = YoloDetector(backend="torch", device=target, batch_size=8, **options)
        boxes = dev(frame)
        single = machine.best_of(lambda dev=dev: dev(frame), repeat)
        batch = machine.best_of(lambda dev=dev: dev.detect_many([frame] * 8), repeat) / 8
        matched = len(cpu_boxes) == len(boxes) and (
            len(cpu_boxes) == 0
            or bool((iou_matrix(cpu_boxes.xyxy, boxes.xyxy).max(axis=1) > 0.9).all()
                    and sorted(cpu_boxes.label_names()) == sorted(boxes.label_names())))
        rows.append({"input": label, "precision": dev.precision, "cpu_opencv_s_per_frame": cpu_s,
                     "device_s_per_frame": single, "device_batch8_s_per_frame": batch,
                     "boxes": len(boxes), "opencv_boxes": len(cpu_boxes), "ok": matched})
        print(f"  YOLOv3-tiny {label} torch {dev.precision} on {device}: {single:.4f} s/frame, "
              f"batch of 8 {batch:.4f} s/frame (OpenCV cpu {cpu_s:.4f}); {len(boxes)} boxes, "
              f"OpenCV {len(cpu_boxes)}: {'ok' if matched else 'MISMATCH'}")
    return rows


def check_pairs(device: str, frames: int = 32) -> dict[str, Any]:
    """Hybrid pairs per second against one stored reference: ``frames`` new 1024 x 768 query
    frames (one pixel changed each, so nothing is cached), prepared, their components computed
    in device batches, then each detected."""
    import time

    from objchange.components.config import ComponentConfig
    from objchange.detector import ChangeDetector

    photo = machine.photo((1024, 768))
    detector = ChangeDetector("hybrid", config=ComponentConfig(device=device))  # type: ignore[arg-type]
    reference = detector.prepare(photo)
    detector.analyse(reference)
    queries = []
    for k in range(frames + 2):
        frame = photo.copy()
        frame[0, 0] = k % 256
        queries.append(frame)
    warm = [detector.prepare(q) for q in queries[:2]]
    detector.cache.ensure_many(warm, [detector.components[c] for c in ("lcf", "yolo", "bing")])
    start = time.perf_counter()
    prepared = [detector.prepare(q) for q in queries[2:]]
    detector.cache.ensure_many(prepared,
                               [detector.components[c] for c in ("lcf", "yolo", "bing")])
    components_s = time.perf_counter() - start
    for query in prepared:
        detector.detect(reference, query)
    total = time.perf_counter() - start
    row = {"frames": frames, "pairs_per_s": frames / total,
           "prepare_and_components_s": components_s, "loc_s": total - components_s, "ok": True}
    print(f"  hybrid, reference stored: {frames / total:.1f} pairs/s on {device} ({frames} new "
          f"frames: prepare + components {components_s:.2f} s, LOC {total - components_s:.2f} s)")
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", default=os.environ.get("OUT"), help="folder for gpu_check.json")
    parser.add_argument("--device", choices=["cuda", "cpu"], default="cuda",
                        help="cpu: dry-run the same checks on the CPU (tests this script)")
    args = parser.parse_args()
    print(machine.describe())
    result: dict[str, Any] = {"machine": machine.describe().removeprefix("machine: "),
                              "cuda": torch.cuda.is_available(), "device": args.device}
    if args.device == "cuda" and not torch.cuda.is_available():
        print(f"gpu_check: no CUDA device visible to torch {torch.__version__} "
              f"(CUDA build: {torch.version.cuda}); nothing run on a GPU", file=sys.stderr)
        code = 2
    else:
        if args.device == "cuda":
            result["gpu"] = torch.cuda.get_device_name(0)
            print(f"gpu: {result['gpu']}, torch CUDA {torch.version.cuda}, cuDNN "
                  f"{torch.backends.cudnn.version()}, TF32 convolutions "
                  f"{torch.backends.cudnn.allow_tf32}")
        else:
            print("--device cpu: a dry run of this script's checks on the CPU, not a GPU check")
        result["lcf"] = check_lcf(machine.photo((1024, 768)), args.repeat, args.device)
        result["yolo"] = check_yolo(kitti_frame(), args.repeat, args.device)
        result["pairs"] = check_pairs(args.device)
        ok = all(r["ok"] for r in result["lcf"] + result["yolo"])
        code = 0 if ok else 1
        print("gpu_check: all ok" if ok else "gpu_check: a check FAILED")
    result["exit_code"] = code
    if args.out:
        out = Path(args.out) / "gpu_check.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return code


if __name__ == "__main__":
    sys.exit(main())
