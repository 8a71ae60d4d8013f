"""Build the development benchmark from ../shared/data (written outside the repository).

Backgrounds (real views of one place):
- KITTI odometry sequences 1 and 2 (grayscale, 51 frames each): stereo pairs (left view the
  reference, right view the query, frames 0, 5, ..., 50) and forward-motion pairs (frame t the
  reference, t + 4 the query, about 4-5 m further on, t = 2, 7, ..., 42); horizon at the
  principal point row of calib.txt (P0), distractors shifted by the ground-plane stereo disparity
  (baseline 0.54 m / camera height 1.65 m) in the stereo pairs;
- the colour KITTI 2015 stereo pair 000046_10 (no calibration in shared/: horizon at half the
  height).
``--pairs`` of these (default 40; the colour pair always, the rest drawn with the seed) get one or
two Penn-Fudan pedestrians pasted into the query (the changes) and one or two distractor
pedestrians pasted into both views. Pedestrians listed in Penn-Fudan's added-object-list.txt (the
small, heavily occluded ones labelled only in the later release), those cut by the photo's border
and those under 100 px are not used. In the grayscale KITTI frames the cut-outs are made gray.
The t / t + 4 pairs also hold real, unannotated changes (moving cars), as real data does.

Run: .venv/bin/python benchmarks/make_dev_benchmark.py [--out /tmp/objchange-dev-benchmark]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from objchange.datasets.synth import (
    KITTI_DISPARITY_RATIO,
    Background,
    SynthOptions,
    build_benchmark,
    load_penn_fudan,
)
from objchange.io.manifest import load_manifest

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
DEFAULT_OUT = Path("/tmp/objchange-dev-benchmark")
FORWARD_STEP = 4


def principal_row(calib: Path) -> float:
    """cy of P0, the first 3 x 4 projection matrix (12 numbers, optionally after "P0:") of a KITTI
    odometry calib.txt."""
    first = calib.read_text(encoding="utf-8").splitlines()[0].split()
    values = [float(v) for v in (first[1:] if first[0].endswith(":") else first)]
    if len(values) != 12:
        raise ValueError(f"{calib}: expected 12 numbers of P0 on the first line")
    return values[6]


def candidate_backgrounds(data: Path) -> list[Background]:
    """Every background pair the shared data offers (see the module docstring)."""
    out = []
    for seq in (1, 2):
        folder = data / "kitti-odometry-stereo" / f"KITTI_sequence_{seq}"
        cy = principal_row(folder / "calib.txt")
        n = len(list((folder / "image_l").glob("*.png")))
        for t in range(0, n, 5):
            name = f"{t:06d}.png"
            out.append(Background(f"kitti{seq}-stereo-{t:02d}", folder / "image_l" / name,
                                  folder / "image_r" / name, horizon_y=cy,
                                  disparity_ratio=KITTI_DISPARITY_RATIO))
        for t in range(2, n - FORWARD_STEP, 5):
            out.append(Background(f"kitti{seq}-forward-{t:02d}", folder / "image_l" /
                                  f"{t:06d}.png",
                                  folder / "image_l" / f"{t + FORWARD_STEP:06d}.png",
                                  horizon_y=cy))
    k15 = data / "kitti2015-stereo-pair" / "training"
    out.append(Background("kitti2015-stereo-000046", k15 / "image_2" / "000046_10.png",
                          k15 / "image_3" / "000046_10.png",
                          disparity_ratio=KITTI_DISPARITY_RATIO))
    return out


def inside_repository(out: Path) -> str | None:
    """The error for an ``--out`` inside this repository (data sets are never written into
    it), or None."""
    repo = Path(__file__).resolve().parents[1]
    if out.resolve().is_relative_to(repo):
        return f"--out: expected a folder outside the repository {repo}, got {out}"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--pairs", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    refused = inside_repository(args.out)
    if refused:
        print(refused, file=sys.stderr)
        return 2
    candidates = candidate_backgrounds(DATA)
    if not 1 <= args.pairs <= len(candidates):
        print(f"--pairs: expected 1..{len(candidates)}, got {args.pairs}", file=sys.stderr)
        return 2
    colour, gray = candidates[-1:], candidates[:-1]
    rng = np.random.default_rng(args.seed)
    chosen = sorted(rng.choice(len(gray), size=args.pairs - 1, replace=False).tolist())
    backgrounds = [gray[i] for i in chosen] + colour
    start = time.perf_counter()
    cutouts = load_penn_fudan(DATA / "PennFudanPed")
    loaded = time.perf_counter()
    path = build_benchmark(backgrounds, cutouts, args.out, seed=args.seed,
                           options=SynthOptions())
    done = time.perf_counter()
    manifest = load_manifest(path)
    heights = np.concatenate([p.changes[:, 3] - p.changes[:, 1] for p in manifest.pairs])
    n_dis = sum(len(p.extra["distractors"]) for p in manifest.pairs)
    kinds = {k: sum(k in p.id for p in manifest.pairs) for k in ("stereo", "forward")}
    print(f"manifest: {path}")
    print(f"pairs: {len(manifest)} ({kinds['stereo']} stereo, {kinds['forward']} forward "
          f"t/t+{FORWARD_STEP})")
    print(f"cut-outs: {len(cutouts)} Penn-Fudan pedestrians ({loaded - start:.1f} s to load)")
    print(f"new objects: {heights.size}, height px min {heights.min():.0f} / median "
          f"{np.median(heights):.0f} / max {heights.max():.0f}; distractors: {n_dis}")
    print(f"generation: {done - loaded:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
