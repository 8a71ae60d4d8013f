"""Seconds per image for LCF extraction at 1024 x 768 on the CPU, against the machine's peak.

VGG-16 conv stack (pool5): fp32 and bf16-autocast channels-last eager modules (the old default),
fp32 and bf16 with pre-packed oneDNN weights and fused ReLU (:mod:`objchange.components.packed`)
on the whole image and with the first two blocks on row strips (:mod:`objchange.components.strips`,
the default now), optionally torch.compile (inductor, frozen weights) and static int8 (FX,
oneDNN), timed in interleaved rounds together with two measured peaks: a 4096^3 bf16 matmul and
VGG-16's conv4_2 alone (a 512 -> 512 3 x 3 convolution at 96 x 128, bf16, pre-packed).
Each gets its TFLOP/s, its share of the measured peak, its speed-up over the old default and
the per-cell cosine with plain fp32. Then the full :class:`LCFExtractor` (network + L2) in fp32
and bf16 and at batches of 1, 2 and 4, ONNX Runtime on the packaged ONNX conv stack when
onnxruntime is installed, and EfficientNet-Lite0 (stage7) in fp32 and bf16.

Run: .venv/bin/python benchmarks/bench_lcf.py [--repeat 3] [--compile] [--int8]
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from collections.abc import Callable

import torch

import machine
from objchange.components.backbone import (
    VGG16_CONVS,
    build_vgg16,
    onnx_conv_stack,
    preprocess,
    read_vgg16_onnx,
)
from objchange.components.hardware import cpu_flags, cpu_runs_bf16, missing_bf16_features
from objchange.components.lcf import LCFExtractor, l2_normalise_cells, striped
from objchange.components.packed import pack_sequential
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


def compiled_vgg(net: torch.nn.Module, x: torch.Tensor) -> Callable[[], torch.Tensor]:
    """torch.compile (inductor, frozen weights) of the bf16 conv stack; prints compile time."""
    import copy

    import torch._inductor.config as inductor_config

    inductor_config.freezing = True
    model = copy.deepcopy(net).to(torch.bfloat16)
    fn = torch.compile(model)
    xb = x.to(torch.bfloat16)
    start = time.perf_counter()
    with torch.inference_mode():
        fn(xb, "pool5")
    print(f"  torch.compile bf16: {time.perf_counter() - start:.1f} s to compile")

    def run() -> torch.Tensor:
        with torch.inference_mode():
            out: torch.Tensor = fn(xb, "pool5")
        return out.float()
    return run


def int8_vgg(net: torch.nn.Module, x: torch.Tensor) -> Callable[[], torch.Tensor]:
    """Static int8 (FX graph mode, oneDNN engine, calibrated on this one image) of the conv
    stack; prints the preparation time. (PT2E quantisation moved to torchao, not installed.)"""
    import copy

    from torch.ao.quantization import get_default_qconfig_mapping
    from torch.ao.quantization.quantize_fx import convert_fx, prepare_fx

    start = time.perf_counter()
    torch.backends.quantized.engine = "onednn"
    model = copy.deepcopy(net.features[:31]).eval()
    prepared = prepare_fx(model, get_default_qconfig_mapping("onednn"), (x,))
    with torch.inference_mode():
        prepared(x)
    quantised = convert_fx(prepared)
    print(f"  int8 FX (onednn): {time.perf_counter() - start:.1f} s to quantise")

    def run() -> torch.Tensor:
        with torch.inference_mode():
            out: torch.Tensor = quantised(x)
        return out.float()
    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per variant (best kept)")
    parser.add_argument("--compile", action="store_true", help="add torch.compile (bf16)")
    parser.add_argument("--int8", action="store_true", help="add int8 FX quantisation")
    args = parser.parse_args()
    print(machine.describe())
    if not cpu_runs_bf16():
        raise SystemExit(f"this CPU lacks what bf16 kernels need ("
                         f"{missing_bf16_features(cpu_flags())}); bench_cpu_backends.py "
                         f"compares the fp32 backends")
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

    reference = forward(False, False)
    net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    x_cl = x.contiguous(memory_format=torch.channels_last)
    packed = {dtype: pack_sequential(net.features[:31], dtype=dtype)
              for dtype in (torch.float32, torch.bfloat16)}
    strips = {dtype: striped(pack_sequential(net.features[:31], dtype=dtype))
              for dtype in (torch.float32, torch.bfloat16)}

    def run_packed(dtype: torch.dtype, *, on_strips: bool = False) -> torch.Tensor:
        with torch.inference_mode():
            out: torch.Tensor = (strips if on_strips else packed)[dtype](x_cl.to(dtype))
        return out.float()

    conv4_2 = pack_sequential(net.features[19:21], dtype=torch.bfloat16)
    x42 = torch.randn(1, 512, HEIGHT // 8, WIDTH // 8, dtype=torch.bfloat16).contiguous(
        memory_format=torch.channels_last)
    conv4_2_flop = 2 * (HEIGHT // 8) * (WIDTH // 8) * 512 * 512 * 9

    def run_conv4_2() -> None:
        with torch.inference_mode():
            conv4_2(x42)

    variants: dict[str, Callable[[], torch.Tensor]] = {
        "fp32 channels-last": lambda: forward(False, True),
        "bf16 autocast channels-last (old default)": lambda: forward(True, True),
        "fp32 pre-packed, ReLU fused": lambda: run_packed(torch.float32),
        "bf16 pre-packed, ReLU fused": lambda: run_packed(torch.bfloat16),
        "fp32 pre-packed, blocks 1-2 on strips": lambda: run_packed(torch.float32,
                                                                     on_strips=True),
        "bf16 pre-packed, blocks 1-2 on strips (default)": lambda: run_packed(torch.bfloat16,
                                                                               on_strips=True),
    }
    if args.compile:
        variants["bf16 torch.compile (inductor, frozen)"] = compiled_vgg(net, x_cl)
    if args.int8:
        variants["int8 FX (onednn engine)"] = int8_vgg(net, x_cl)
    a = torch.randn(4096, 4096, dtype=torch.bfloat16)
    b = torch.randn(4096, 4096, dtype=torch.bfloat16)
    timings = {name: float("inf") for name in variants}
    peak_s = conv_s = float("inf")
    for _ in range(args.repeat):
        for name, fn in variants.items():
            timings[name] = min(timings[name], machine.best_of(fn, 1))
        peak_s = min(peak_s, machine.best_of(lambda: a @ b, 1))
        conv_s = min(conv_s, machine.best_of(run_conv4_2, 3))
    matmul = 2 * 4096 ** 3 / peak_s
    peak = max(matmul, conv4_2_flop / conv_s)
    base = timings["bf16 autocast channels-last (old default)"]
    print(f"  measured peaks (same rounds): bf16 4096^3 matmul {matmul / 1e12:.3f} TFLOP/s, "
          f"conv4_2 alone {conv4_2_flop / conv_s / 1e12:.3f} TFLOP/s; shares below are of the "
          f"larger, {peak / 1e12:.3f}")
    for name, fn in variants.items():
        cmin, cmean = cell_cosines(reference, fn())
        t = timings[name]
        print(f"  VGG-16 {name:<44} {t:7.3f} s/image  {2 * macs / t / 1e12:6.3f} TFLOP/s "
              f"= {2 * macs / t / peak:6.1%} of the peak, {base / t:5.2f}x the old default; "
              f"cosine vs fp32 min {cmin:.6f} mean {cmean:.6f}")
    ort_s = onnxruntime_seconds(x, args.repeat)
    print("  VGG-16 ONNX Runtime CPU fp32        "
          + ("not installed (pip install onnxruntime to compare)" if ort_s is None
             else f"{ort_s:7.3f} s/image  {2 * macs / ort_s / 1e9:7.1f} GFLOP/s"))
    for label, nominal in machine.peaks().items():
        best = min((k for k in timings if k.startswith(label[:4])), key=timings.__getitem__)
        print(f"  nominal peak {label:<16} {nominal / 1e9:8.1f} GFLOP/s; the best {label[:4]} "
              f"variant ({best}) reaches {2 * macs / timings[best] / nominal:6.1%} of it")
    for precision in ("fp32", "bf16"):
        ex = LCFExtractor(precision=precision, device="cpu",  # type: ignore[arg-type]
                          engine="torch")
        s = machine.best_of(lambda ex=ex: ex.feature_maps([work]), args.repeat)
        print(f"  LCFExtractor vgg16 pool5 {precision} (network + L2)       {s:7.3f} s/image")
    for batch in (1, 2, 4):
        ex = LCFExtractor(device="cpu", batch_size=batch, engine="torch")
        works = [work] * batch
        s = machine.best_of(lambda ex=ex, works=works: ex.feature_maps(works), args.repeat) / batch
        print(f"  LCFExtractor default, batch {batch}: {s:7.3f} s/image = {1 / s:5.2f} images/s")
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
