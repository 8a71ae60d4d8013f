"""BING training: the list format, the SVM, the sampling rule, and a model trained on Penn-Fudan
(and on synthetic framed boxes, for the fast layer) that finds held-out objects better than a
random filter and that OpenCV runs identically."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from bing_opencv import opencv_bing
from objchange.components.bing.detect import Bing
from objchange.components.bing.linear_svm import fit_linear_svm
from objchange.components.bing.model import index_of_size, save_model
from objchange.components.bing.train import (
    TrainingImage,
    _near_sizes,
    load_training_images,
    read_training_list,
    train_bing,
    train_stage2,
    write_training_list,
)
from objchange.datasets.pennfudan_annotations import (
    read_annotation,
    read_annotations,
    split_heldout,
)
from recall import detection_rate
from synthetic import frame_files, scene

LONG_SIDES = (320, 160)


def synthetic_set(folder: Path, count: int, seed: int) -> list[TrainingImage]:
    """``count`` 400 x 300 images of smooth noise, each with two framed boxes (the objects) of
    pedestrian-like sizes, written to ``folder``."""
    rng = np.random.default_rng(seed)
    items = []
    for k in range(count):
        image = scene((400, 300), seed=seed * 1000 + k, blocks=0)
        boxes = []
        for _ in range(2):
            w, h = int(rng.integers(50, 140)), int(rng.integers(80, 200))
            x, y = int(rng.integers(0, 400 - w)), int(rng.integers(0, 300 - h))
            image[y:y + h, x:x + w] = rng.integers(0, 256, 3)
            image[y + 3:y + h - 3, x + 3:x + w - 3] = rng.integers(0, 256, 3)
            boxes.append([x, y, x + w, y + h])
        path = folder / f"{seed}-{k}.png"
        Image.fromarray(image).save(path)
        items.append(TrainingImage(path, np.array(boxes, np.float32)))
    return items


@pytest.fixture(scope="module",
                params=["synthetic", pytest.param("penn-fudan", marks=pytest.mark.shared)])
def training(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[list[TrainingImage], list[TrainingImage]]:
    """Training and held-out images: synthetic ones, or Penn-Fudan's (../shared)."""
    if request.param == "synthetic":
        folder = tmp_path_factory.mktemp("bing-set")
        return synthetic_set(folder, 24, 1), synthetic_set(folder, 12, 2)
    shared_dir: Path = request.getfixturevalue("shared_dir")
    train, heldout = split_heldout(read_annotations(shared_dir / "data" / "PennFudanPed"))
    def as_items(a: list) -> list[TrainingImage]:  # type: ignore[type-arg]
        return [TrainingImage(x.image, x.xyxy) for x in a]
    return as_items(train[::3]), as_items(heldout[:16])


def test_pennfudan_annotation_is_converted_once(shared_dir: Path) -> None:
    a = read_annotation(shared_dir / "data/PennFudanPed/Annotation/FudanPed00001.txt")
    assert a.image.name == "FudanPed00001.png" and a.image.is_file()
    # (160, 182) - (302, 431) in 1-based inclusive pixels.
    assert a.xyxy.tolist() == [[159, 181, 302, 431], [419, 170, 535, 486]]
    train, heldout = split_heldout(list(range(12)))  # type: ignore[arg-type]
    assert heldout == [0, 5, 10] and len(train) == 9


def test_training_list_round_trip_and_errors(tmp_path: Path) -> None:
    image = frame_files(tmp_path / "images", 1, suffix=".png")[0]
    items = [TrainingImage(image, np.array([[1, 2, 30, 40.5]], np.float32)),
             TrainingImage(image, np.zeros((0, 4), np.float32))]
    path = write_training_list(tmp_path / "sub" / "list.json", items)
    entries = json.loads(path.read_text())
    assert not Path(entries[0]["image"]).is_absolute()  # relative to the list's folder
    back = read_training_list(path)
    assert [b.image.resolve() for b in back] == [image.resolve()] * 2
    np.testing.assert_array_equal(back[0].xyxy, items[0].xyxy)
    assert back[1].xyxy.shape == (0, 4)
    bad = tmp_path / "bad.json"
    for content, message in (("{}", "expected a JSON list"), ("[{\"image\": \"a\"}]", "entry 0"),
                             ('[{"image": "a", "boxes": [[5, 5, 4, 9]]}]', "x2 > x1"),
                             ('[{"image": "a", "boxes": [[1, 2, 3]]}]', "entry 0"),
                             ('[{"image": "a", "boxes": [["1", 2, 3, 4]]}]', "JSON numbers"),
                             ('[{"image": "a", "boxes": [[false, 2, 3, 4]]}]', "JSON numbers"),
                             ("[", "not valid JSON")):
        bad.write_text(content)
        with pytest.raises(ValueError, match=message):
            read_training_list(bad)
    with pytest.raises(FileNotFoundError, match="images_and_boxes"):
        read_training_list(tmp_path / "none.json")


def test_linear_svm_separates_and_handles_one_class(rng: np.random.Generator) -> None:
    x = np.concatenate([rng.normal(2, 0.5, (50, 2)), rng.normal(-2, 0.5, (50, 2))])
    y = np.concatenate([np.ones(50), -np.ones(50)])
    w, b = fit_linear_svm(x, y, c=10.0)
    assert (np.sign(x @ w + b) == y).all()
    w, b = fit_linear_svm(x, -np.ones(100), c=10.0)
    assert np.abs(w).max() == 0 and b == -1.0
    with pytest.raises(ValueError, match="labels in"):
        fit_linear_svm(x, np.zeros(100))


def test_near_sizes_follow_cheng_sampling() -> None:
    # 100 x 300: log2 = 6.64, 8.23 -> widths 2^6 .. 2^8, heights 2^7 .. 2^9.
    expected = [index_of_size(w, h) for h in (7, 8, 9) for w in (6, 7, 8)]
    assert _near_sizes(np.array([0, 0, 100, 300], np.float32)) == expected
    # 12 px (log2 = 3.58): 2^4 .. 2^5, clamped below at 16 px; 5 px (2.32): no size at all.
    assert _near_sizes(np.array([0, 0, 12, 12], np.float32)) == [0, 1, 6, 7]
    assert _near_sizes(np.array([0, 0, 5, 5], np.float32)) == []


def test_trained_model_beats_a_random_filter_and_runs_the_same_in_opencv(
    training: tuple[list[TrainingImage], list[TrainingImage]], tmp_path: Path,
    rng: np.random.Generator,
) -> None:
    train, heldout = training
    (report,) = train_bing(train, colors=("maxbgr",), long_sides=LONG_SIDES, min_positives=10,
                           stage2_per_size=50)
    model = report.model
    assert model.size_indices.size >= 4
    images = load_training_images(train, long_sides=LONG_SIDES)
    random_model = train_stage2(images, color="maxbgr",
                                filter=rng.normal(size=(8, 8)).astype(np.float32),
                                size_indices=model.size_indices, per_size=50)
    test_images = load_training_images(heldout, long_sides=(320,))

    def rate(source: Bing, top: int) -> float:
        hit = total = 0
        for image, gt in test_images:
            h, n = detection_rate(source(image).xyxy, gt, top=top)
            hit, total = hit + h, total + n
        return hit / total

    trained, random = Bing((model,)), Bing((random_model,))
    assert rate(trained, 20) > rate(random, 20) + 0.1
    assert rate(trained, 100) > rate(random, 100)
    # OpenCV loads the trained files and gives the same boxes as ours.
    save_model(model, tmp_path / "model")
    image = test_images[0][0]
    expected, _ = opencv_bing(image, tmp_path / "model", ("maxbgr",), tmp_path / "run")
    np.testing.assert_array_equal(trained(image).xyxy, expected)


def test_training_is_deterministic(
    training: tuple[list[TrainingImage], list[TrainingImage]],
) -> None:
    items = training[0][:6]
    a, b = (train_bing(items, colors=("i",), long_sides=(160,), min_positives=2,
                       stage2_per_size=20)[0].model for _ in range(2))
    np.testing.assert_array_equal(a.filter, b.filter)
    np.testing.assert_array_equal(a.calibration, b.calibration)


def test_training_errors(training: tuple[list[TrainingImage], list[TrainingImage]]) -> None:
    with pytest.raises(ValueError, match="at least one training image"):
        train_bing([])
    with pytest.raises(ValueError, match="min_positives"):
        train_bing(training[0][:1], long_sides=(160,), min_positives=10_000)
    with pytest.raises(ValueError, match="negatives_per_image"):
        train_bing(training[0][:1], negatives_per_image=-1)
