"""VGG-16 (pool5) on the CPU through every runtime that installs here, against a fp32 matmul
measured in the same rounds.

Variants (fp32 unless named): PyTorch eager channels-last, PyTorch pre-packed oneDNN
convolutions on the whole image and with blocks 1-2 on row strips (the default), OpenCV DNN,
ONNX Runtime and OpenVINO (each where importable) on the same weights as one ONNX graph
(:func:`vgg16_onnx`), and ONNX Runtime static int8 (QDQ, per-channel weights, calibrated on
the timed image) with ``--int8``. The baseline is a 4096^3 fp32 ``torch.mm`` timed in every
round. Rounds interleave the variants; each figure is the best and the median over rounds, as
TFLOP/s and as a share of the matmul's best rate. Accuracy: per-cell cosine of the
L2-normalised pool5 cells against PyTorch fp32 eager on ``--images`` real photographs
(Penn-Fudan) at the same size.

Run: PYTHONPATH=src .venv/bin/python benchmarks/bench_cpu_backends.py [--rounds 3] [--int8]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

import machine
from objchange.components.backbone import VGG16Weights, build_vgg16, preprocess, read_vgg16_onnx
from objchange.components.lcf import l2_normalise_cells, striped
from objchange.components.packed import pack_sequential
from objchange.core.image import read_image
from objchange.core.resize import resize_rgb
from objchange.io.weights import resolve

WIDTH, HEIGHT = 1024, 768
Runner = Callable[[np.ndarray], np.ndarray]


def vgg16_flops(width: int, height: int) -> float:
    from bench_lcf import vgg16_macs

    return 2.0 * vgg16_macs(width, height)


def vgg16_onnx(weights: VGG16Weights) -> bytes:
    """The conv stack to pool5 as a serialised ONNX model: input (1, 3, H, W) float32 (already
    preprocessed), output (1, 512, H/32, W/32)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, inits, x = [], [], "input"
    for i, (k, b) in enumerate(zip(weights.kernels, weights.biases, strict=True)):
        inits += [numpy_helper.from_array(k, f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes += [helper.make_node("Conv", [x, f"w{i}", f"b{i}"], [f"c{i}"], pads=[1, 1, 1, 1],
                                   kernel_shape=[3, 3]),
                  helper.make_node("Relu", [f"c{i}"], [f"r{i}"])]
        x = f"r{i}"
        if i in (1, 3, 6, 9, 12):
            nodes.append(helper.make_node("MaxPool", [x], [f"p{i}"], kernel_shape=[2, 2],
                                          strides=[2, 2]))
            x = f"p{i}"
    graph = helper.make_graph(
        nodes, "vgg16_pool5",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, HEIGHT, WIDTH])],
        [helper.make_tensor_value_info(x, TensorProto.FLOAT, [1, 512, HEIGHT // 32, WIDTH // 32])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return bytes(model.SerializeToString())


def torch_runners(weights: VGG16Weights) -> dict[str, Runner]:
    net = build_vgg16(weights).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    whole = pack_sequential(net.features[:31], dtype=torch.float32)
    strips = striped(pack_sequential(net.features[:31], dtype=torch.float32))

    def make(module: Callable[[torch.Tensor], torch.Tensor]) -> Runner:
        def run(x: np.ndarray) -> np.ndarray:
            t = torch.from_numpy(x).contiguous(memory_format=torch.channels_last)
            with torch.inference_mode():
                return module(t).contiguous().numpy()
        return run
    return {"torch fp32 eager channels-last": make(lambda t: net(t, "pool5")),
            "torch fp32 pre-packed": make(whole),
            "torch fp32 pre-packed, strips (default)": make(strips)}


def opencv_runner(model: bytes) -> Runner:
    import cv2

    cv2.setNumThreads(machine.cores())
    net = cv2.dnn.readNetFromONNX(np.frombuffer(model, np.uint8))

    def run(x: np.ndarray) -> np.ndarray:
        net.setInput(x)
        return np.asarray(net.forward())
    return run


def onnxruntime_runner(model: bytes) -> Runner:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = machine.cores()
    session = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    return lambda x: np.asarray(session.run(None, {"input": x})[0])


def onnxruntime_int8_runner(model: bytes, calibration: np.ndarray) -> Runner:
    """Static QDQ int8 (per-channel weights, uint8 activations) calibrated on ``calibration``."""
    import tempfile

    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    class One(CalibrationDataReader):
        def __init__(self) -> None:
            self.items = iter([{"input": calibration}])

        def get_next(self) -> dict[str, np.ndarray] | None:
            return next(self.items, None)

    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "fp32.onnx", Path(tmp) / "int8.onnx"
        src.write_bytes(model)
        quantize_static(str(src), str(dst), One(), quant_format=QuantFormat.QDQ,
                        per_channel=True, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8)
        return onnxruntime_runner(dst.read_bytes())


def openvino_runner(model: bytes) -> Runner:
    import openvino as ov

    core = ov.Core()
    compiled = core.compile_model(core.read_model(model, b""), "CPU",
                                  {"INFERENCE_NUM_THREADS": machine.cores(),
                                   "INFERENCE_PRECISION_HINT": "f32",
                                   "PERFORMANCE_HINT": "LATENCY"})
    request = compiled.create_infer_request()

    def run(x: np.ndarray) -> np.ndarray:
        request.infer({0: x})
        return np.asarray(request.get_output_tensor(0).data).copy()
    return run


def real_images(n: int) -> list[np.ndarray]:
    folder = machine.SHARED / "data/PennFudanPed/PNGImages"
    files = sorted(folder.glob("*.png"))[:n] if folder.is_dir() else []
    if not files:
        return [machine.photo((WIDTH, HEIGHT))]
    return [resize_rgb(read_image(f), (WIDTH, HEIGHT)) for f in files]


def cosines(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    ta, tb = (l2_normalise_cells(torch.from_numpy(v).float()) for v in (a, b))
    cos = (ta * tb).sum(dim=1)
    return float(cos.min()), float(cos.mean())


def timed_rounds(runners: dict[str, Callable[[], object]], rounds: int) -> tuple[
        dict[str, list[float]], float]:
    """Seconds of every call over interleaved rounds, each round ending with a 4096^3 fp32
    matmul; and the matmul's best FLOP/s."""
    a, b = torch.randn(4096, 4096), torch.randn(4096, 4096)
    runners = {**runners, "matmul": lambda: torch.mm(a, b)}
    times: dict[str, list[float]] = {name: [] for name in runners}
    for _ in range(rounds):
        for name, run in runners.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
        print("  round: " + ", ".join(f"{n} {t[-1]:.3f} s" for n, t in times.items()),
              flush=True)
    matmul = times.pop("matmul")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {rounds} rounds; "
          f"fp32 4096^3 matmul best {2 * 4096 ** 3 / min(matmul) / 1e12:.3f} TFLOP/s, median "
          f"{2 * 4096 ** 3 / statistics.median(matmul) / 1e12:.3f}")
    return times, 2 * 4096 ** 3 / min(matmul)


def yolo(rounds: int, n_images: int) -> None:
    """YOLOv3-tiny at the default input (1024 x 768 for a 1024 x 768 photograph): OpenCV DNN,
    torch fp32 pre-packed (the torch backend) and torch fp32 eager; whole detector per image;
    the boxes of each against OpenCV's on ``n_images`` real photographs."""
    from objchange.components.yolo.darknet import DarknetRunner, load_darknet
    from objchange.components.yolo.detector import YoloDetector

    images = real_images(n_images)
    opencv = YoloDetector(backend="opencv")
    packed = YoloDetector(backend="torch", device="cpu", precision="fp32")
    eager = YoloDetector(backend="torch", device="cpu", precision="fp32")
    eager._load()
    runner = eager._runner
    assert isinstance(runner, DarknetRunner)
    runner.packed = False  # the module as loaded, not packed
    net = load_darknet(eager.cfg.path, eager.weights.path, cfg_text=eager._cfg_text)
    runner.net = net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    detectors = {"OpenCV DNN": opencv, "torch fp32 pre-packed (default)": packed,
                 "torch fp32 eager channels-last": eager}
    want = [opencv(im) for im in images]
    for name, det in detectors.items():
        got = [det(im) for im in images]
        worst = max(float(np.abs(g.xyxy - w.xyxy).max(initial=0.0)) if len(g) == len(w)
                    else float("inf") for g, w in zip(got, want, strict=True))
        print(f"  {name}: {sum(len(g) for g in got)} boxes on {len(images)} images, largest "
              f"corner difference from OpenCV's {worst:.2e} px", flush=True)
    image = images[0]
    times, matmul = timed_rounds({n: (lambda d=d: d(image)) for n, d in detectors.items()},
                                 rounds)
    flops = yolo_flops(packed)
    print(f"YOLOv3-tiny at {packed.network_input_size(WIDTH, HEIGHT)} ({flops:.3e} FLOPs), "
          f"whole detector per image")
    for name in detectors:
        best, med = min(times[name]), statistics.median(times[name])
        print(f"  {name:<44} best {best:6.3f} s ({flops / best / 1e12:.3f} TFLOP/s = "
              f"{flops / best / matmul:5.1%} of the matmul), median {med:6.3f} s")


def yolo_flops(det: object) -> float:
    """FLOPs of the detector's convolutions at 1024 x 768, counted with forward hooks."""
    from objchange.components.yolo.darknet import load_darknet

    total = [0.0]

    def hook(module: torch.nn.Module, _: object, out: torch.Tensor) -> None:
        if isinstance(module, torch.nn.Conv2d):
            k = module.weight[0].numel()
            total[0] += 2.0 * k * out.numel()
    net = load_darknet(det.cfg.path, det.weights.path)  # type: ignore[attr-defined]
    for m in net.modules():
        m.register_forward_hook(hook)
    with torch.inference_mode():
        net(torch.zeros(1, 3, HEIGHT, WIDTH))
    return total[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="interleaved timed rounds")
    parser.add_argument("--images", type=int, default=1, help="real images for the accuracy")
    parser.add_argument("--int8", action="store_true", help="add ONNX Runtime static int8")
    parser.add_argument("--only", choices=("vgg16", "yolo"), help="one network only")
    args = parser.parse_args()
    print(machine.describe())
    if args.only != "vgg16":
        yolo(args.rounds, args.images)
    if args.only != "yolo":
        vgg16(args)


def vgg16(args: argparse.Namespace) -> None:
    weights = read_vgg16_onnx(resolve("vgg16").path)
    images = real_images(args.images)
    inputs = [preprocess(im[None], weights.preprocessing).numpy() for im in images]
    model = vgg16_onnx(weights)
    runners = torch_runners(weights)
    for label, module, make in (("OpenCV DNN fp32", "cv2", opencv_runner),
                                ("ONNX Runtime fp32", "onnxruntime", onnxruntime_runner),
                                ("OpenVINO fp32", "openvino", openvino_runner)):
        if importlib.util.find_spec(module) is None:
            print(f"  {label}: not installed")
            continue
        t0 = time.perf_counter()
        runners[label] = make(model)
        print(f"  {label}: built in {time.perf_counter() - t0:.2f} s")
    if args.int8 and importlib.util.find_spec("onnxruntime") is not None:
        t0 = time.perf_counter()
        runners["ONNX Runtime int8 (static QDQ, per-channel)"] = onnxruntime_int8_runner(
            model, inputs[0])
        print(f"  int8: quantised in {time.perf_counter() - t0:.1f} s")
    x = inputs[0]
    outputs: dict[str, np.ndarray] = {}

    def keep(name: str, run: Runner) -> Callable[[], object]:
        def call() -> None:
            outputs[name] = run(x)
        return call
    times, matmul = timed_rounds({n: keep(n, r) for n, r in runners.items()}, args.rounds)
    accuracy = {}
    reference = outputs["torch fp32 eager channels-last"]
    others = [runners["torch fp32 eager channels-last"](v) for v in inputs[1:]]
    for name, run in runners.items():
        pairs = [cosines(reference, outputs[name])]
        pairs += [cosines(ref, run(v)) for ref, v in zip(others, inputs[1:], strict=True)]
        accuracy[name] = (min(p[0] for p in pairs), statistics.fmean(p[1] for p in pairs))
    flops = vgg16_flops(WIDTH, HEIGHT)
    print(f"VGG-16 pool5 at {WIDTH} x {HEIGHT} ({flops:.3e} FLOPs); cosines vs torch fp32 eager "
          f"on {len(inputs)} real images")
    for name in runners:
        best, med = min(times[name]), statistics.median(times[name])
        cmin, cmean = accuracy[name]
        print(f"  {name:<44} best {best:6.3f} s ({flops / best / 1e12:.3f} TFLOP/s = "
              f"{flops / best / matmul:5.1%} of the matmul), median {med:6.3f} s; cosine min "
              f"{cmin:.6f} mean {cmean:.6f}")


if __name__ == "__main__":
    main()
