"""objchange.components.yolo.onnx_model: ultralytics-layout YOLO ONNX files (v8 / v11 and v5 output
layouts) through OpenCV DNN, on small networks exported here with torch.onnx.export whose boxes
are known: the bounding box of the bright pixels, its class the brightest channel."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from objchange.cli import main
from objchange.components.base import ComponentSet
from objchange.components.cache import component_fingerprint
from objchange.components.config import ComponentConfig
from objchange.components.yolo.detector import YoloDetector
from objchange.components.yolo.onnx_model import (
    ONNX_ENV,
    YoloOnnxDetector,
    decode_output,
    letterbox,
    letterbox_geometry,
    parse_names,
    yolo_detector,
)
from objchange.core.prepare import prepare_image

NAMES = ("red", "green", "blue")
METADATA = "{0: 'red', 1: 'green', 2: 'blue'}"  # as ultralytics writes it


class BrightBoxNet(torch.nn.Module):
    """Three boxes: (a) the bounding box of the input pixels brighter than 0.5 in some channel,
    with each channel's maximum inside it as the class scores; (b) (a) moved by 3 px with 0.8 of
    its scores (NMS drops it); (c) (a)'s box as class 1 with score 0.6 (another class: kept).
    v5 adds objectness 1, 0.9, 0.5."""

    def __init__(self, layout: str, size: tuple[int, int]) -> None:
        super().__init__()
        self.layout = layout
        # 4-D throughout: OpenCV's importer handles concatenations of 4-D tensors best
        self.register_buffer("xs", torch.arange(size[0], dtype=torch.float32).view(1, 1, 1, -1))
        self.register_buffer("ys", torch.arange(size[1], dtype=torch.float32).view(1, 1, -1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mask = torch.clamp((x.amax(1, keepdim=True) - 0.5) * 1000.0, 0.0, 1.0)  # (1, 1, H, W)
        cols, rows = mask.amax(2, keepdim=True), mask.amax(3, keepdim=True)
        w, h = float(self.xs.shape[3]), float(self.ys.shape[2])
        x1 = w - (cols * (w - self.xs)).amax(3, keepdim=True)  # (1, 1, 1, 1)
        x2 = (cols * (self.xs + 1.0)).amax(3, keepdim=True)
        y1 = h - (rows * (h - self.ys)).amax(2, keepdim=True)
        y2 = (rows * (self.ys + 1.0)).amax(2, keepdim=True)
        colour = (x * mask).amax(3, keepdim=True).amax(2, keepdim=True)  # (1, 3, 1, 1)
        box = torch.cat([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1], 1)  # (1, 4, 1, 1)
        moved = box + torch.tensor([3.0, 3.0, 0.0, 0.0]).view(1, 4, 1, 1)
        other = torch.tensor([0.0, 0.6, 0.0]).view(1, 3, 1, 1)
        if self.layout == "v8":
            table = torch.cat([torch.cat([box, colour], 1), torch.cat([moved, 0.8 * colour], 1),
                               torch.cat([box, other], 1)], 2)  # (1, 4 + K, 3, 1)
            return table.flatten(2)
        one = torch.ones(1, 1, 1, 1)
        table = torch.cat([torch.cat([box, one, colour], 1),
                           torch.cat([moved, 0.9 * one, colour], 1),
                           torch.cat([box, 0.5 * one, other], 1)], 2)  # (1, 5 + K, 3, 1)
        return table.flatten(2).transpose(1, 2)  # (1, 3, 5 + K)


def export(path: Path, layout: str, *, size: tuple[int, int] = (640, 640),
           metadata: str | None = METADATA) -> Path:
    """Exports BrightBoxNet for a (W, H) input as ultralytics names it (images -> output0)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notices
        torch.onnx.export(BrightBoxNet(layout, size), (torch.zeros(1, 3, size[1], size[0]),),
                          str(path), dynamo=False, opset_version=17, input_names=["images"],
                          output_names=["output0"])
    model = onnx.load(str(path))
    if metadata is not None:
        model.metadata_props.add(key="names", value=metadata)
    onnx.save(model, str(path))
    return path


def _image(size: tuple[int, int], box: tuple[int, int, int, int]) -> np.ndarray:
    img = np.zeros((size[1], size[0], 3), np.uint8)
    img[box[1]:box[3], box[0]:box[2], 0] = 255  # red
    return img


@pytest.mark.parametrize(("layout", "green"), [("v8", 0.6), ("v5", 0.5 * 0.6)])
def test_boxes_come_back_in_image_pixels_exactly(tmp_path: Path, layout: str,
                                                  green: float) -> None:
    detector = YoloOnnxDetector(export(tmp_path / "m.onnx", layout))
    assert (detector.class_names, detector.input_size, detector.layout) == (
        NAMES, (640, 640), layout)
    # 1280 x 960 -> 640 x 480 at scale 1/2, 80 px of gray above and below: the box's edges fall
    # on whole input pixels, so the decoded box is the painted one exactly.
    boxes = detector(_image((1280, 960), (200, 160, 300, 320)))
    assert boxes.label_names() == ["red", "green"]
    np.testing.assert_allclose(boxes.scores, [1.0, green], rtol=1e-6)
    np.testing.assert_allclose(boxes.xyxy, [[200, 160, 300, 320]] * 2, atol=1e-4)
    assert boxes.source_names == ["supervised", "supervised"]


def test_an_odd_sized_image_maps_back_within_a_pixel(tmp_path: Path) -> None:
    detector = YoloOnnxDetector(export(tmp_path / "m.onnx", "v8", size=(320, 256)))
    # 333 x 250 -> 320 x 240 (scale 0.961), 8 px above: the bright box's edges blur by a pixel
    boxes = detector(_image((333, 250), (111, 50, 222, 150)))
    assert boxes.label_names()[0] == "red"
    np.testing.assert_allclose(boxes.xyxy[0], [111, 50, 222, 150], atol=1.05)


def test_letterbox_geometry_hand_worked() -> None:
    g = letterbox_geometry((333, 250), (640, 640))  # scale 640 / 333; 250 * 1.922 = 480.48
    assert (g.resized, g.left, g.top) == ((640, 480), 0, 80)
    g = letterbox_geometry((300, 200), (640, 640))  # 426.67 -> 427 rows; 213 px: 106 above
    assert (g.resized, g.left, g.top) == ((640, 427), 0, 106)
    net_input = letterbox(np.full((200, 300, 3), 7, np.uint8), g)
    assert net_input.shape == (640, 640, 3)
    assert (net_input[106:533] == 7).all()
    assert (net_input[:106] == 114).all() and (net_input[533:] == 114).all()


def test_decode_unmaps_the_letterbox_hand_worked() -> None:
    g = letterbox_geometry((333, 250), (640, 640))  # x * 333 / 640; (y - 80) * 250 / 480
    # v5 rows: cx, cy, w, h, objectness, 3 class probabilities (input pixels)
    out = np.array([[[192, 224, 256, 96, 0.9, 0.1, 0.8, 0.1],       # 0.72 green
                     [600, 600, 100, 100, 0.9, 0.2, 0.2, 0.2],      # 0.18 < 0.25: dropped
                     [320, 560, 64, 48, 1.0, 0.0, 0.0, 0.5]]],      # 0.5 blue, clipped
                   np.float32)
    boxes = decode_output(out, geometry=g, class_names=NAMES, confidence=0.25, nms_iou=0.45)
    assert boxes.label_names() == ["green", "blue"]
    np.testing.assert_allclose(boxes.scores, [0.72, 0.5], rtol=1e-6)
    # green: x 64..320 -> 33.3..166.5; y 176..272 -> 50..100
    # blue: x 288..352 -> 149.85..183.15; y 536..584 -> 237.5..262.5, clipped to 250
    np.testing.assert_allclose(boxes.xyxy, [[33.3, 50, 166.5, 100],
                                            [149.85, 237.5, 183.15, 250]], atol=1e-4)


def test_names_from_metadata_file_or_error(tmp_path: Path) -> None:
    assert parse_names(METADATA) == NAMES
    assert parse_names("['a', 'b']") == ("a", "b")
    with pytest.raises(ValueError, match=r"expected a dict with keys 0 .. K-1"):
        parse_names("{1: 'a'}")
    bare = export(tmp_path / "bare.onnx", "v8", metadata=None)
    with pytest.raises(ValueError, match=r"^names: .*bare.onnx has no 'names' metadata"):
        YoloOnnxDetector(bare)
    names = tmp_path / "colours.names"
    names.write_text("rouge\nvert\nbleu\n")
    assert YoloOnnxDetector(bare, names=names).class_names == ("rouge", "vert", "bleu")
    names.write_text("rouge\nvert\n")
    with pytest.raises(ValueError, match=r"expected an output of shape \[1, 6, N\] .* for 2 "
                                         r"classes, got \[1, 7, 3\]"):
        YoloOnnxDetector(bare, names=names)
    with pytest.raises(FileNotFoundError, match=r"^onnx: no such ONNX file"):
        YoloOnnxDetector(tmp_path / "gone.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"^onnx: expected an ONNX file"):
        YoloOnnxDetector(tmp_path / "junk.onnx")


@pytest.mark.models
def test_option_beats_darknet_beats_env(tmp_path: Path) -> None:
    model = export(tmp_path / "m.onnx", "v5")
    assert isinstance(yolo_detector(onnx=model, environ={}), YoloOnnxDetector)
    assert isinstance(yolo_detector(environ={ONNX_ENV: str(model)}), YoloOnnxDetector)
    assert isinstance(yolo_detector(environ={}), YoloDetector)
    with pytest.raises(ValueError, match=r"^onnx: expected an ONNX file or a darknet "
                                         r"cfg/weights pair, not both"):
        yolo_detector(onnx=model, cfg="a.cfg", weights="a.weights", environ={})


@pytest.mark.models
def test_cli_and_analyzer_use_the_onnx_detector(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from PIL import Image

    model = export(tmp_path / "m.onnx", "v8")
    Image.fromarray(_image((1280, 960), (200, 160, 300, 320))).save(tmp_path / "q.png")
    assert main(["proposals", str(tmp_path / "q.png"), "--yolo-onnx", str(model), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [(b["label"], b["xyxy"]) for b in doc["boxes"]] == [
        ("red", [200.0, 160.0, 300.0, 320.0]), ("green", [200.0, 160.0, 300.0, 320.0])]
    monkeypatch.setenv(ONNX_ENV, str(model))
    component = ComponentSet(ComponentConfig())["yolo"]
    boxes = component.compute(prepare_image(tmp_path / "q.png"))  # working size 1024 x 768
    np.testing.assert_allclose(boxes.xyxy[0], [160, 128, 240, 256], atol=1e-3)
    monkeypatch.delenv(ONNX_ENV)
    darknet = ComponentSet(ComponentConfig())["yolo"]
    assert (component_fingerprint(component, long_side=1024)
            != component_fingerprint(darknet, long_side=1024))
