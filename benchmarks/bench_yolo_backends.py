"""YOLOv3-tiny seconds per image, OpenCV DNN against our PyTorch port, on the CPU.

A 1024 x 768 photograph at the default network input (1024 x 768): the whole detector
(resize, network, decoding, NMS) for OpenCV DNN (one image per pass) and the torch backend in
fp32 and bf16 at batches of 1, 2, 4 and 8 (seconds per image). Variants are timed in interleaved
rounds (the best of each kept), so load from other work hits them alike; every figure is also
given as a ratio to OpenCV's in the same run. ``--compile`` adds torch.compile (inductor, weights
frozen) of the bf16 network, with its compile time.

Run: .venv/bin/python benchmarks/bench_yolo_backends.py [--rounds 4] [--compile]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

import machine
from objchange.components.hardware import cpu_runs_bf16
from objchange.components.yolo.detector import YoloDetector

BATCHES = (1, 2, 4, 8)
#: bf16 only where the CPU runs it (:func:`objchange.components.hardware.cpu_runs_bf16`).
PRECISIONS = ("fp32", "bf16") if cpu_runs_bf16() else ("fp32",)


def compiled_variant(image: np.ndarray) -> tuple[Callable[[], object], float]:
    """A call running torch.compile'd bf16 YOLOv3-tiny on ``image`` (network only) and the
    compile time in seconds."""
    import copy

    import cv2
    import torch
    import torch._inductor.config as inductor_config

    from objchange.components.yolo.darknet import load_darknet
    from objchange.io.weights import resolve

    inductor_config.freezing = True
    net = load_darknet(resolve("yolo", "cfg").path, resolve("yolo", "weights").path)
    net = copy.deepcopy(net).to(torch.bfloat16).to(memory_format=torch.channels_last)
    x = torch.from_numpy(cv2.resize(image, (image.shape[1], image.shape[0]))[None])
    x = (x.permute(0, 3, 1, 2).float() / 255).to(torch.bfloat16)
    x = x.contiguous(memory_format=torch.channels_last)
    fn = torch.compile(net)
    start = time.perf_counter()
    with torch.inference_mode():
        fn(x)
    seconds = time.perf_counter() - start

    def run() -> object:
        with torch.inference_mode():
            return fn(x)
    return run, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=4, help="interleaved timing rounds")
    parser.add_argument("--compile", action="store_true", help="add torch.compile (bf16)")
    args = parser.parse_args()
    print(machine.describe())
    image = machine.photo((1024, 768))
    opencv = YoloDetector(backend="opencv")
    print(f"network input {opencv.network_input_size(1024, 768)}")
    variants: dict[str, tuple[Callable[[], object], int]] = {
        "opencv batch 1": (lambda: opencv(image), 1)}
    for precision in PRECISIONS:
        for batch in BATCHES:
            det = YoloDetector(backend="torch", device="cpu", precision=precision,  # type: ignore[arg-type]
                               batch_size=batch)
            images = [image] * batch
            variants[f"torch {precision} batch {batch}"] = (
                lambda det=det, images=images: det.detect_many(images), batch)
    if args.compile:
        run, seconds = compiled_variant(image)
        print(f"torch.compile bf16: {seconds:.1f} s to compile")
        variants["torch.compile bf16 network only, batch 1"] = (run, 1)
    best = {name: float("inf") for name in variants}
    for _ in range(args.rounds):
        for name, (fn, n) in variants.items():
            best[name] = min(best[name], machine.best_of(fn, 1) / n)
    base = best["opencv batch 1"]
    for name, s in best.items():
        print(f"  {name:<42} {s:7.3f} s/image  {base / s:5.2f}x OpenCV's speed")
    for precision in PRECISIONS:
        b = min(BATCHES, key=lambda k: best[f"torch {precision} batch {k}"])
        print(f"  best torch {precision} batch: {b}")
    print("(2 cores shared with other work while measuring: figures are noisy upper bounds)")


if __name__ == "__main__":
    main()
