"""objchange.components.yolo.darknet: our PyTorch darknet port against OpenCV DNN (the reference).

Real network (the packaged YOLOv3-tiny) on real photographs, and small networks written here with
seeded random weights for the layer types YOLOv3-tiny lacks (v2's reorg and region, v4-tiny's
route groups, shortcut, mish / swish / logistic, grouped convolutions, SPP max pools, scale_x_y).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from cpu import needs_cpu_bf16
from objchange.components.yolo.darknet import (
    DarknetNet,
    DarknetRunner,
    load_darknet,
    read_weights_file,
    reorg,
)
from objchange.components.yolo.detector import YoloDetector, with_output_threshold
from objchange.core.image import read_image
from objchange.io.weights import resolve

Layer = tuple[str, Any]


def conv(filters: int, *, size: int = 3, stride: int = 1, bn: bool = True,
         activation: str = "leaky", groups: int = 1) -> Layer:
    return ("convolutional", {"filters": filters, "size": size, "stride": stride, "bn": bn,
                              "activation": activation, "groups": groups})


# A YOLOv2-like network: reorg of an earlier layer routed next to the last one, region output.
V2: list[Layer] = [
    conv(8), ("maxpool", "size=2\nstride=2"), conv(16), ("maxpool", "size=2\nstride=2"),
    conv(32), ("maxpool", "size=2\nstride=2"), conv(64), ("route", "layers=-3"),
    conv(16, size=1), ("reorg", "stride=2"), ("route", "layers=-1,-4"),
    conv(2 * (5 + 3), size=1, bn=False, activation="linear"),
    ("region", "anchors=1.1,1.5, 3.2,2.1\nclasses=3\nnum=2\nsoftmax=1\ncoords=4\nthresh=0.01"),
]
ANCHORS = "anchors=10,14, 23,27, 37,58, 81,82, 135,169, 344,319\nclasses=2\nnum=6\nthresh=0.01"
# A YOLOv4-tiny-like network: route groups, SPP pooling, shortcut, two yolo heads.
V4: list[Layer] = [
    conv(16, stride=2), conv(32, stride=2, activation="mish"), conv(32),
    ("route", "layers=-1\ngroups=2\ngroup_id=1"), conv(16),
    conv(16, activation="swish", groups=2), ("route", "layers=-1,-2"), conv(32, size=1),
    ("route", "layers=-6,-1"), ("maxpool", "size=2\nstride=2"), ("maxpool", "size=5\nstride=1"),
    ("route", "layers=-1,-2"), conv(64, size=1), conv(64, activation="logistic"),
    ("shortcut", "from=-2\nactivation=linear"), conv(21, size=1, bn=False, activation="linear"),
    ("yolo", "mask=3,4,5\nscale_x_y=1.05\n" + ANCHORS), ("route", "layers=-4"),
    conv(32, size=1), ("upsample", "stride=2"), ("route", "layers=-1,8"),
    conv(21, size=1, bn=False, activation="linear"), ("yolo", "mask=0,1,2\n" + ANCHORS),
]


def _route_channels(options: str, index: int, channels: list[int]) -> int:
    first = options.split("\n")[0].split("=", 1)[1]
    idx = [int(v) + index if int(v) < 0 else int(v) for v in first.split(",")]
    groups = 2 if "groups=2" in options else 1
    return sum(channels[j] for j in idx) // groups


def write_network(layers: list[Layer], folder: Path, rng: np.random.Generator, *,
                  size: tuple[int, int] = (96, 64)) -> tuple[Path, Path]:
    """A cfg and a matching darknet weights file (version 0.2.5, seeded random parameters)."""
    text = [f"[net]\nwidth={size[0]}\nheight={size[1]}\nchannels=3\n"]
    blobs = [np.array([0, 2, 5], np.int32).tobytes(), np.zeros(1, np.uint64).tobytes()]
    channels: list[int] = []
    prev = 3
    for kind, o in layers:
        if kind == "convolutional":
            text.append(f"[convolutional]\nbatch_normalize={int(o['bn'])}\nfilters={o['filters']}"
                        f"\nsize={o['size']}\nstride={o['stride']}\npad=1\ngroups={o['groups']}"
                        f"\nactivation={o['activation']}\n")
            n, k, cin = o["filters"], o["size"], prev // o["groups"]
            parts = [rng.normal(0, 0.1, n)]
            if o["bn"]:
                parts += [rng.uniform(0.5, 1.5, n), rng.normal(0, 0.1, n),
                          rng.uniform(0.5, 1.5, n)]
            parts.append(rng.normal(0, 1 / np.sqrt(cin * k * k), n * cin * k * k))
            blobs.append(np.concatenate(parts).astype(np.float32).tobytes())
            prev = n
        else:
            text.append(f"[{kind}]\n{o}\n")
            if kind == "route":
                prev = _route_channels(o, len(channels), channels)
            elif kind == "reorg":
                prev *= 4
        channels.append(prev)
    cfg, weights = folder / "net.cfg", folder / "net.weights"
    cfg.write_text("\n".join(text), encoding="utf-8")
    weights.write_bytes(b"".join(blobs))
    return cfg, weights


def opencv_rows(cfg: Path, weights: Path, image: NDArray[np.uint8],
                size: tuple[int, int]) -> list[NDArray[np.float32]]:
    net = cv2.dnn.readNetFromDarknet(str(cfg), str(weights))
    net.setInput(cv2.dnn.blobFromImage(image, 1 / 255.0, size, swapRB=False, crop=False))
    return [np.asarray(o) for o in net.forward(list(net.getUnconnectedOutLayersNames()))]


@pytest.mark.parametrize("name", ["v2", "v4"])
def test_layer_types_match_opencv(name: str, tmp_path: Path, rng: np.random.Generator) -> None:
    cfg, weights = write_network(V2 if name == "v2" else V4, tmp_path, rng)
    image = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    reference = opencv_rows(cfg, weights, image, (96, 64))
    mine = DarknetRunner(load_darknet(cfg, weights), device="cpu", precision="fp32")(image[None])
    assert [m.shape[1:] for m in mine] == [r.shape for r in reference]
    for r, m in zip(reference, mine, strict=True):
        np.testing.assert_allclose(m[0], r, atol=2e-5)
    if name == "v2":  # OpenCV's in-layer NMS of region layers zeroed some class scores
        assert 0 < np.count_nonzero(reference[0][:, 5:] == 0) < reference[0][:, 5:].size


def test_reorg_by_hand() -> None:
    import torch

    x = torch.arange(16.0).reshape(1, 4, 2, 2)
    # Darknet's order: the buffer read as (1, 1, 4, 4), 2 x 2 blocks to channels offset-major,
    # read back as (1, 16, 1, 1).
    out = reorg(x, 2).flatten().tolist()
    block = np.arange(16.0).reshape(4, 4)
    expected = [block[dy::2, dx::2].flatten() for dy in (0, 1) for dx in (0, 1)]
    assert out == np.concatenate(expected).tolist()


@pytest.fixture(scope="module")
def packaged(real_models: None) -> tuple[Path, Path]:
    return resolve("yolo", "cfg").path, resolve("yolo", "weights").path


@pytest.fixture(scope="module")
def photos(shared_dir: Path) -> list[NDArray[np.uint8]]:
    return [read_image(shared_dir / p) for p in (
        "data/PennFudanPed/PNGImages/FudanPed00001.png",
        "data/kitti-odometry-stereo/KITTI_sequence_1/image_l/000000.png",
        "data/kitti2015-stereo-pair/training/image_2/000046_10.png")]


def test_yolov3_tiny_rows_match_opencv(photos: list[NDArray[np.uint8]],
                                       packaged: tuple[Path, Path], tmp_path: Path) -> None:
    cfg, weights = packaged
    low = tmp_path / "low.cfg"  # thresh 0: every class score stays in the comparison
    low.write_text(with_output_threshold(cfg.read_text(), 0.0), encoding="utf-8")
    runner = DarknetRunner(load_darknet(low, weights), device="cpu", precision="fp32")
    for image in photos[:2]:
        size = YoloDetector(backend="opencv").network_input_size(image.shape[1], image.shape[0])
        reference = opencv_rows(low, weights, image, size)
        mine = runner(cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)[None])
        for r, m in zip(reference, mine, strict=True):
            np.testing.assert_allclose(m[0], r, atol=1e-4)

@pytest.mark.models

def test_boxes_equal_opencv_after_nms(photos: list[NDArray[np.uint8]]) -> None:
    cv, torch_fp32 = YoloDetector(backend="opencv"), YoloDetector(backend="torch",
                                                                  device="cpu", precision="fp32")
    assert torch_fp32.precision == "fp32"
    found = 0
    for image, mine in zip(photos, torch_fp32.detect_many(photos), strict=True):
        theirs = cv(image)
        assert mine.label_names() == theirs.label_names()
        np.testing.assert_allclose(mine.xyxy, theirs.xyxy, atol=0.05)
        np.testing.assert_allclose(mine.scores, theirs.scores, atol=1e-4)
        found += len(theirs)
    assert found >= 3  # people and cars: the comparison is not of empty sets

@pytest.mark.models

def test_batches_equal_single_images(photos: list[NDArray[np.uint8]]) -> None:
    det = YoloDetector(backend="torch", device="cpu", batch_size=2)
    kitti = photos[1]
    batch = det.detect_many([kitti, kitti[:, ::-1].copy(), kitti])
    singles = [det(kitti), det(kitti[:, ::-1].copy())]
    for got, want in zip(batch, [singles[0], singles[1], singles[0]], strict=True):
        np.testing.assert_allclose(got.xyxy, want.xyxy, atol=1e-3)


@needs_cpu_bf16
def test_bf16_boxes_are_close(photos: list[NDArray[np.uint8]]) -> None:
    from objchange.core.boxes import iou_matrix

    fp32 = YoloDetector(backend="torch", device="cpu")(photos[0])
    bf16 = YoloDetector(backend="torch", device="cpu", precision="bf16")(photos[0])
    assert bf16.label_names() == fp32.label_names()
    assert np.diag(iou_matrix(fp32.xyxy, bf16.xyxy)).min() > 0.98


def test_bad_files_are_named(packaged: tuple[Path, Path], tmp_path: Path) -> None:
    cfg, weights = packaged
    short = tmp_path / "short.weights"
    short.write_bytes(weights.read_bytes()[:100_000])
    with pytest.raises(ValueError, match="weights file ends before this layer"):
        load_darknet(cfg, short)
    longer = tmp_path / "long.weights"
    longer.write_bytes(weights.read_bytes() + b"\0" * 8)
    with pytest.raises(ValueError, match="not this cfg's weights file"):
        load_darknet(cfg, longer)
    with pytest.raises(ValueError, match=r"unsupported section \[sam\]"):
        DarknetNet("[net]\n[sam]\nfrom=-1\n", read_weights_file(weights))
    with pytest.raises(ValueError, match=r"activation: expected one of .* got 'elu'"):
        DarknetNet("[net]\n[convolutional]\nfilters=1\nsize=1\nactivation=elu\n",
                   np.zeros(4, np.float32))
    tiny = tmp_path / "tiny.weights"
    tiny.write_bytes(b"\0" * 8)
    with pytest.raises(ValueError, match="too short"):
        read_weights_file(tiny)
    with pytest.raises(ValueError, match="backend: expected one of"):
        YoloDetector(backend="darknet")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fp16 runs on CUDA only"):
        YoloDetector(backend="torch", device="cpu", precision="fp16")
