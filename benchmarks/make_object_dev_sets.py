"""Build the change-object development sets from ../shared/data (written outside the repository).

- ``nochange.json``: real pairs without any change: KITTI odometry left / right views of the same
  instant (sequences 1 and 2, frames 2, 12, 22, 32, 42, not pasted into) and the colour KITTI 2015
  stereo pair; CDnet frames of the temporal ROI without motion or unknown pixels (pedestrians,
  traffic, fall; ``--cdnet-frames`` each, evenly spaced) against the reference frame of the CDnet
  development sets. ``"changes": []``.
- ``disappear.json``: the KITTI development benchmark (``benchmarks/make_dev_benchmark.py``) with
  the two views swapped: the pasted pedestrians are in the reference only, ``"disappeared"``
  their boxes in reference pixels, ``"changes": []`` (the distractors stay in both views).
- ``all.json``: the pairs of the manifests given with ``--with`` (e.g. the CDnet and KITTI
  development sets) and of the two above, for the verdict's AUROC over pairs with and without
  change.

Run: .venv/bin/python benchmarks/make_object_dev_sets.py --kitti /work/devdata/kitti/manifest.json
     --out /tmp/changes-dev [--with /work/devdata/pedestrians.json ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from make_dev_benchmark import inside_repository
from objchange.core.image import read_mask
from objchange.datasets.cdnet import labels_to_masks, read_temporal_roi
from objchange.io.manifest import load_manifest, pair_record, write_manifest

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CDNET = {"pedestrians": ("baseline/pedestrians", 300), "traffic": ("cameraJitter/traffic", 900),
         "fall": ("dynamicBackground/fall", 1010)}
KITTI_FRAMES = (2, 12, 22, 32, 42)
UNKNOWN = 170


def motion_free_frames(video: Path, reference: int, count: int) -> list[int]:
    """``count`` evenly spaced frames of the temporal ROI (and of the frames present) whose
    ground truth has no motion and no unknown pixel, the reference frame left out."""
    first, last = read_temporal_roi(video / "temporalROI.txt")
    free = []
    for number in range(first, last + 1):
        gt = video / "groundtruth" / f"gt{number:06d}.png"
        if number == reference or not gt.is_file() or not (
                video / "input" / f"in{number:06d}.jpg").is_file():
            continue
        labels = read_mask(gt)[:, :, 0]
        if not labels_to_masks(labels)[0].any() and not (labels == UNKNOWN).any():
            free.append(number)
    if len(free) < count:
        raise ValueError(f"{video}: {len(free)} motion-free frames, expected {count}")
    picks = np.linspace(0, len(free) - 1, count).round().astype(int)
    return [free[k] for k in picks]


def nochange_records(out: Path, cdnet_frames: int) -> list[dict[str, object]]:
    records = []
    for seq in (1, 2):
        folder = DATA / "kitti-odometry-stereo" / f"KITTI_sequence_{seq}"
        for t in KITTI_FRAMES:
            name = f"{t:06d}.png"
            records.append(pair_record(f"kitti{seq}-stereo-{t:02d}-nochange",
                                       folder / "image_l" / name, folder / "image_r" / name,
                                       [], base=out))
    k15 = DATA / "kitti2015-stereo-pair" / "training"
    records.append(pair_record("kitti2015-stereo-000046-nochange",
                               k15 / "image_2" / "000046_10.png",
                               k15 / "image_3" / "000046_10.png", [], base=out))
    for name, (folder, reference) in CDNET.items():
        video = DATA / "cdnet2014" / folder
        for number in motion_free_frames(video, reference, cdnet_frames):
            records.append(pair_record(f"{name}-{number:06d}-nochange",
                                       video / "input" / f"in{reference:06d}.jpg",
                                       video / "input" / f"in{number:06d}.jpg", [], base=out,
                                       frame=number, reference_frame=reference))
    return records


def disappear_records(kitti: Path, out: Path) -> list[dict[str, object]]:
    manifest = load_manifest(kitti)
    return [pair_record(f"{p.id}-swapped", Path(str(p.query)), Path(str(p.reference)), [],
                        base=out, disappeared=p.changes.tolist())
            for p in manifest.pairs]


def union_records(manifests: list[Path], out: Path) -> list[dict[str, object]]:
    records = []
    for path in manifests:
        for p in load_manifest(path).pairs:
            def local(value: object) -> Path | None:
                return None if value is None else Path(str(value))
            records.append(pair_record(
                p.id, Path(str(p.reference)), Path(str(p.query)), p.changes.tolist(), base=out,
                change_mask=local(p.change_mask), ignore_mask=local(p.ignore_mask),
                **({"disappeared": p.disappeared.tolist()} if len(p.disappeared) else {})))
    return records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--kitti", type=Path, required=True,
                        help="the KITTI development benchmark's manifest.json")
    parser.add_argument("--out", type=Path, default=Path("/tmp/changes-dev"))
    parser.add_argument("--cdnet-frames", type=int, default=6)
    parser.add_argument("--with", dest="others", type=Path, nargs="*", default=[],
                        help="manifests whose pairs all.json holds too")
    args = parser.parse_args(argv)
    refused = inside_repository(args.out)
    if refused:
        print(refused, file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    for name, records in (("nochange.json", nochange_records(args.out, args.cdnet_frames)),
                          ("disappear.json", disappear_records(args.kitti, args.out))):
        path = write_manifest(args.out / name, records)
        print(f"{path}: {len(load_manifest(path))} pairs")
    union = [*args.others, args.out / "nochange.json", args.out / "disappear.json"]
    path = write_manifest(args.out / "all.json", union_records(union, args.out))
    print(f"{path}: {len(load_manifest(path))} pairs")
    print(json.dumps({"cdnet_frames": args.cdnet_frames, "kitti_frames": KITTI_FRAMES}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
