"""Write the IMAGES_AND_BOXES lists that train and evaluate objchange's packaged BING model.

    .venv/bin/python scripts/make_bing_training_set.py --out /tmp/bing-data

writes, pointing into ../shared/data (nothing is copied):

- ``bing_train.json``: the Penn-Fudan training images (4 of every 5, by file name) with their
  annotated pedestrian boxes, plus every ``--kitti-every``-th left frame of the two KITTI
  odometry sequences (all of them by default) and the KITTI 2015 left frame, with the boxes
  YOLO (objchange.components.yolo, the packaged YOLOv3-tiny) finds there with a class score
  >= ``--yolo-confidence`` (``--no-kitti``: Penn-Fudan only);
- ``bing_heldout.json``: the held-out Penn-Fudan images (positions 0, 5, 10, ... by file name),
  which neither our model nor the VOC 2007 reference model was trained on.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from objchange.components.bing.train import TrainingImage, write_training_list
from objchange.datasets.pennfudan_annotations import read_annotations, split_heldout

SHARED = Path(__file__).resolve().parents[2] / "shared"


def kitti_frames(data: Path, every: int) -> list[Path]:
    """Every ``every``-th left frame of the KITTI odometry sequences, and the KITTI 2015 frame."""
    frames: list[Path] = []
    for seq in sorted((data / "kitti-odometry-stereo").glob("KITTI_sequence_*")):
        frames += sorted((seq / "image_l").glob("*.png"))[::every]
    frames += sorted((data / "kitti2015-stereo-pair" / "training" / "image_2").glob("*.png"))
    return frames


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the two lists")
    parser.add_argument("--shared", type=Path, default=SHARED, help="the shared folder")
    parser.add_argument("--no-kitti", action="store_true", help="Penn-Fudan boxes only")
    parser.add_argument("--kitti-every", type=int, default=1, help="KITTI frame stride")
    parser.add_argument("--yolo-confidence", type=float, default=0.5,
                        help="minimum YOLO class score of a KITTI box")
    args = parser.parse_args()
    data = args.shared / "data"
    train, heldout = split_heldout(read_annotations(data / "PennFudanPed"))
    items = [TrainingImage(a.image, a.xyxy) for a in train]
    if not args.no_kitti:
        from objchange.components.yolo.detector import YoloDetector

        yolo = YoloDetector(confidence=args.yolo_confidence)
        for frame in kitti_frames(data, args.kitti_every):
            items.append(TrainingImage(frame, yolo(frame).xyxy))
    write_training_list(args.out / "bing_train.json", items)
    write_training_list(args.out / "bing_heldout.json",
                        [TrainingImage(a.image, a.xyxy) for a in heldout])
    n_kitti = len(items) - len(train)
    print(f"{args.out / 'bing_train.json'}: {len(train)} Penn-Fudan + {n_kitti} KITTI images, "
          f"{sum(len(i.xyxy) for i in items)} boxes")
    print(f"{args.out / 'bing_heldout.json'}: {len(heldout)} Penn-Fudan images, "
          f"{sum(len(a.xyxy) for a in heldout)} boxes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
