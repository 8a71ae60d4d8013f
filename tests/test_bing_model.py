"""BING model files: OpenCV's format read and written, checked, readable by OpenCV itself; the
packaged model; the size quantisation."""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from bing_opencv import opencv_bing
from objchange.components.bing.detect import load_bing
from objchange.components.bing.model import (
    COLOR_SPACES,
    BingModel,
    available_colors,
    index_of_size,
    load_model,
    model_files,
    model_stem,
    packaged_model_dir,
    save_model,
    size_of_index,
)
from objchange.core.image import read_image


def test_reads_the_reference_models(voc_dir: Path) -> None:
    assert available_colors(voc_dir) == COLOR_SPACES
    m = load_model(voc_dir, "maxbgr")
    assert m.filter.shape == (8, 8) and m.filter.dtype == np.float32
    assert m.size_indices.dtype == np.int32 and m.size_indices.shape == (28,)
    assert m.size_indices[:4].tolist() == [0, 1, 2, 6]
    assert m.calibration.shape == (28, 2) and m.calibration.dtype == np.float32
    # The first value of the file, as printed in it.
    assert m.filter[0, 0] == np.float32(-4.79244976e-04)


def test_save_load_round_trip_is_exact_and_reproducible(voc_dir: Path, tmp_path: Path) -> None:
    for color in COLOR_SPACES:
        m = load_model(voc_dir, color)
        files = save_model(m, tmp_path / "a")
        save_model(m, tmp_path / "b")
        back = load_model(tmp_path / "a", color)
        np.testing.assert_array_equal(back.filter, m.filter)
        np.testing.assert_array_equal(back.size_indices, m.size_indices)
        np.testing.assert_array_equal(back.calibration, m.calibration)
        for part, path in files.items():
            assert path.read_bytes() == model_files(tmp_path / "b", color)[part].read_bytes()
            assert gzip.decompress(path.read_bytes()).startswith(b"%YAML:1.0")


def test_opencv_reads_the_files_we_write(
    shared_dir: Path, voc_dir: Path, tmp_path: Path
) -> None:
    save_model(load_model(voc_dir, "hsv"), tmp_path / "ours")
    image = read_image(shared_dir / "data/PennFudanPed/PNGImages/PennPed00010.png")
    from_ours, _ = opencv_bing(image, tmp_path / "ours", ("hsv",), tmp_path / "run1")
    from_reference, _ = opencv_bing(image, voc_dir, ("hsv",), tmp_path / "run2")
    assert len(from_ours) > 1000
    np.testing.assert_array_equal(from_ours, from_reference)

@pytest.mark.models

def test_packaged_model_loads_by_default(shared_dir: Path) -> None:
    assert available_colors(packaged_model_dir()) == COLOR_SPACES
    total = sum(p.stat().st_size for p in packaged_model_dir().glob("*.yml.gz"))
    assert total < 16_000  # a few KB
    image = read_image(shared_dir / "data/kitti2015-stereo-pair/training/image_2/000046_10.png")
    boxes = load_bing()(image)
    assert len(boxes) > 1000 and (np.diff(boxes.scores) <= 0).all()


def test_load_errors(voc_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no such folder"):
        load_model(tmp_path / "nowhere", "i")
    with pytest.raises(FileNotFoundError, match=r"ObjNessB2W8I\.wS1\.yml\.gz"):
        load_model(tmp_path, "i")
    shutil.copytree(voc_dir, tmp_path / "m")
    files = model_files(tmp_path / "m", "i")
    files["idx"].write_bytes(b"not gzip")
    with pytest.raises(ValueError, match="gzipped OpenCV YAML"):
        load_model(tmp_path / "m", "i")
    # A matrix under another key than OpenCV looks for.
    text = gzip.decompress(files["wS1"].read_bytes()).replace(b"ObjNessB2W8I", b"Other")
    files["wS1"].write_bytes(gzip.compress(text))
    with pytest.raises(ValueError, match="matrix named 'ObjNessB2W8I'"):
        load_model(tmp_path / "m", "i")
    # A calibration with the wrong number of rows.
    m = load_model(voc_dir, "hsv")
    save_model(BingModel.create(color="hsv", filter=m.filter, size_indices=m.size_indices[:5],
                                calibration=m.calibration[:5]), tmp_path / "short")
    shutil.copy(model_files(voc_dir, "hsv")["wS2"], model_files(tmp_path / "short", "hsv")["wS2"])
    with pytest.raises(ValueError, match=r"expected a \(5, 2\) float32 calibration"):
        load_model(tmp_path / "short", "hsv")
    with pytest.raises(ValueError, match="color: expected one of"):
        load_model(voc_dir, "rgb")  # type: ignore[arg-type]


def test_model_checks() -> None:
    ok = {"color": "i", "filter": np.zeros((8, 8)), "size_indices": [0, 1],
          "calibration": [[1, 0], [1, 0]]}
    assert BingModel.create(**ok).size_indices.tolist() == [0, 1]  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="K >= 2"):
        BingModel.create(**{**ok, "size_indices": [3], "calibration": [[1, 0]]})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"values in \[0, 36\)"):
        BingModel.create(**{**ok, "size_indices": [0, 36]})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        BingModel.create(**{**ok, "calibration": [[np.nan, 0], [1, 0]]})  # type: ignore[arg-type]


def test_size_quantisation() -> None:
    assert model_stem("maxbgr") == "ObjNessB2W8MAXBGR"
    assert size_of_index(0) == (16, 16)
    assert size_of_index(5) == (512, 16)
    assert size_of_index(6) == (16, 32)
    assert size_of_index(35) == (512, 512)
    for r in range(36):
        w, h = size_of_index(r)
        assert index_of_size(int(np.log2(w)), int(np.log2(h))) == r
    with pytest.raises(ValueError, match="index"):
        size_of_index(36)
    with pytest.raises(ValueError, match="log_width"):
        index_of_size(3, 5)


@pytest.mark.models
def test_default_source_uses_the_packaged_model() -> None:
    source = load_bing(color="all")
    assert [m.color for m in source.models] == list(COLOR_SPACES)
    packaged = load_model(packaged_model_dir(), "maxbgr")
    np.testing.assert_array_equal(source.models[0].filter, packaged.filter)
