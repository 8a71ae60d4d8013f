"""YOLOv3-tiny proposals: seconds per KITTI frame and pedestrians found, by network input size.

Pedestrians: 32 Penn-Fudan pedestrians (cut out with their masks, converted to gray) are pasted
one per frame into 32 KITTI odometry frames (1226 x 370 / 1241 x 376, gray), standing on the road
with a ground-plane height (``1.7 / 1.65 * (foot row - horizon row)``, horizon at mid-height,
30 - 150 px tall). A pedestrian counts as found when a "person" box has IoU >= 0.5 with its
pasted mask's tight box. Seeded: the same figures every run on the same machine.

Run: .venv/bin/python benchmarks/bench_yolo.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numpy.typing import NDArray

import machine
from objchange.components.yolo.detector import YoloDetector
from objchange.core.boxes import iou_matrix
from objchange.core.image import read_image
from objchange.core.resize import resize_rgb

KITTI = machine.SHARED / "data/kitti-odometry-stereo"
PENN = machine.SHARED / "data/PennFudanPed"
SETTINGS: dict[str, dict[str, object]] = {
    "416 x 416 (the cfg's size, squashed)": {"input_size": (416, 416)},
    "608 x 608 (squashed)": {"input_size": (608, 608)},
    "long side 1024": {"input_long_side": 1024},
    "long side 1216 (default)": {},
    "1216 x 384": {"input_size": (1216, 384)},
    "2432 x 736 (enlarged 2x)": {"input_size": (2432, 736)},
}


def pasted_frames(n: int, seed: int = 7) -> list[tuple[NDArray[np.uint8], NDArray[np.float32]]]:
    """``n`` (KITTI frame with one pasted pedestrian, its (4,) xyxy box) pairs."""
    rng = np.random.default_rng(seed)
    frames = sorted(KITTI.glob("KITTI_sequence_*/image_l/*.png"))
    masks = sorted((PENN / "PedMasks").glob("*_mask.png"))
    out = []
    for frame_path in rng.choice(frames, size=n, replace=False):
        frame = read_image(frame_path).copy()
        h_img, w_img = frame.shape[:2]
        mask_path = masks[int(rng.integers(len(masks)))]
        labels = read_image(mask_path)[:, :, 0]
        person = int(rng.integers(1, int(labels.max()) + 1))
        photo = read_image(PENN / "PNGImages" / mask_path.name.replace("_mask", ""))
        rows, cols = np.nonzero(labels == person)
        y0, y1, x0, x1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        horizon = h_img / 2
        foot = int(rng.integers(int(horizon + 30 * 1.65 / 1.7), int(horizon + 150 * 1.65 / 1.7)))
        height = round(1.7 / 1.65 * (foot - horizon))
        width = max(1, round((x1 - x0) * height / (y1 - y0)))
        cut = resize_rgb(np.ascontiguousarray(photo[y0:y1, x0:x1]), (width, height))
        alpha = resize_rgb(np.repeat((labels[y0:y1, x0:x1] == person)[:, :, None] * 255, 3, 2)
                           .astype(np.uint8), (width, height))[:, :, 0] >= 128
        gray = np.round(cut @ np.array([0.299, 0.587, 0.114])).astype(np.uint8)
        left = int(rng.integers(0, w_img - width))
        region = frame[foot - height:foot, left:left + width]
        region[alpha] = gray[alpha][:, None]
        rr, cc = np.nonzero(alpha)
        box = np.array([left + cc.min(), foot - height + rr.min(), left + cc.max() + 1,
                        foot - height + rr.max() + 1], np.float32)
        out.append((frame, box))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per size (best kept)")
    parser.add_argument("--pedestrians", type=int, default=32)
    args = parser.parse_args()
    print(machine.describe())
    frame = read_image(KITTI / "KITTI_sequence_1/image_l/000000.png")
    pasted = pasted_frames(args.pedestrians)
    heights = [float(b[3] - b[1]) for _, b in pasted]
    print(f"{len(pasted)} pasted pedestrians, {min(heights):.0f} - {max(heights):.0f} px tall "
          f"(median {np.median(heights):.0f})")
    for label, options in SETTINGS.items():
        det = YoloDetector(**options)  # type: ignore[arg-type]
        det(frame)
        times = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            boxes = det(frame)
            times.append(time.perf_counter() - t)
        found = 0
        for image, truth in pasted:
            people = det(image)
            people = people[np.array([n == "person" for n in people.label_names()], bool)]
            found += bool(len(people)) and iou_matrix(truth[None], people.xyxy).max() >= 0.5
        size = det.network_input_size(frame.shape[1], frame.shape[0])
        print(f"  YOLOv3-tiny {label:<38} input {size[0]:>4} x {size[1]:<4} "
              f"{min(times):6.3f} s/frame  {len(boxes):2d} boxes on seq 1 frame 0  "
              f"pedestrians found {found:2d} / {len(pasted)}")
    print("(2 cores shared with other work while measuring: times are noisy upper bounds)")


if __name__ == "__main__":
    main()
