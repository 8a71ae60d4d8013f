"""End to end on a real KITTI 2015 stereo pair with real pedestrians pasted into the query."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import SHARED
from objchange.cli import main
from objchange.core.grid import Grid
from objchange.detector import ChangeDetector
from objchange.eval.protocol import change_cells
from objchange.methods.registry import method_names
from pasting import cutout, paste


@pytest.fixture(scope="module")
def kitti_pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[list[float]]]:
    shared = SHARED
    root = shared / "data/kitti2015-stereo-pair/training"
    reference = np.asarray(Image.open(root / "image_2/000046_10.png").convert("RGB"))
    query = np.asarray(Image.open(root / "image_3/000046_10.png").convert("RGB"))
    boxes = []
    for (name, idx), foot, height in ((("FudanPed00001", 1), (300, 300), 150),
                                      (("FudanPed00001", 2), (820, 310), 170)):
        query, box = paste(query, cutout(shared, name, idx), foot=foot, height=height)
        boxes.append(box)
    folder = tmp_path_factory.mktemp("kitti")
    Image.fromarray(reference).save(folder / "reference.png")
    Image.fromarray(query).save(folder / "query.png")
    return folder / "reference.png", folder / "query.png", boxes


@pytest.fixture(scope="module")
def detector(real_models: None) -> ChangeDetector:
    return ChangeDetector("hybrid")


def test_hybrid_ranks_a_pasted_pedestrian_in_its_top_ten_percent(
    kitti_pair: tuple[Path, Path, list[list[float]]], detector: ChangeDetector
) -> None:
    reference, query, boxes = kitti_pair
    result = detector.detect(reference, query)
    assert result.loc.shape == (10, 32)  # 1242 x 375 -> working 1024 x 320
    assert result.image_size == (1242, 375) and result.working_size == (1024, 320)
    truth = change_cells(np.array(boxes), result.grid)
    top = result.mask(top=0.1)
    assert (top & truth).any()
    # Sources and weights are as the paper says.
    assert set(result.objects.source_names) <= {"supervised", "unsupervised"}
    assert "unsupervised" in result.objects.source_names

@pytest.mark.models

def test_identical_images_have_zero_loc(kitti_pair: tuple[Path, Path, list[list[float]]],
                                        detector: ChangeDetector) -> None:
    reference, _, _ = kitti_pair
    for method in ("hybrid", "pointwise", "sift"):
        result = detector.for_method(method).detect(reference, reference)
        np.testing.assert_allclose(result.loc, 0.0, atol=1e-3)

@pytest.mark.models

def test_every_method_runs_through_detect(kitti_pair: tuple[Path, Path, list[list[float]]],
                                          tmp_path: Path) -> None:
    reference, query, boxes = kitti_pair
    db = tmp_path / "store.sqlite"
    for method in method_names():
        out = tmp_path / method
        assert main(["detect", str(reference), str(query), "--method", method, "--db", str(db),
                     "--out", str(out), "--quiet"]) == 0
        loc = np.load(out / "loc.npy")
        assert loc.shape == (10, 32) and loc.dtype == np.float32 and np.isfinite(loc).all()
        info = json.loads((out / "result.json").read_text())
        assert info["method"] == method and info["grid_shape"] == [10, 32]
        assert info["image_size"] == [1242, 375] and info["working_size"] == [1024, 320]
        cells = info["ranked_cells"]
        assert len(cells) == 320
        assert [c["loc"] for c in cells] == sorted((c["loc"] for c in cells), reverse=True)
        assert cells[0]["loc"] == pytest.approx(float(loc.max()))
        for name in ("mask.png", "overlay.png", "top_cells.png"):
            with Image.open(out / name) as im:
                assert im.size[0] >= 1242 if name != "mask.png" else im.size == (1242, 375)
        with Image.open(out / "panel.png") as im:  # reference | query | overlay
            assert im.size[0] > 6 * im.size[1]  # three 3.3 : 1 tiles and their titles
    # The pasted pedestrians are the two strongest changes for the point-wise method too.
    pointwise = np.load(tmp_path / "pointwise" / "loc.npy")
    truth = change_cells(np.array(boxes), Grid((1242.0, 375.0), (10, 32)))
    assert pointwise[truth].max() >= np.quantile(pointwise, 0.9)

@pytest.mark.models

def test_empty_proposal_cases(kitti_pair: tuple[Path, Path, list[list[float]]]) -> None:
    reference, query, _ = kitti_pair
    # A flat query has no YOLO boxes: the supervised grid is all zero.
    flat = np.full((375, 1242, 3), 128, np.uint8)
    det = ChangeDetector("supervised")
    result = det.detect(reference, flat)
    assert len(result.objects) == 0 and (result.loc == 0).all()
    # A flat reference has no YOLO boxes: every query object gets the maximum LOC 2.
    result = det.detect(flat, query)
    assert len(result.objects) > 0
    np.testing.assert_allclose(result.object_loc, 2.0)


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((1, 1, 3), np.uint8), r"query: expected an image of at least 32 x 32 px"),
        (np.zeros((0, 10, 3), np.uint8), r"query: expected a non-empty image"),
        (np.zeros((40, 40), np.float64), r"query: expected a uint8 or uint16 array"),
    ],
)
def test_bad_images_are_clear_errors(image: np.ndarray, message: str) -> None:
    det = ChangeDetector("pointwise")
    with pytest.raises((ValueError, TypeError), match=message):
        det.detect(np.zeros((64, 64, 3), np.uint8), image)

@pytest.mark.models

def test_gray_and_rgba_inputs_are_handled(kitti_pair: tuple[Path, Path, list[list[float]]],
                                          detector: ChangeDetector) -> None:
    reference, query, _ = kitti_pair
    rgb = np.asarray(Image.open(query).convert("RGB"))
    gray = np.asarray(Image.open(query).convert("L"))
    rgba = np.concatenate([rgb, np.full((*rgb.shape[:2], 1), 255, np.uint8)], axis=2)
    det = detector.for_method("pointwise")
    a = det.detect(reference, rgba)
    b = det.detect(reference, rgb)
    np.testing.assert_array_equal(a.loc, b.loc)
    assert det.detect(reference, gray).loc.shape == (10, 32)


def test_unreadable_image_via_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    assert main(["detect", str(bad), str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "reference: cannot read" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_corrupt_store_is_a_clear_error_and_left_untouched(
    kitti_pair: tuple[Path, Path, list[list[float]]], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    reference, query, _ = kitti_pair
    db = tmp_path / "refs.sqlite"
    db.write_bytes(b"my precious data " * 64)
    assert main(["detect", str(reference), str(query), "--method", "pointwise", "--db", str(db),
                 "--out", str(tmp_path / "o")]) == 2
    assert "not a readable objchange store" in capsys.readouterr().err
    assert db.read_bytes() == b"my precious data " * 64
    assert not (tmp_path / "o").exists()

@pytest.mark.models

def test_detect_reports_stage_timings(kitti_pair: tuple[Path, Path, list[list[float]]],
                                      tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from objchange.core.timings import STAGES

    reference, query, _ = kitti_pair
    db = tmp_path / "store.sqlite"
    for run in ("cold", "warm"):  # warm: every component is read from the store
        out = tmp_path / run
        assert main(["detect", str(reference), str(query), "--method", "hybrid", "--db", str(db),
                     "--out", str(out), "--json"]) == 0
        captured = capsys.readouterr()
        printed = json.loads(captured.out)["timings_s"]
        assert printed == json.loads((out / "result.json").read_text())["timings_s"]
        assert list(printed) == [*STAGES, "total"]
        assert printed["total"] == pytest.approx(sum(printed[s] for s in STAGES), abs=1e-5)
        # hybrid uses lcf, yolo and bing of both images; no keypoints
        assert all(printed[s] > 0 for s in ("prepare", "lcf", "yolo", "bing", "loc", "write",
                                            "reference")), (run, printed)
        assert printed["keypoints"] == 0
        speed = [line for line in captured.err.splitlines() if line.startswith("Speed: ")]
        assert len(speed) == 1 and " ms lcf, " in speed[0] and "per query" in speed[0]
    assert main(["detect", str(reference), str(query), "--method", "pointwise", "--db", str(db),
                 "--out", str(tmp_path / "quiet"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""

@pytest.mark.models

def test_online_queries_are_neither_stored_nor_kept(
        kitti_pair: tuple[Path, Path, list[list[float]]], tmp_path: Path) -> None:
    """A detector with a store adds the reference's components, never a query's (the online
    side of Fig. 2), and its own cache keeps only the reference's values between queries (a
    live loop over frames held every frame's features before)."""
    from objchange.io.store import ReferenceStore

    ref, qry, _ = kitti_pair
    rgb = np.asarray(Image.open(qry).convert("RGB"))
    with ReferenceStore(tmp_path / "s.sqlite") as store:
        det = ChangeDetector("hybrid", store=store)
        reference = det.prepare(ref)
        held = []
        for k in range(3):  # three new frames
            frame = rgb.copy()
            frame[0, 0] = k
            det.detect(reference, frame)
            held.append(len(det.cache))
        entries = list(store.keys())
        assert {image for image, _ in entries} == {reference.key}
        assert len(entries) == 3  # lcf, yolo, bing of the reference
    # The reference's lcf, yolo, bing, the mean LCFs of its YOLO and selected BING boxes, and
    # its detector boxes at its own size for the object stage (none: KITTI is not enlarged).
    assert held == [6, 6, 6]

@pytest.mark.models

def test_detect_without_pictures_writes_the_data_files_only(
        kitti_pair: tuple[Path, Path, list[list[float]]], tmp_path: Path) -> None:
    reference, query, _ = kitti_pair
    for flag, want in (([], {"loc.npy", "loc_pixels.npy", "result.json", "mask.png",
                              "overlay.png", "panel.png", "top_cells.png"}),
                       (["--no-pictures"], {"loc.npy", "loc_pixels.npy", "result.json",
                                            "mask.png"})):
        out = tmp_path / ("pictures" if not flag else "none")
        assert main(["detect", str(reference), str(query), "--method", "pointwise", "--out",
                     str(out), "--quiet", *flag]) == 0
        assert {p.name for p in out.iterdir()} == want
    np.testing.assert_array_equal(np.load(tmp_path / "pictures" / "loc.npy"),
                                  np.load(tmp_path / "none" / "loc.npy"))

@pytest.mark.models

def test_methods_sharing_a_cache_give_what_each_gives_alone(
        kitti_pair: tuple[Path, Path, list[list[float]]]) -> None:
    """The object methods of a pair share the values derived from both images (hybrid's LOC of
    its YOLO boxes is supervised's, of its BING boxes unsupervised's; the reference's selected
    boxes and their mean LCFs, its ORB keypoints): every result equals the one computed in a
    fresh cache, also for options that change what is derived (another BING area range, pooled
    comparison)."""
    from objchange.methods.options import LocOptions

    ref, qry, _ = kitti_pair
    first = ChangeDetector("supervised")
    runs = [("supervised", LocOptions()), ("unsupervised", LocOptions()),
            ("hybrid", LocOptions()), ("pointwise", LocOptions()), ("aligned", LocOptions()),
            ("hybrid", LocOptions(min_area=2_000.0, max_area=30_000.0)),
            ("hybrid", LocOptions(compare_with="all")), ("unsupervised", LocOptions(nms_iou=0.3)),
            ("aligned", LocOptions(min_area=2_000.0, max_area=30_000.0))]  # its ORB remembered
    reference, query = first.prepare(ref), first.prepare(qry)
    for method, options in runs:
        shared = ChangeDetector(method, options=options, components=first.components,
                                cache=first.cache).detect(reference, query)
        alone = ChangeDetector(method, options=options,
                               components=first.components).detect(reference, query)
        np.testing.assert_array_equal(shared.loc, alone.loc, err_msg=f"{method} {options}")
        np.testing.assert_array_equal(shared.object_loc, alone.object_loc)
    assert len(first.cache) > 6  # the derived values are there to be shared
