"""objchange.components.weights_cache: VGG-16 weights from the user cache equal the source's, the
extractor built from them gives bit-identical maps, and a broken cache file costs only time."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from objchange.components.backbone import VGG16Features, read_vgg16_onnx
from objchange.components.lcf import LCFExtractor, l2_normalise_cells, striped
from objchange.components.packed import pack_sequential
from objchange.components.weights_cache import (
    VGG16_VALUES,
    cache_folder,
    cached_vgg16_weights,
    flatten,
)
from objchange.core.image import read_image
from objchange.core.resize import resize_rgb
from objchange.io.weights import resolve

pytestmark = pytest.mark.slow


@pytest.fixture
def cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _same(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> bool:
    return len(a) == len(b) and all(
        x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_first_read_fills_the_cache_and_later_reads_equal_the_source(cache_home: Path) -> None:
    source = resolve("vgg16").path
    want = read_vgg16_onnx(source)
    first = cached_vgg16_weights(source)
    files = list(cache_folder().glob("vgg16-*-caffe.npy"))
    assert cache_folder().is_relative_to(cache_home) and len(files) == 1
    assert np.load(files[0], mmap_mode="r").shape == (VGG16_VALUES,)
    second = cached_vgg16_weights(source)
    assert second.kernels[0].base is not None  # a view of the cached file's one array
    for got in (first, second):
        assert got.preprocessing == "caffe" and got.source == str(source)
        assert _same(got.kernels, want.kernels) and _same(got.biases, want.biases)


def test_a_broken_cache_file_is_replaced_by_the_source(cache_home: Path) -> None:
    source = resolve("vgg16").path
    cached_vgg16_weights(source)
    (path,) = cache_folder().glob("vgg16-*.npy")
    np.save(path, np.zeros(10, np.float32))  # the wrong size
    got = cached_vgg16_weights(source)
    want = read_vgg16_onnx(source)
    assert _same(got.kernels, want.kernels)
    assert np.array_equal(np.load(path), flatten(want))


def test_reading_from_the_cache_imports_no_onnx(cache_home: Path) -> None:
    source = resolve("vgg16").path
    cached_vgg16_weights(source)
    code = ("import sys\nfrom objchange.components.weights_cache import cached_vgg16_weights\n"
            f"cached_vgg16_weights({str(source)!r})\nprint('onnx' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "False"


def test_extractor_maps_are_bit_identical_to_the_source_weights(cache_home: Path,
                                                                shared_dir: Path) -> None:
    """Oracle: the pre-cache route (a randomly initialised module given the ONNX file's weights,
    channels-last, packed) on a real photograph."""
    image = resize_rgb(read_image(shared_dir / "data/PennFudanPed/PNGImages/FudanPed00001.png"),
                       (256, 192))
    weights = read_vgg16_onnx(resolve("vgg16").path)
    old = VGG16Features(weights.preprocessing)
    old.load_state_dict(weights.torchvision_state_dict(), strict=True)
    old.eval().to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    stack = striped(pack_sequential(old.features[:31], dtype=torch.float32))
    from objchange.components.backbone import preprocess

    x = preprocess(image[None], "caffe").contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        want = l2_normalise_cells(stack(x)).numpy()[0]
    for _ in range(2):  # filling the cache, then from it
        (got,) = LCFExtractor(device="cpu", precision="fp32", engine="torch").feature_maps([image])
        assert np.array_equal(got.data, want)
