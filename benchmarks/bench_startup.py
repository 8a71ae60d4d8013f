"""Start-up of one ``detect`` process: imports, weights, building and packing the networks, and
the whole ``detect --db`` of a 1024 x 768 query whose reference is stored.

Every figure is a fresh Python process (``-X importtime`` aside, what a user's run pays):

* ``import torch``, ``import onnx`` alone;
* the LCF extractor (VGG-16, fp32; engines "torch", i.e. packed, and "opencv"): weights read,
  network built (and packed), first 1024 x 768 image; with the user cache cold (a new
  ``$XDG_CACHE_HOME``) and warm;
* YOLOv3-tiny through OpenCV DNN and through torch: loaded, first image;
* ``objchange detect --db --no-pictures`` (method aligned, the default) with the reference in
  the store, for each of the sources in ``--src`` (e.g. this checkout's ``src`` and another
  checkout's, to compare code; each copied when the script starts), with its defaults.

Variants are interleaved over ``--rounds`` rounds; each round also times a 4096^3 fp32 matmul in
this process as the yardstick for the machine's load. Best and median per variant.

Run: .venv/bin/python benchmarks/bench_startup.py [--rounds 3] [--src src ../main/src]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import machine

PAIR = ("ref.png", "qry.png")

STAGES = r"""
import json, sys, time
t0 = time.perf_counter(); laps = {}
def lap(name):
    laps[name] = time.perf_counter() - t0
what = sys.argv[1]
import numpy as np
image = np.load(sys.argv[2])
if what.startswith("lcf-"):
    from objchange.components.lcf import LCFExtractor
    ex = LCFExtractor(device="cpu", precision="fp32", engine=what[4:])
    ex.preprocessing  # loads the engine's network
    lap("loaded")
    ex.feature_maps([image])
    lap("first image")
else:
    from objchange.components.yolo.detector import YoloDetector
    det = YoloDetector(backend=what, device="cpu", precision="fp32")
    det._load()
    lap("loaded")
    det(image)
    lap("first image")
print(json.dumps(laps))
"""


def run_python(args: list[str], env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True,
                          check=True)
    return time.perf_counter() - t0, done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--src", nargs="+", default=["src"], help="source folders to compare")
    args = parser.parse_args()
    import numpy as np
    import torch

    from objchange.core.image import read_image
    from objchange.core.resize import resize_rgb
    from objchange.datasets.demo import demo_pair

    print(machine.describe())
    tmp = Path(tempfile.mkdtemp(prefix="objchange-startup-"))
    pair = demo_pair()
    import cv2

    for name, rgb in zip(PAIR, (pair.reference, pair.query), strict=True):
        cv2.imwrite(str(tmp / name), cv2.cvtColor(resize_rgb(rgb, (1024, 768)),
                                                  cv2.COLOR_RGB2BGR))
    np.save(tmp / "image.npy", read_image(tmp / "qry.png"))
    srcs = []  # snapshots, so that edits while it runs change nothing
    for k, src in enumerate(args.src):
        copy = tmp / f"src{k}-{Path(src).resolve().parent.name}"
        shutil.copytree(src, copy / "src", ignore=shutil.ignore_patterns("__pycache__"))
        srcs.append(str(copy / "src"))
    base_env = {**os.environ, "PYTHONPATH": srcs[0], "XDG_CACHE_HOME": str(tmp / "cache")}
    # The stored reference: detect once per source (reference against itself, each with its
    # own default backends) into a store kept aside.
    for src in srcs:
        subprocess.run([sys.executable, "-m", "objchange", "detect", "--quiet", "--no-pictures",
                        "--db", str(tmp / "base.sqlite"), "--out", str(tmp / "out"),
                        str(tmp / PAIR[0]), str(tmp / PAIR[0])],
                       env={**base_env, "PYTHONPATH": src}, check=True)
    image = str(tmp / "image.npy")
    variants: dict[str, tuple[list[str], dict[str, str], bool]] = {
        "import torch": (["-c", "import torch"], base_env, False),
        "import onnx": (["-c", "import onnx"], base_env, False),
    }
    for engine in ("torch", "opencv"):
        for cache in ("cold", "warm"):
            variants[f"LCF extractor {engine}, user cache {cache}"] = (
                ["-c", STAGES, f"lcf-{engine}", image], base_env, cache == "cold")
    for backend in ("opencv", "torch"):
        variants[f"YOLOv3-tiny {backend}"] = (["-c", STAGES, backend, image], base_env, False)
    for src in srcs:
        variants[f"detect --db, {Path(src).parent.name}"] = (
            ["-m", "objchange", "detect", "--quiet", "--no-pictures", "--db",
             str(tmp / "run.sqlite"), "--out", str(tmp / "out"), str(tmp / PAIR[0]),
             str(tmp / PAIR[1])], {**base_env, "PYTHONPATH": src}, False)
    for engine in ("torch", "opencv"):  # fill the user cache
        run_python(["-c", STAGES, f"lcf-{engine}", image], base_env)
    a, b = torch.randn(4096, 4096), torch.randn(4096, 4096)
    times: dict[str, list[float]] = {name: [] for name in [*variants, "matmul"]}
    stages: dict[str, list[dict[str, float]]] = {name: [] for name in variants}
    for _ in range(args.rounds):
        for name, (argv, env, cold) in variants.items():
            if cold:
                env = {**env, "XDG_CACHE_HOME": str(tmp / "cold-cache")}
                shutil.rmtree(tmp / "cold-cache", ignore_errors=True)
            shutil.copyfile(tmp / "base.sqlite", tmp / "run.sqlite")
            seconds, out = run_python(argv, env)
            times[name].append(seconds)
            if out.startswith("{"):
                stages[name].append(json.loads(out))
        t0 = time.perf_counter()
        torch.mm(a, b)
        times["matmul"].append(time.perf_counter() - t0)
    matmul = times.pop("matmul")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {args.rounds} "
          f"rounds; fp32 4096^3 matmul best {2 * 4096 ** 3 / min(matmul) / 1e12:.3f} TFLOP/s, "
          f"median {2 * 4096 ** 3 / statistics.median(matmul) / 1e12:.3f}; seconds per fresh "
          f"process, best / median")
    for name, ts in times.items():
        laps = ""
        if stages[name]:
            keys = stages[name][0]
            laps = "; " + ", ".join(
                f"{k} at {statistics.median(s[k] for s in stages[name]):.2f}" for k in keys)
        print(f"  {name:<46} {min(ts):6.2f} / {statistics.median(ts):6.2f} s{laps}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
