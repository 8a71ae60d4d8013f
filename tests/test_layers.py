"""The test layers' guard (tests/conftest.py) is active: a test without the ``models`` marker
cannot open or look up a model file, nor one without ``shared`` read ../shared; markers set
centrally follow from fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import conftest
from objchange.components.bing.model import packaged_model_dir
from objchange.io import weights

GUARD, NO_MODELS, LayerViolation = conftest.GUARD, conftest.NO_MODELS, conftest.LayerViolation


def test_an_unmarked_test_can_touch_no_model_file_and_nothing_in_shared(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # (conftest.SHARED, not imported: a module holding SHARED is marked ``shared`` throughout.)
    shared = conftest.SHARED
    with pytest.raises(LayerViolation, match="without the 'models' marker"):
        (packaged_model_dir() / "ObjNessB2W8MAXBGR.wS1.yml.gz").read_bytes()
    # A packaged model file found, here a stand-in unpacked where the packages go.
    entry = weights.REGISTRY[0]
    (tmp_path / entry.package / entry.relpath).parent.mkdir(parents=True)
    (tmp_path / entry.package / entry.relpath).write_text("[net]\n")
    monkeypatch.setenv(weights.MODEL_PACKAGES_ENV, str(tmp_path))
    with pytest.raises(LayerViolation, match=r"packaged model file \(yolo cfg at "):
        weights.packaged_path(entry)
    with pytest.raises(LayerViolation, match="without the 'shared' marker"):
        os.listdir(shared / "data")
    with pytest.raises(LayerViolation, match="without the 'shared' marker"):
        (shared / "DESIGN.md").open()
    # Child processes inherit model paths that do not exist.
    assert os.environ["OBJCHANGE_VGG16_WEIGHTS"] == str(NO_MODELS / "OBJCHANGE_VGG16_WEIGHTS")
    # Taken here, so that this test itself passes; any left would fail it.
    assert len(GUARD.take()) == 4


def test_files_elsewhere_stay_open(tmp_path: Path) -> None:
    (tmp_path / "model.onnx").write_bytes(b"not a real model")
    assert (tmp_path / "model.onnx").read_bytes() == b"not a real model"
    assert GUARD.take() == []


@pytest.mark.models
def test_a_models_test_reads_model_files() -> None:
    assert (packaged_model_dir() / "ObjNessB2W8MAXBGR.wS1.yml.gz").read_bytes()[:2] == b"\x1f\x8b"
    assert "OBJCHANGE_VGG16_WEIGHTS" not in os.environ or not os.environ[
        "OBJCHANGE_VGG16_WEIGHTS"].startswith(str(NO_MODELS))


def test_a_shared_dir_user_is_marked_shared(shared_dir: Path,
                                            request: pytest.FixtureRequest) -> None:
    assert request.node.get_closest_marker("shared") is not None
    assert (shared_dir / "data").is_dir()


def test_a_real_models_user_is_marked_models(real_models: None,
                                             request: pytest.FixtureRequest) -> None:
    assert request.node.get_closest_marker("models") is not None
