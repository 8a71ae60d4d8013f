"""The online query as ``objchange detect --db`` runs it, split into the CNN forward passes and
everything else (decode, resize, hashing, store reads, BING, LOC, rendering, writing).

A reference image is indexed into a fresh store; then each repeat detects a new query frame
from its file against it and writes the result folder (``render.outputs.write_detection``),
exactly as the CLI does: with the pictures, and without them (``detect --no-pictures``: the
grid, result.json and the mask, what a machine reads). The stage seconds come from the
result's own ``timings_s``; the forward passes (VGG-16 network call, YOLO network call) are
timed on their own on the same working images, so "outside the forward passes" = total - the
two forward passes. Pairs: the demo pair resized to 1024 x 768 (written as JPEG files, like a
dash cam's) and a KITTI stereo pair (PNG, 1242 x 375).

Run: .venv/bin/python benchmarks/bench_online.py [--repeats 5] [--methods hybrid,aligned]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from PIL import Image

import machine
from objchange.core.resize import resize_rgb
from objchange.datasets.demo import demo_pair
from objchange.detector import ChangeDetector
from objchange.io.store import ReferenceStore
from objchange.render.outputs import write_detection

KITTI = machine.SHARED / "data/kitti-odometry-stereo/KITTI_sequence_1"


def pairs(folder: Path) -> dict[str, tuple[Path, Path]]:
    demo = demo_pair()
    out = {}
    for side, rgb in (("reference", demo.reference), ("query", demo.query)):
        Image.fromarray(resize_rgb(rgb, (1024, 768))).save(folder / f"demo_{side}.jpg",
                                                           quality=90)
    out["demo 1024 x 768 JPEG"] = (folder / "demo_reference.jpg", folder / "demo_query.jpg")
    if KITTI.is_dir():
        out["KITTI 1242 x 375 PNG"] = (KITTI / "image_l/000000.png", KITTI / "image_r/000000.png")
    return out


def new_frame(source: Path, path: Path, k: int) -> Path:
    """A copy of ``source`` with one pixel changed (a new frame: a new content key, so that
    nothing of it is in the cache or the store)."""
    rgb = np.asarray(Image.open(source).convert("RGB")).copy()
    rgb[0, 0] = (k * 37) % 256
    Image.fromarray(rgb).save(path, quality=90)
    return path


def forward_seconds(detector: ChangeDetector, query_path: Path, repeats: int) -> dict[str, float]:
    """Seconds of the VGG-16 and YOLO network calls alone on the query's working images."""
    image = detector.prepare(query_path)
    lcf = detector.components["lcf"].extractor  # type: ignore[attr-defined]
    from objchange.components.backbone import preprocess

    x = preprocess(image.working[None], lcf.net.preprocessing).to(torch.bfloat16).contiguous(
        memory_format=torch.channels_last)
    net = lcf._packed

    def run_lcf() -> None:
        with torch.inference_mode():
            net(x)

    yolo = detector.components["yolo"].detector  # type: ignore[attr-defined]
    seen = image.rgb if image.rgb.shape[1] > image.working.shape[1] else image.working
    import cv2

    size = yolo.network_input_size(int(seen.shape[1]), int(seen.shape[0]))
    yolo._load()
    if yolo.backend == "torch":
        resized = cv2.resize(seen, size, interpolation=cv2.INTER_LINEAR)[None]

        def run_yolo() -> None:
            yolo._runner(resized)
    else:
        blob = cv2.dnn.blobFromImages([seen], scalefactor=1 / 255.0, size=size, swapRB=False,
                                      crop=False)

        def run_yolo() -> None:
            yolo._net.setInput(blob)
            yolo._net.forward(yolo._output_names)

    return {"lcf forward": machine.best_of(run_lcf, repeats),
            "yolo forward": machine.best_of(run_yolo, repeats)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--methods", default="hybrid,aligned")
    args = parser.parse_args()
    print(machine.describe())
    with tempfile.TemporaryDirectory(prefix="objchange-online-") as tmp:
        folder = Path(tmp)
        for label, (ref_path, qry_path) in pairs(folder).items():
            for method, pictures in [(m, p) for m in args.methods.split(",")
                                     for p in (False, True)]:
                store = ReferenceStore(folder / f"{method}.sqlite")
                detector = ChangeDetector(method, store=store)
                detector.analyse(detector.prepare(ref_path))
                runs: list[dict[str, float]] = []
                for k in range(args.repeats + 1):  # the first run loads what is lazy
                    frame = new_frame(qry_path, folder / f"frame{k}{qry_path.suffix}", k)
                    start = time.perf_counter()
                    reference = detector.prepare(ref_path, name="reference")
                    query = detector.prepare(frame, name="query")
                    result = detector.detect(reference, query)
                    _, result = write_detection(result, reference.rgb if pictures else None,
                                                query.rgb if pictures else None,
                                                folder / "out", top=0.1)
                    wall = time.perf_counter() - start
                    detector.cache.forget(query)
                    if k:
                        runs.append({**result.timings, "wall": wall})
                forward = forward_seconds(detector, qry_path, args.repeats)
                store.close()
                stages = {name: statistics.median(r[name] for r in runs) for name in runs[0]}
                total = stages["wall"]
                fwd = forward["lcf forward"] + forward["yolo forward"]
                parts = ", ".join(f"{name} {1e3 * s:.0f}" for name, s in stages.items()
                                  if name not in ("total", "wall") and s > 0)
                kind = "with" if pictures else "no"
                print(f"{label}, {method}, {kind} pictures: online {1e3 * total:.0f} ms (median of "
                      f"{args.repeats}; stages ms: {parts}); forward passes: LCF "
                      f"{1e3 * forward['lcf forward']:.0f} + YOLO "
                      f"{1e3 * forward['yolo forward']:.0f} ms; outside them "
                      f"{1e3 * (total - fwd):.0f} ms = {100 * (total - fwd) / total:.1f} %")
    print("(2 cores shared with other work while measuring: figures are noisy)")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
