"""objchange.components.lcf: working size, strides, L2 norms, real-scene behaviour, precision."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from objchange.components.base import ComponentSet
from objchange.components.cache import component_fingerprint
from objchange.components.config import ComponentConfig
from objchange.components.hardware import resolve_device, resolve_precision
from objchange.components.lcf import LCFExtractor
from objchange.core.integral import FeatureMap
from objchange.core.prepare import prepare_image
from objchange.core.resize import resize_rgb

pytestmark = pytest.mark.slow

KITTI = "data/kitti-odometry-stereo"


def maps(ex: LCFExtractor, images: list[Path], *, long_side: int = 1024) -> list[FeatureMap]:
    """The maps of image files at their working size."""
    return ex.feature_maps([prepare_image(p, long_side=long_side).working for p in images])


@pytest.fixture(scope="module")
def vgg() -> LCFExtractor:
    return LCFExtractor(backbone="vgg16", device="cpu")


@pytest.fixture(scope="module")
def vgg_fp32() -> LCFExtractor:
    return LCFExtractor(backbone="vgg16", device="cpu", precision="fp32")


@pytest.fixture(scope="module")
def kitti_maps(vgg: LCFExtractor, shared_dir: Path) -> list[NDArray[np.float32]]:
    """pool5 LCFs of sequence 1 left, sequence 1 right (same instant), sequence 2 left."""
    paths = [shared_dir / KITTI / "KITTI_sequence_1/image_l/000000.png",
             shared_dir / KITTI / "KITTI_sequence_1/image_r/000000.png",
             shared_dir / KITTI / "KITTI_sequence_2/image_l/000000.png"]
    return [m.data for m in maps(vgg, paths)]


def _cell_cosines(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    """(h, w) cosine between the unit cell vectors of two (C, h, w) maps."""
    out: NDArray[np.float32] = (a * b).sum(axis=0)
    return out


def _norms(fmap: FeatureMap) -> NDArray[np.float32]:
    out: NDArray[np.float32] = np.linalg.norm(fmap.data, axis=0)
    return out


def test_1024x768_gives_pool5_512x24x32_stride_32(vgg: LCFExtractor, shared_dir: Path) -> None:
    from objchange.core.image import read_image

    img = read_image(shared_dir / "data/PennFudanPed/PNGImages/FudanPed00001.png")
    img = resize_rgb(img, (1024, 768))
    (res,) = vgg.feature_maps([img])
    assert isinstance(res, FeatureMap)
    assert res.data.shape == (512, 24, 32)
    assert res.data.dtype == np.float32
    assert res.stride == 32.0
    norms = _norms(res)
    assert np.all((np.abs(norms - 1) < 1e-5) | (norms == 0))
    assert (norms > 0).mean() > 0.9


def test_any_size_goes_through_the_working_size(kitti_maps: list[NDArray[np.float32]],
                                                vgg: LCFExtractor, shared_dir: Path) -> None:
    image = prepare_image(shared_dir / KITTI / "KITTI_sequence_1/image_l/000000.png")
    assert image.image_size == (1226, 370)
    assert image.working_size == (1024, 320)
    assert vgg.feature_maps([image.working])[0].data.shape == (512, 10, 32)
    assert kitti_maps[0].shape == (512, 10, 32)


def test_stereo_views_are_closer_cell_for_cell_than_other_scenes(
    kitti_maps: list[NDArray[np.float32]],
) -> None:
    left, right, other = kitti_maps
    same = _cell_cosines(left, right)
    different = _cell_cosines(left, other)
    assert same.mean() > different.mean() + 0.3, (same.mean(), different.mean())
    assert (same > different).mean() > 0.9


def test_conv5_3_has_stride_16(shared_dir: Path) -> None:
    ex = LCFExtractor(layer="conv5_3", device="cpu")
    (res,) = maps(ex, [shared_dir / KITTI / "KITTI_sequence_2/image_l/000000.png"])
    assert ex.stride == 16.0
    assert res.stride == 16.0
    assert res.data.shape == (512, 20, 64)


def test_the_fine_component_is_conv5_3_from_the_same_pass(shared_dir: Path) -> None:
    """``lcf_fine`` is the configured backbone's stride-16 map, conv5_3; pool5 is its 2 x 2
    max-pool, so one pass gives both components the values of their own passes."""
    components = ComponentSet(ComponentConfig(device="cpu"))
    image = prepare_image(shared_dir / KITTI / "KITTI_sequence_2/image_l/000000.png")
    coarse, fine = components["lcf"].compute(image), components["lcf_fine"].compute(image)
    assert components["lcf_fine"]._finer is None  # it took the map the pass for lcf made
    alone = {layer: LCFExtractor(layer=layer, device="cpu").feature_maps([image.working])[0]
             for layer in ("pool5", "conv5_3")}
    np.testing.assert_array_equal(coarse.data, alone["pool5"].data)
    np.testing.assert_array_equal(fine.data, alone["conv5_3"].data)
    assert (coarse.stride, fine.stride) == (32.0, 16.0)
    assert fine.grid_shape == (2 * coarse.grid_shape[0], 2 * coarse.grid_shape[1])
    assert component_fingerprint(components["lcf_fine"], long_side=1024) != (
        component_fingerprint(components["lcf"], long_side=1024))
    # the other way round, and one map for both where both read one layer
    again = ComponentSet(ComponentConfig(device="cpu"))
    np.testing.assert_array_equal(again["lcf_fine"].compute(image).data, fine.data)
    np.testing.assert_array_equal(again["lcf"].compute(image).data, coarse.data)
    assert again["lcf"]._finer is None
    same = ComponentSet(ComponentConfig.from_flat(device="cpu", layer="conv5_3"))
    assert same["lcf"].shared_pass() is None and same["lcf"].same_map()
    np.testing.assert_array_equal(same["lcf"].compute(image).data, fine.data)
    assert same["lcf_fine"].compute(image) is not None and same["lcf_fine"]._extractor is None


def test_bf16_matches_fp32(vgg: LCFExtractor, vgg_fp32: LCFExtractor,
                           kitti_maps: list[NDArray[np.float32]], shared_dir: Path) -> None:
    assert vgg_fp32.precision == "fp32"
    (exact,) = maps(vgg_fp32, [shared_dir / KITTI / "KITTI_sequence_1/image_l/000000.png"])
    approx = kitti_maps[0]
    whole = float((exact.data * approx).sum()
                  / np.linalg.norm(exact.data) / np.linalg.norm(approx))
    assert whole > 0.999
    assert _cell_cosines(exact.data, approx).min() > 0.99


def test_batches_equal_single_images(shared_dir: Path) -> None:
    small = LCFExtractor(device="cpu", precision="fp32", batch_size=2)
    paths = [shared_dir / KITTI / "KITTI_sequence_1/image_l/000010.png",
             shared_dir / "data/PennFudanPed/PNGImages/FudanPed00001.png",
             shared_dir / KITTI / "KITTI_sequence_1/image_r/000010.png"]
    together = maps(small, paths, long_side=512)
    assert [r.grid_shape for r in together] == [(5, 16), (15, 16), (5, 16)]
    for path, res in zip(paths, together, strict=True):
        (alone,) = maps(small, [path], long_side=512)
        np.testing.assert_allclose(res.data, alone.data, atol=2e-5)


def test_lite0_behind_the_same_interface(shared_dir: Path) -> None:
    ex = LCFExtractor(backbone="efficientnet-lite0", device="cpu")
    left, right, other = maps(ex, [
        shared_dir / KITTI / "KITTI_sequence_1/image_l/000000.png",
        shared_dir / KITTI / "KITTI_sequence_1/image_r/000000.png",
        shared_dir / KITTI / "KITTI_sequence_2/image_l/000000.png",
    ])
    assert left.data.shape == (320, 10, 32)
    assert left.stride == 32.0
    assert ex.preprocessing == "lite"
    same = _cell_cosines(left.data, right.data)
    different = _cell_cosines(left.data, other.data)
    assert (same > different).mean() > 0.9


def test_torchvision_weights_switch_to_torch_preprocessing(tmp_path: Path) -> None:
    import torch

    from objchange.components.backbone import read_vgg16_onnx
    from objchange.io.weights import resolve

    path = tmp_path / "vgg16-397923af.pth"
    torch.save(read_vgg16_onnx(resolve("vgg16").path).torchvision_state_dict(), path)
    ex = LCFExtractor(weights=path, device="cpu")
    assert ex.preprocessing == "torch"
    assert ex.weights.source == "option"


def test_option_errors() -> None:
    with pytest.raises(ValueError, match=r"backbone: expected one of \['vgg16', "):
        LCFExtractor(backbone="resnet50")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"layer: expected one of \['conv5_3', 'pool5'\]"):
        LCFExtractor(layer="fc7", device="cpu")
    with pytest.raises(ValueError, match=r"batch_size: expected a positive integer"):
        LCFExtractor(batch_size=0)
    with pytest.raises(ValueError, match=r"precision: expected one of"):
        resolve_precision("fp16", "cpu")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"device: expected one of"):
        resolve_device("tpu")  # type: ignore[arg-type]


def test_device_choice() -> None:
    import torch

    if torch.cuda.is_available():
        assert resolve_device("auto") == "cuda"
    else:
        assert resolve_device("auto") == "cpu"
        with pytest.raises(ValueError, match=r"device: 'cuda' requested"):
            resolve_device("cuda")
    assert resolve_precision("fp32", "cpu") == "fp32"
    # The CPU flags give torch's own answer (the oracle), without importing it.
    native = torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()
    assert resolve_precision("auto", "cpu") == ("bf16" if native else "fp32")


def test_fingerprints_need_no_model_and_describe_what_runs(shared_dir: Path) -> None:
    """A warm run only fingerprints the components: that must not import PyTorch or load a
    network (it took 3 s of a 14 s warm evaluate), and the fingerprint must not change once the
    networks have loaded and run."""
    code = (
        "import sys, json\n"
        "from objchange.components.base import ComponentSet\n"
        "from objchange.components.config import ComponentConfig\n"
        "from objchange.components.cache import component_fingerprint\n"
        "cs = ComponentSet(ComponentConfig())\n"
        "fps = {n: component_fingerprint(cs[n], long_side=1024) for n in ('lcf', 'yolo')}\n"
        "print(json.dumps({'torch': 'torch' in sys.modules, 'fps': fps}))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    seen = json.loads(done.stdout)
    assert seen["torch"] is False
    components = ComponentSet(ComponentConfig())
    image = prepare_image(shared_dir / KITTI / "KITTI_sequence_1/image_l/000000.png")
    for name in ("lcf", "yolo"):
        components[name].compute(image)
        assert component_fingerprint(components[name], long_side=1024) == seen["fps"][name]
