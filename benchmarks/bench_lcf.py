"""Seconds per image for LCF extraction at 1024 x 768 on the CPU, against the machine's peak.

VGG-16 conv stack (pool5) in four precision / memory-format variants (fp32, fp32 channels-last,
bf16 autocast, bf16 autocast channels-last), the cosine of each with fp32, the full default
:class:`LCFExtractor` (resize, network, L2 normalisation), ONNX Runtime on the packaged ONNX
conv stack when onnxruntime is installed, and EfficientNet-Lite0 (stage7) in fp32 and bf16.

Run: .venv/bin/python benchmarks/bench_lcf.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import importlib.util

import torch

import machine
from objchange.components.backbone import (
    VGG16_CONVS,
    build_vgg16,
    onnx_conv_stack,
    preprocess,
    read_vgg16_onnx,
)
from objchange.components.lcf import LCFExtractor, l2_normalise_cells
from objchange.core.prepare import prepare_image
from objchange.io.weights import resolve

WIDTH, HEIGHT = 1024, 768


def vgg16_macs(width: int, height: int) -> int:
    """Multiply-adds of the 13 VGG-16 convolutions on a ``width`` x ``height`` input."""
    total, w, h = 0, width, height
    for i, (name, cin, cout) in enumerate(VGG16_CONVS):
        total += w * h * cin * cout * 9
        if i + 1 == len(VGG16_CONVS) or VGG16_CONVS[i + 1][0][:6] != name[:6]:
            w, h = w // 2, h // 2
    return total


def cell_cosines(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    """(min, mean) cosine between corresponding cells of two (1, C, h, w) maps."""
    cos = (l2_normalise_cells(a.float()) * l2_normalise_cells(b.float())).sum(dim=1)
    return float(cos.min()), float(cos.mean())


def onnxruntime_seconds(x: torch.Tensor, repeat: int) -> float | None:
    """ONNX Runtime CPU time of the packaged file's conv stack (input to block5_pool), NHWC."""
    if importlib.util.find_spec("onnxruntime") is None:
        return None
    import onnxruntime as ort

    sub = onnx_conv_stack(resolve("vgg16").path)
    session = ort.InferenceSession(sub.SerializeToString(), providers=["CPUExecutionProvider"])
    nhwc = x.permute(0, 2, 3, 1).contiguous().numpy()
    name = session.get_inputs()[0].name
    return machine.best_of(lambda: session.run(None, {name: nhwc}), repeat)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per variant (best kept)")
    args = parser.parse_args()
    print(machine.describe())
    image = machine.photo((WIDTH, HEIGHT))
    work = prepare_image(image).working
    weights = read_vgg16_onnx(resolve("vgg16").path)
    net = build_vgg16(weights)
    x = preprocess(image[None], weights.preprocessing)
    macs = vgg16_macs(WIDTH, HEIGHT)
    print(f"VGG-16 conv stack at {WIDTH} x {HEIGHT}: {macs:.3e} multiply-adds "
          f"({2 * macs:.3e} FLOPs) per image")

    def forward(bf16: bool, channels_last: bool) -> torch.Tensor:
        fmt = torch.channels_last if channels_last else torch.contiguous_format
        net.to(memory_format=fmt)  # type: ignore[call-overload]
        xx = x.contiguous(memory_format=fmt)
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out: torch.Tensor = net(xx, "pool5")
        return out.float()

    variants = {"fp32": (False, False), "fp32 channels-last": (False, True),
                "bf16 autocast": (True, False), "bf16 autocast channels-last": (True, True)}
    reference = forward(False, False)
    timings: dict[str, float] = {}
    for name, (bf16, cl) in variants.items():
        out = forward(bf16, cl)
        timings[name] = machine.best_of(lambda bf16=bf16, cl=cl: forward(bf16, cl), args.repeat)
        cmin, cmean = cell_cosines(reference, out)
        print(f"  VGG-16 {name:<28} {timings[name]:7.3f} s/image  "
              f"{2 * macs / timings[name] / 1e9:7.1f} GFLOP/s  cosine vs fp32 min {cmin:.6f} "
              f"mean {cmean:.6f}")
    ort_s = onnxruntime_seconds(x, args.repeat)
    print("  VGG-16 ONNX Runtime CPU fp32        "
          + ("not installed (pip install onnxruntime to compare)" if ort_s is None
             else f"{ort_s:7.3f} s/image  {2 * macs / ort_s / 1e9:7.1f} GFLOP/s"))
    for label, peak in machine.peaks().items():
        best = min((k for k in timings if k.startswith(label[:4])), key=timings.__getitem__)
        print(f"  peak {label:<16} {peak / 1e9:8.1f} GFLOP/s = {2 * macs / peak:6.3f} s/image; "
              f"the best {label[:4]} variant ({best}) reaches "
              f"{2 * macs / timings[best] / peak:6.1%} of it")
    for precision in ("fp32", "bf16"):
        ex = LCFExtractor(precision=precision, device="cpu")  # type: ignore[arg-type]
        s = machine.best_of(lambda ex=ex: ex.feature_maps([work]), args.repeat)
        print(f"  LCFExtractor vgg16 pool5 {precision} (network + L2)       {s:7.3f} s/image")
    auto = LCFExtractor(device="cpu")
    print(f"  LCFExtractor default precision on this CPU: {auto.precision}")
    for precision in ("fp32", "bf16"):
        ex = LCFExtractor(backbone="efficientnet-lite0", precision=precision,  # type: ignore[arg-type]
                          device="cpu")
        s = machine.best_of(lambda ex=ex: ex.feature_maps([work]), args.repeat)
        print(f"  LCFExtractor efficientnet-lite0 stage7 {precision}           {s:7.3f} s/image")
    print("(2 cores shared with other work while measuring: figures are noisy upper bounds)")


if __name__ == "__main__":
    main()
