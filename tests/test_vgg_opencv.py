"""objchange.components.vgg_opencv: VGG-16 through OpenCV DNN (the LCF "opencv" engine) against
PyTorch on real photographs, its numpy pre- and post-processing against PyTorch's, and runs from
the cached graph without importing PyTorch or onnx."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from objchange.components.backbone import preprocess
from objchange.components.hardware import cpu_flags
from objchange.components.lcf import LCFExtractor, cpu_engine, l2_normalise_cells
from objchange.components.vgg_opencv import l2_normalise_numpy, load_stack, preprocess_numpy
from objchange.components.weights_cache import cache_folder
from objchange.core.prepare import prepare_image
from objchange.io.weights import resolve

pytestmark = pytest.mark.slow

PHOTOS = ("data/PennFudanPed/PNGImages/FudanPed00001.png",
          "data/kitti-odometry-stereo/KITTI_sequence_1/image_l/000000.png")


@pytest.fixture
def cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _working(shared_dir: Path) -> list[np.ndarray]:
    return [prepare_image(shared_dir / p, long_side=384).working for p in PHOTOS]


def test_numpy_pre_and_post_processing_equal_torch(shared_dir: Path) -> None:
    image = _working(shared_dir)[0][None]
    for name in ("caffe", "torch"):
        np.testing.assert_allclose(preprocess_numpy(image, name),
                                   preprocess(image, name).numpy(), rtol=0, atol=1e-5)
    maps = np.random.default_rng(0).normal(size=(2, 16, 3, 4)).astype(np.float32)
    maps[0, :, 1, 2] = 0  # a zero cell stays zero
    got = l2_normalise_numpy(maps)
    np.testing.assert_allclose(got, l2_normalise_cells(torch.from_numpy(maps)).numpy(),
                               atol=1e-6)
    assert not got[0, :, 1, 2].any()
    with pytest.raises(ValueError, match=r"preprocessing: expected 'caffe' or 'torch'"):
        preprocess_numpy(image, "lite")


@pytest.mark.parametrize("layer", ["pool5", "conv5_3"])
def test_opencv_maps_match_torch_fp32_on_photographs(layer: str, cache_home: Path,
                                                     shared_dir: Path) -> None:
    images = _working(shared_dir)
    fast = LCFExtractor(device="cpu", precision="fp32", layer=layer, engine="opencv")
    exact = LCFExtractor(device="cpu", precision="fp32", layer=layer, engine="torch")
    assert (fast.engine, exact.engine) == ("opencv", "packed")
    for got, want in zip(fast.feature_maps(images), exact.feature_maps(images), strict=True):
        assert got.data.shape == want.data.shape and got.stride == want.stride
        cosines = (got.data * want.data).sum(axis=0)
        assert cosines.min() >= 0.999, cosines.min()
        assert np.abs(got.data - want.data).max() < 1e-3
    assert fast.preprocessing == "caffe"


def test_a_warm_run_imports_neither_torch_nor_onnx(cache_home: Path, shared_dir: Path) -> None:
    image = shared_dir / PHOTOS[0]
    warm = LCFExtractor(device="cpu", precision="fp32", engine="opencv")
    assert warm.preprocessing == "caffe"  # loading it fills the cache
    (want,) = warm.feature_maps([prepare_image(image, long_side=256).working])
    code = ("import json, sys\n"
            "from objchange.components.lcf import LCFExtractor\n"
            "from objchange.core.prepare import prepare_image\n"
            f"im = prepare_image({str(image)!r}, long_side=256).working\n"
            "ex = LCFExtractor(device='cpu', precision='fp32', engine='opencv')\n"
            "m = ex.feature_maps([im])[0]\n"
            "print(json.dumps([m.data.tolist(), 'torch' in sys.modules, 'onnx' in sys.modules]))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    got, torch_imported, onnx_imported = json.loads(done.stdout)
    assert (torch_imported, onnx_imported) == (False, False)
    np.testing.assert_array_equal(np.array(got, np.float32), want.data)


def test_a_broken_cached_graph_is_rebuilt(cache_home: Path) -> None:
    stack, preprocessing = load_stack(resolve("vgg16").path, "pool5")
    (path,) = cache_folder().glob("vgg16-*-pool5-caffe.onnx")
    path.write_bytes(b"not an onnx file")
    again, preprocessing_again = load_stack(resolve("vgg16").path, "pool5")
    x = np.zeros((1, 3, 64, 96), np.float32)
    assert again(x).shape == stack(x).shape == (1, 512, 2, 3)
    assert preprocessing_again == preprocessing == "caffe"
    assert path.stat().st_size > 50_000_000


def test_auto_engine_follows_the_cpu() -> None:
    """Oracle: the CPU's own flags (``/proc/cpuinfo``)."""
    flags = cpu_flags()
    no_amx = flags is not None and "amx_tile" not in flags
    assert cpu_engine("vgg16", "cpu", "fp32") == ("opencv" if no_amx else "packed")
    assert cpu_engine("vgg16", "cpu", "bf16") == "packed"
    assert cpu_engine("vgg16", "cuda", "fp32") == "eager"
    assert cpu_engine("efficientnet-lite0", "cpu", "fp32") == "eager"
    assert LCFExtractor(device="cpu", precision="fp32").engine == cpu_engine("vgg16", "cpu",
                                                                              "fp32")


def test_engine_errors() -> None:
    with pytest.raises(ValueError, match=r"engine: 'opencv' runs VGG-16 in fp32 on the CPU"):
        LCFExtractor(backbone="efficientnet-lite0", device="cpu", engine="opencv")
    with pytest.raises(ValueError, match=r"engine: expected 'auto', 'torch' or 'opencv'"):
        LCFExtractor(device="cpu", engine="onnx")  # type: ignore[arg-type]
