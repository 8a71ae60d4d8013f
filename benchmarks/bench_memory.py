"""Peak resident memory of ``objchange detect`` on a large photo (6000 x 4000 JPEG) and on the
same scene at 1024 x 683, per method, each in a fresh process.

Run: .venv/bin/python benchmarks/bench_memory.py [--methods sift,hybrid] [--size 6000x4000]

The photos are two Penn-Fudan images (../shared/data) enlarged and saved as JPEG (quality 90)
into a temporary folder. The figure is the child process's ``ru_maxrss`` (Linux: KiB), so it
includes the models (VGG-16 alone is about 0.55 GB of weights); the difference between the large
and the small photo is what the photo's size costs.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image

SHARED = Path(__file__).resolve().parents[2] / "shared"
SOURCES = ("FudanPed00001.png", "FudanPed00002.png")


def photo(src: Path, size: tuple[int, int], out: Path) -> Path:
    with Image.open(src) as im:
        im.convert("RGB").resize(size, Image.Resampling.BICUBIC).save(out, quality=90)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--methods", default="sift,hybrid")
    parser.add_argument("--size", default="6000x4000")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        images = SHARED / "data/PennFudanPed/PNGImages"
        for method in args.methods.split(","):
            for label, size in (("large", (width, height)),
                                ("small", (1024, round(1024 * height / width)))):
                ref = photo(images / SOURCES[0], size, folder / f"ref-{label}.jpg")
                qry = photo(images / SOURCES[1], size, folder / f"qry-{label}.jpg")
                argv = [sys.executable, "-m", "objchange", "detect", str(ref), str(qry),
                        "--method", method, "--out", str(folder / f"out-{method}-{label}"),
                        "--quiet"]
                # One child per measurement: RUSAGE_CHILDREN keeps the largest child's peak.
                wrapper = [sys.executable, "-c",
                           "import resource, subprocess, sys; "
                           "subprocess.run(sys.argv[1:], check=True); "
                           "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)",
                           *argv]
                done = subprocess.run(wrapper, check=True, capture_output=True, text=True)
                mib = int(done.stdout.strip().splitlines()[-1]) / 1024
                print(f"{method:8s} {label:5s} {size[0]} x {size[1]}: peak RSS {mib:7.0f} MiB",
                      flush=True)


if __name__ == "__main__":
    main()
