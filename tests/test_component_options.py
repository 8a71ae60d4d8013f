"""Each component's options class checks its values (errors name the library parameter), the
ComponentConfig composed of them keeps the flat parameter names, defaults and store keys, and the
CLI's model options are generated from them (errors name the flag). No model runs here."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from faults import one_error_line
from objchange.cli import build_parser, main
from objchange.cli.options import component_config, model_flags
from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache, component_fingerprint
from objchange.components.config import ComponentConfig
from objchange.core.errors import InputError
from objchange.detector import ChangeDetector
from objchange.io.store import fingerprint

#: The flat fields and defaults of the ComponentConfig before the options classes (the oracle).
OLD_DEFAULTS: dict[str, Any] = {
    "long_side": 1024, "backbone": "vgg16", "layer": None, "lcf_weights": None,
    "device": "auto", "precision": "auto", "yolo_cfg": None, "yolo_weights": None,
    "yolo_onnx": None, "yolo_names": None, "yolo_confidence": 0.25, "yolo_nms": 0.45,
    "yolo_backend": "auto", "yolo_precision": "auto", "bing_model": None, "bing_color": "maxbgr",
    "bing_top": 2500, "keypoint_step": 8, "keypoint_patch": 16,
}

#: The model flags users had before the options were generated, by parameter.
OLD_FLAGS = {
    "backbone": "--backbone", "layer": "--layer", "lcf_weights": "--lcf-weights",
    "device": "--device", "precision": "--precision", "yolo_cfg": "--yolo-cfg",
    "yolo_weights": "--yolo-weights", "yolo_onnx": "--yolo-onnx", "yolo_names": "--yolo-names",
    "yolo_confidence": "--yolo-confidence", "yolo_backend": "--yolo-backend",
    "yolo_precision": "--yolo-precision", "bing_model": "--bing-model", "bing_color": "--color",
    "long_side": "--long-side",
}

#: Store keys (fingerprint digests at long side 1024) the code before the options classes gave
#: the components that need no CNN: stored entries must keep them.
OLD_DIGESTS = {
    "{}": {"bing": "68528792edbd6fe3f7a6ffbca30d24dc", "sift": "8ead91fbe4b9cd1eafd2677ffafeb2a6",
           "opponentsift": "8b2bb45c41d6c78c5f36f46efa6a53ee",
           "huesift": "9c8509871328379e8114a39770e74156",
           "thumbnail": "ec60c657b0a21693e3c9d05512c67150"},
    "bing": {"bing": "2150e15bfb3fa97fa799e7ef610eb02d"},
    "keypoints": {"sift": "2ff6a468cf5dc89d77330aa3e17a1abb",
                  "opponentsift": "1704f50ca0eaa84548aee889cf79ad91",
                  "huesift": "b1cd8da4b6ac0f51ecbbe58a3f15a6a7"},
}
CHANGED: dict[str, dict[str, Any]] = {
    "{}": {}, "bing": {"bing_top": 100, "bing_color": "all"},
    "keypoints": {"keypoint_step": 4, "keypoint_patch": 24}}


@pytest.mark.parametrize(("values", "message"), [
    ({"yolo_confidence": 1.5}, "yolo_confidence: expected a score in [0, 1], got 1.5"),
    ({"yolo_confidence": "0.3"}, "yolo_confidence: expected a score in [0, 1], got '0.3'"),
    ({"yolo_nms": -0.1}, "yolo_nms: expected an IoU in [0, 1], got -0.1"),
    ({"yolo_backend": "tensorrt"},
     "yolo_backend: expected one of ['auto', 'opencv', 'torch'], got 'tensorrt'"),
    ({"yolo_precision": "int8"},
     "yolo_precision: expected one of ['auto', 'fp32', 'bf16', 'fp16'], got 'int8'"),
    ({"yolo_cfg": 3}, "yolo_cfg: expected a file or folder path or None, got 3"),
    ({"bing_color": "rgb"}, "bing_color: expected one of ['maxbgr', 'hsv', 'i', 'all'], got 'rgb'"),
    ({"bing_top": 0}, "bing_top: expected a positive integer, got 0"),
    ({"bing_top": 2.5}, "bing_top: expected a positive integer, got 2.5"),
    ({"keypoint_step": 0}, "keypoint_step: expected a finite number > 0, got 0"),
    ({"keypoint_patch": float("nan")}, "keypoint_patch: expected a finite number > 0, got nan"),
    ({"backbone": "resnet50"},
     "backbone: expected one of ['vgg16', 'efficientnet-lite0'], got 'resnet50'"),
    ({"layer": "stage7"}, "layer: expected one of ['conv5_3', 'pool5'], got 'stage7'"),
    ({"precision": "fp16"}, "precision: expected one of ['auto', 'fp32', 'bf16'], got 'fp16'"),
    ({"long_side": 1000}, "long_side: expected a multiple of 32 from 32 to 4096, got 1000"),
    ({"long_side": 4128}, "long_side: expected a multiple of 32 from 32 to 4096, got 4128"),
    ({"device": "tpu"}, "device: expected one of ['auto', 'cpu', 'cuda'], got 'tpu'"),
])
def test_a_bad_option_is_an_input_error_naming_its_parameter(values: dict[str, Any],
                                                             message: str) -> None:
    with pytest.raises(InputError) as caught:
        ComponentConfig.from_flat(**values)
    assert str(caught.value) == message
    assert caught.value.parameter == next(iter(values))
    assert isinstance(caught.value, ValueError)


def test_an_unknown_flat_name_is_refused() -> None:
    with pytest.raises(InputError, match=r"^yolo_thresh: not a component option; expected one "
                                         r"of \['backbone', 'bing_color'"):
        ComponentConfig.from_flat(yolo_thresh=0.3)


def test_flat_names_and_defaults_are_the_old_ones() -> None:
    assert ComponentConfig().flat() == OLD_DEFAULTS
    assert {k: type(v) for k, v in ComponentConfig().flat().items()} == {
        k: type(v) for k, v in OLD_DEFAULTS.items()}
    changed = {"long_side": 512, "layer": "conv5_3", "yolo_nms": 0.3, "bing_top": 100,
               "bing_color": "hsv", "keypoint_step": 4, "device": "cpu"}
    config = ComponentConfig.from_flat(**changed)
    assert config.flat() == {**OLD_DEFAULTS, **changed}
    assert ComponentConfig.from_flat(**config.flat()) == config
    assert (config.yolo.nms, config.bing.top, config.keypoints.step, config.lcf.layer) == (
        0.3, 100, 4, "conv5_3")


@pytest.mark.models
@pytest.mark.parametrize("case", sorted(OLD_DIGESTS))
def test_stored_entries_keep_their_keys(case: str) -> None:
    components = ComponentSet(ComponentConfig.from_flat(**CHANGED[case]))
    for name, digest in OLD_DIGESTS[case].items():
        assert component_fingerprint(components[name], long_side=1024) == digest, name


def test_drive_frames_done_before_stay_done() -> None:
    """A drive's frames record their models' settings (objchange.drive.batch.drive_settings);
    the old code's digests of the flat configuration, so frames done before are not redone."""
    changed = ComponentConfig.from_flat(long_side=512, yolo_weights=Path("/x/w"), bing_top=10)
    assert [fingerprint({"config": c.flat()}) for c in (ComponentConfig(), changed)] == [
        "5a9cc67e3cfa7f9deede868d5213d361", "b3214d9c527622091c2022bd5c2eca31"]


def test_every_component_option_is_a_flag_with_its_default() -> None:
    flags = model_flags()
    assert set(flags) == set(OLD_DEFAULTS)
    assert {p: flags[p] for p in OLD_FLAGS} == OLD_FLAGS
    args = build_parser().parse_args(["detect", "a.png", "b.png"])
    assert component_config(args) == ComponentConfig()
    args = build_parser().parse_args(
        ["detect", "a.png", "b.png", "--yolo-nms", "0.3", "--bing-top", "100", "--color", "hsv",
         "--keypoint-step", "4", "--keypoint-patch", "24.5", "--long-side", "512"])
    assert component_config(args) == ComponentConfig.from_flat(
        yolo_nms=0.3, bing_top=100, bing_color="hsv", keypoint_step=4, keypoint_patch=24.5,
        long_side=512)
    # A whole number given as a flag is held as the default is (an int step, a float score): the
    # same store key, the same recorded drive settings as before.
    args = build_parser().parse_args(["detect", "a.png", "b.png", "--keypoint-step", "8",
                                      "--yolo-confidence", "1"])
    config = component_config(args)
    sift = ComponentSet(config)["sift"]
    assert component_fingerprint(sift, long_side=1024) == OLD_DIGESTS["{}"]["sift"]
    assert type(config.keypoints.step) is int and type(config.yolo.confidence) is float


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("--bing-top", "0", "--bing-top: expected a positive integer, got 0"),
    ("--keypoint-step", "-4", "--keypoint-step: expected a finite number > 0, got -4"),
    ("--yolo-nms", "1.5", "--yolo-nms: expected an IoU in [0, 1], got 1.5"),
    ("--layer", "conv9", "--layer: expected one of ['conv5_3', 'pool5'], got 'conv9'"),
])
def test_a_bad_option_on_the_command_line_names_its_flag(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], rng: np.random.Generator,
        flag: str, value: str, message: str) -> None:
    images = []
    for name in ("a.png", "b.png"):
        images.append(str(tmp_path / name))
        cv2.imwrite(images[-1], rng.integers(0, 256, (64, 64, 3), dtype=np.uint8))
    out = tmp_path / "out"
    assert main(["detect", *images, "--method", "sift", "--out", str(out), flag, value]) == 2
    assert one_error_line(capsys) == f"objchange detect: error: {message}"
    assert not out.exists()


def test_the_working_size_has_one_holder() -> None:
    detector = ChangeDetector("sift", config=ComponentConfig(long_side=512))
    assert detector.cache.long_side == 512 and detector.cache.components is detector.components
    other = detector.for_method("pointwise")
    assert other.cache is detector.cache and other.config.long_side == 512
    with pytest.raises(TypeError, match="cache"):
        ChangeDetector("sift", config=ComponentConfig(), cache=detector.cache)
    with pytest.raises(TypeError, match="components: expected the cache's"):
        ChangeDetector("sift", components=ComponentSet(), cache=detector.cache)
    assert ChangeDetector("sift", components=detector.components,
                          cache=detector.cache).cache is detector.cache
    cache = ComponentCache(ComponentSet(ComponentConfig(long_side=256)))
    assert ChangeDetector("sift", cache=cache).config.long_side == 256
