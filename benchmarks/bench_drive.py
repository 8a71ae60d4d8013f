"""Drive mode on all 102 KITTI frames: retrieval accuracy with and without positions, how the
pedestrian frames rank, and the time per frame with the references stored.

The scene is the tests' (tests/kitti_drive.py): references from the left camera of both
sequences (sequence 2 moved 10 km away), the drive from the right camera (0.54 m to the right)
with seeded position noise and Penn-Fudan pedestrians pasted into every 4th frame. With
``--descriptors`` it also compares, on the clean frames, the reference map's quadrant descriptor
with the plain whole-map mean (the same frame found by descriptor alone).

    python benchmarks/bench_drive.py --long-side 1024 --method pointwise [--descriptors]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import machine

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from kitti_drive import build_scene, kitti_dir
from objchange.cli import main
from objchange.components.base import ComponentSet
from objchange.components.config import ComponentConfig
from objchange.core.integral import FeatureMap
from objchange.core.prepare import prepare_image
from objchange.drive import Drive, read_positions
from objchange.drive.descriptor import global_descriptor
from objchange.io.store import ReferenceStore

SHARED = Path(__file__).resolve().parents[2] / "shared"
FRAMES = 51


def accuracy(frames: list[dict[str, object]], truth: dict[str, str | None]) -> float:
    hits = [f["reference"] == truth[str(f["query"])] for f in frames
            if truth[str(f["query"])] is not None]
    return float(np.mean(hits))


def pedestrians_on_top(frames: list[dict[str, object]], pedestrian: dict[str, bool]) -> str:
    ranked = [str(f["query"]) for f in frames if f["skipped"] is None]
    count = sum(pedestrian[q] for q in ranked)
    top = sum(pedestrian[q] for q in ranked[:count])
    return f"{top}/{count} pedestrian frames in the top {count}"


def whole_map_mean(data: np.ndarray) -> np.ndarray:
    v = data.mean(axis=(1, 2))
    return np.asarray(v / np.linalg.norm(v))


def compare_descriptors(long_side: int) -> None:
    lcf = ComponentSet(ComponentConfig(long_side=long_side))["lcf"]

    def maps(sequence: int, camera: str) -> list[FeatureMap]:
        folder = kitti_dir(SHARED, sequence) / f"image_{camera}"
        return [lcf.compute(prepare_image(folder / f"{f:06d}.png", long_side=long_side))
                for f in range(FRAMES)]

    ref = maps(1, "l") + maps(2, "l")
    qry = maps(1, "r") + maps(2, "r")
    for name, describe in (("whole-map mean", lambda m: whole_map_mean(m.data)),
                           ("quadrant means", global_descriptor)):
        r = np.stack([describe(m) for m in ref])
        q = np.stack([describe(m) for m in qry])
        hits = np.argmax(q @ r.T, axis=1) == np.arange(len(q))
        print(f"descriptor only, clean frames, {name}: {hits.mean():.3f} "
              f"({int(hits.sum())}/{hits.size})")


def main_() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--long-side", type=int, default=1024)
    ap.add_argument("--method", default="pointwise")
    ap.add_argument("--noise", type=float, default=1.0, help="position noise, metres")
    ap.add_argument("--descriptors", action="store_true")
    args = ap.parse_args()
    print(machine.describe())
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        queries = [(s, f) for s in (1, 2) for f in range(FRAMES)]
        scene = build_scene(SHARED, root, reference_frames={1: range(FRAMES), 2: range(FRAMES)},
                            query_frames=queries, pedestrian_frames=queries[::4], far_frame=25,
                            noise_m=args.noise)
        truth = {str(q): t for q, t in zip(scene.queries, scene.truth, strict=True)}
        pedestrian = {str(q): p for q, p in zip(scene.queries, scene.pedestrian, strict=True)}
        db = root / "refs.sqlite"
        common = ["--long-side", str(args.long_side), "--quiet"]
        t = time.perf_counter()
        main(["index", *map(str, scene.references), "--db", str(db), "--positions",
              str(scene.reference_csv), "--methods", args.method, *common])
        n = len(scene.references)
        print(f"index: {n} references, {(time.perf_counter() - t) / n:.2f} s per image")
        for label, extra in (("with positions", ["--positions", str(scene.query_csv)]),
                             ("descriptor only", [])):
            out = root / label.replace(" ", "-")
            t = time.perf_counter()
            main(["drive", *map(str, scene.queries), "--db", str(db), "--out", str(out),
                  "--method", args.method, *common, *extra])
            per = (time.perf_counter() - t) / len(scene.queries)
            frames = json.loads((out / "drive.json").read_text())["frames"]
            skipped = [f for f in frames if f["skipped"]]
            print(f"drive {label}: accuracy {accuracy(frames, truth):.3f} over "
                  f"{sum(t is not None for t in truth.values())} frames, {len(skipped)} skipped, "
                  f"{pedestrians_on_top(frames, pedestrian)}, {per:.2f} s per frame (outputs "
                  "written)")
        positions = read_positions(scene.query_csv, scene.queries)
        with ReferenceStore(db, create=False) as store:
            drive = Drive(store, method=args.method,
                          config=ComponentConfig(long_side=args.long_side))
            sample = list(zip(scene.queries, positions, strict=True))[:20]
            drive.process(*sample[0])
            t = time.perf_counter()
            for q, p in sample:
                drive.process(q, p)
            print(f"Drive.process (API, no outputs): "
                  f"{(time.perf_counter() - t) / len(sample):.2f} s per frame")
    if args.descriptors:
        compare_descriptors(args.long_side)


if __name__ == "__main__":
    main_()
