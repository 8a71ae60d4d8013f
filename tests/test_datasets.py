"""Data set loaders: each on a small fixture built in its real on-disk layout."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.cli import main
from objchange.datasets import cdnet, folder, malaga, masks, pcd, vl_cmu_cd
from objchange.io.manifest import load_manifest


def save(path: Path, array: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(array).save(path)
    return path


def photo(seed: int, h: int = 24, w: int = 32) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def read_binary(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.mode == "L"
        arr = np.asarray(im)
    assert set(np.unique(arr).tolist()) <= {0, 255}
    return arr > 0


# ---------------------------------------------------------------- masks


def test_mask_boxes_components_and_min_area() -> None:
    mask = np.zeros((10, 12), bool)
    mask[1:4, 2:5] = True       # 9 px
    mask[4, 5] = True           # diagonal neighbour: same 8-connected component
    mask[7:9, 9:11] = True      # 4 px
    mask[0, 11] = True          # 1 px
    boxes = masks.mask_boxes(mask)
    assert boxes.tolist() == [[11, 0, 12, 1], [2, 1, 6, 5], [9, 7, 11, 9]]
    assert masks.mask_boxes(mask, min_area=4).tolist() == [[2, 1, 6, 5], [9, 7, 11, 9]]
    assert masks.mask_boxes(np.zeros((3, 3), bool)).shape == (0, 4)
    with pytest.raises(ValueError, match="min_area"):
        masks.mask_boxes(mask, min_area=-1)


def test_safe_name_never_leaves_its_folder() -> None:
    from objchange.io.paths import safe_name

    assert safe_name("baseline-high way-a/b\\c").startswith("baseline-high_way-a_b_c-")
    assert safe_name("..") not in ("..", ".") and "/" not in safe_name("..")
    assert safe_name("") and safe_name("x.y-1") == "x.y-1"


# ---------------------------------------------------------------- VL-CMU-CD

SKY = 255


def make_vl_cmu_cd(root: Path) -> None:
    """Raw layout: sequence 000 with multi-label gray GT (sky 255), 001 with colour GT, 002 with
    a binary GT/mask00.png beside gt00.png, and an RGB pair without ground truth."""
    for seq, n in (("000", 2), ("001", 1), ("002", 1)):
        for k in range(n):
            save(root / "raw" / seq / "RGB" / f"1_{k:02d}.png", photo(k))
            save(root / "raw" / seq / "RGB" / f"2_{k:02d}.png", photo(k + 10))
        gt = np.zeros((24, 32), np.uint8)
        gt[:4, :] = SKY                    # sky along the top: not change
        gt[6:10, 3:9] = 7                  # a change class
        gt[20, 30] = 254                   # a 1-pixel change speck
        if seq == "000":
            for k in range(n):
                save(root / "raw" / seq / "GT" / f"gt{k:02d}.png", gt)
        if seq == "001":
            colour = np.zeros((24, 32, 3), np.uint8)
            colour[gt == SKY] = (255, 255, 255)
            colour[gt == 7] = (0, 0, 142)
            colour[gt == 254] = (220, 20, 60)
            save(root / "raw" / seq / "GT" / "gt00.png", colour)
        if seq == "002":
            save(root / "raw" / seq / "GT" / "gt00.png", gt)
            binary = np.zeros((24, 32), np.uint8)
            binary[12:16, 12:20] = 255
            binary[11, 12:20] = 129            # anti-aliased edge, above mid-gray: change
            binary[16, 12:20] = 128            # at mid-gray: not change
            save(root / "raw" / seq / "GT" / "mask00.png", binary)
    save(root / "raw" / "000" / "RGB" / "1_05.png", photo(5))   # no ground truth: left out
    save(root / "raw" / "000" / "RGB" / "2_05.png", photo(6))


def test_vl_cmu_cd_raw_multi_label_sky_is_not_change(tmp_path: Path) -> None:
    root = tmp_path / "VL-CMU-CD"
    make_vl_cmu_cd(root)
    out = vl_cmu_cd.build_manifest(root, tmp_path / "out" / "vl.json", min_area=2)
    m = load_manifest(out)
    assert [p.id for p in m.pairs] == ["raw-000-00", "raw-000-01", "raw-001-00", "raw-002-00"]
    first = m.pairs[0]
    assert first.reference == (root / "raw/000/RGB/1_00.png").resolve()
    assert first.query == (root / "raw/000/RGB/2_00.png").resolve()
    assert first.changes.tolist() == [[3, 6, 9, 10]]        # the speck is under min_area
    for pid in ("raw-000-00", "raw-001-00"):                # gray and colour labels agree
        mask = m[pid].change_mask
        assert mask is not None
        written = read_binary(mask)
        assert written.sum() == 4 * 6 + 1 and written[20, 30] and not written[:4].any()
    binary = m["raw-002-00"]
    assert binary.change_mask is not None
    assert np.flatnonzero(read_binary(binary.change_mask).any(axis=1)).tolist() == [
        11, 12, 13, 14, 15]
    raw = json.loads(out.read_text())["pairs"]
    assert raw[0]["reference"] == "../VL-CMU-CD/raw/000/RGB/1_00.png"
    assert raw[0]["change_mask"] == "vl_masks/raw-000-00.png"
    assert raw[3]["mask_source"] == "../VL-CMU-CD/raw/002/GT/mask00.png"


def test_vl_cmu_cd_missing_partner_names_file(tmp_path: Path) -> None:
    make_vl_cmu_cd(tmp_path / "d")
    (tmp_path / "d/raw/001/RGB/2_00.png").unlink()
    with pytest.raises(FileNotFoundError, match="2_00"):
        vl_cmu_cd.build_manifest(tmp_path / "d", tmp_path / "m.json")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="RGB/ and GT/"):
        vl_cmu_cd.build_manifest(tmp_path / "empty", tmp_path / "m.json")


def make_binary255(root: Path) -> None:
    """The preprocessed layout: train with rotated copies, test unrotated, white = change."""
    mask = np.zeros((16, 16), np.uint8)
    mask[2:5, 9:14] = 255
    mask[5, 9:14] = 200                          # anti-aliased edge
    for split, angles in (("train", (0, 90, 180, 270)), ("test", (0,))):
        for group, seq in (("021", "00"), ("140", "03")):
            for angle in angles:
                stem = f"{group}_1_{seq}_{angle}"
                turns = angle // 90
                save(root / split / "t0" / f"{stem}.png", np.rot90(photo(1, 16, 16), turns))
                save(root / split / "t1" / f"{stem}.png", np.rot90(photo(2, 16, 16), turns))
                save(root / split / "mask" / f"{stem}.png", np.rot90(mask, turns))


def test_vl_cmu_cd_binary255_rotations(tmp_path: Path) -> None:
    root = tmp_path / "VL-CMU-CD-binary255"
    make_binary255(root)
    m = load_manifest(vl_cmu_cd.build_manifest(root, tmp_path / "all.json"))
    assert len(m) == 2 * 4 + 2
    assert m["test-021_1_00_0"].query == (root / "test/t1/021_1_00_0.png").resolve()
    assert m["test-021_1_00_0"].changes.tolist() == [[9, 2, 14, 6]]
    assert m["train-140_1_03_90"].changes.tolist() == [[2, 2, 6, 7]]   # rotated copy
    for p in m.pairs:
        assert p.change_mask is not None and read_binary(p.change_mask).sum() == 4 * 5
    upright = load_manifest(vl_cmu_cd.build_manifest(root, tmp_path / "up.json",
                                                     rotations=False))
    assert [p.id for p in upright.pairs] == ["test-021_1_00_0", "test-140_1_03_0",
                                             "train-021_1_00_0", "train-140_1_03_0"]
    save(root / "test" / "mask" / "odd.png", np.zeros((16, 16), np.uint8))
    save(root / "test" / "t0" / "odd.png", photo(1, 16, 16))
    save(root / "test" / "t1" / "odd.png", photo(1, 16, 16))
    with pytest.raises(ValueError, match=r"rotations: expected binary255 names.*odd\.png"):
        vl_cmu_cd.build_manifest(root, tmp_path / "x.json", rotations=False)


# ---------------------------------------------------------------- PCD


def pcd_change(k: int) -> np.ndarray:
    """The true change of PCD fixture pair k, and an anti-aliased white-on-black rendering."""
    change = np.zeros((16, 64), bool)
    change[4:10, 10 + k:20] = True
    return change


def make_pcd(root: Path, *, original: bool) -> None:
    """TSUNAMI and GSV subsets in one of the two circulating layouts: mask/*.png white = change
    (anti-aliased) or the original ground_truth/*.bmp black = change (the same image inverted)."""
    for subset in ("TSUNAMI", "GSV"):
        for k in range(2):
            stem = f"{k:08d}"
            save(root / subset / "t0" / f"{stem}.jpg", photo(k, 16, 64))
            save(root / subset / "t1" / f"{stem}.jpg", photo(k + 5, 16, 64))
            white = np.where(pcd_change(k), 255, 0).astype(np.uint8)
            white[3, 10 + k:20] = 140                # anti-aliased edge above mid-gray: change
            white[10, 10 + k:20] = 128               # at mid-gray: not change
            white[4:10, 9 + k] = 60                  # dark edge: not change
            if original:
                save(root / subset / "ground_truth" / f"{stem}.bmp", 255 - white)
            else:
                save(root / subset / "mask" / f"{stem}.png", white)


@pytest.mark.parametrize("original", [False, True])
def test_pcd_polarity_from_layout(tmp_path: Path, original: bool) -> None:
    make_pcd(tmp_path / "pcd", original=original)
    m = load_manifest(pcd.build_manifest(tmp_path / "pcd", tmp_path / "pcd.json"))
    assert [p.id for p in m.pairs] == ["GSV-00000000", "GSV-00000001", "TSUNAMI-00000000",
                                       "TSUNAMI-00000001"]
    p = m["TSUNAMI-00000001"]
    assert p.reference.parent.name == "t0" and p.query.parent.name == "t1"
    assert p.changes.tolist() == [[11, 3, 20, 10]]
    assert p.change_mask is not None
    expected = pcd_change(1)
    expected[3, 11:20] = True
    assert (read_binary(p.change_mask) == expected).all()


def test_cli_dataset_pcd_both_layouts_and_override_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    written = {}
    for original in (False, True):
        root = tmp_path / ("orig" if original else "png")
        make_pcd(root, original=original)
        out = tmp_path / f"{root.name}.json"
        assert main(["dataset", "pcd", str(root), "--out", str(out)]) == 0
        assert "4 pairs, 4 change boxes" in capsys.readouterr().out
        mask = load_manifest(out)["GSV-00000000"].change_mask
        assert mask is not None
        written[original] = read_binary(mask)
    assert (written[False] == written[True]).all() and written[False].sum() == 10 * 7
    with pytest.warns(masks.PolarityWarning, match=r"4 of 4 masks mark more than half"):
        pcd.build_manifest(tmp_path / "png", tmp_path / "w.json", change_value="black")
    assert main(["dataset", "pcd", str(tmp_path / "png"), "--out", str(tmp_path / "b.json"),
                 "--change-value", "black"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("objchange dataset: warning: --change-value: 4 of 4 masks"), err
    assert err.rstrip().endswith("pass the other colour ('black' or 'white')"), err
    inverted = load_manifest(tmp_path / "b.json")["GSV-00000000"].change_mask
    assert inverted is not None
    assert read_binary(inverted).sum() == 16 * 64 - 10 * 7 - 10 * 1   # 128 is neither colour
    with pytest.raises(ValueError, match="change_value"):
        pcd.build_manifest(tmp_path / "png", tmp_path / "x.json",
                           change_value="gray")  # type: ignore[arg-type]


def test_pcd_on_the_real_tsunami_dev_files(shared_dir: Path, tmp_path: Path) -> None:
    """The real TSUNAMI-dev half of PCD: its layout (mask/*.png, 255 = change), 50 pairs of
    1024 x 224 panoramas with t0 the reference, masks written as the source's pixels > 128, and
    the change boxes those of an independent 8-connected labelling (scipy)."""
    from scipy import ndimage

    from objchange.core.image import image_size

    root = shared_dir / "data" / "pcd" / "TSUNAMI-dev"
    sources = sorted((root / "mask").glob("*.png"))
    assert pcd.polarity(sources[0]) == "white"
    with warnings.catch_warnings():
        warnings.simplefilter("error", masks.PolarityWarning)
        m = load_manifest(pcd.build_manifest(root, tmp_path / "tsunami.json"))
    assert [p.id for p in m.pairs] == [f"TSUNAMI-dev-{int(s.stem):08d}" for s in sources]
    assert len(m.pairs) == 50
    changed, boxes = [], 0
    for pair, source in zip(m.pairs, sources, strict=True):
        assert Path(pair.reference).parent.name == "t0" and Path(pair.query).parent.name == "t1"
        assert Path(pair.query).stem == source.stem == Path(pair.reference).stem
        assert image_size(pair.reference) == image_size(pair.query) == (1024, 224)
        gray = np.asarray(Image.open(source).convert("L"))
        assert pair.change_mask is not None
        written = read_binary(pair.change_mask)
        assert (written == (gray > 128)).all()
        changed.append(written.mean())
        labels, count = ndimage.label(written, structure=np.ones((3, 3), int))
        expected = sorted([s[1].start, s[0].start, s[1].stop, s[0].stop]
                          for s in ndimage.find_objects(labels))
        assert sorted(pair.changes.astype(int).tolist()) == expected
        boxes += count
    assert boxes == 1095
    # about 28 % of TSUNAMI's pixels change, and no mask is mostly change (no inverted copy)
    assert 0.2 < float(np.mean(changed)) < 0.35 and max(changed) < 0.5


# ---------------------------------------------------------------- CDnet


def make_cdnet(root: Path) -> Path:
    video = root / "baseline" / "highway"
    (video).mkdir(parents=True)
    (video / "temporalROI.txt").write_text("3 9\n")
    for n in range(1, 11):
        save(video / "input" / f"in{n:06d}.jpg", photo(n))
        save(video / "groundtruth" / f"gt{n:06d}.png", cdnet_labels(n))
    return video


def cdnet_labels(n: int) -> np.ndarray:
    gt = np.zeros((24, 32), np.uint8)
    gt[:, :2] = 85                       # outside the ROI
    if n in (1, 2):
        gt[5:9, 5:9] = 255               # before the temporal ROI: ignored
    if n == 4:
        gt[1:3, 20:22] = 170             # unknown only: not a query
    if n in (5, 7, 8):
        gt[10:15, 10 + n:14 + n] = 255   # motion
        gt[9, 10 + n:14 + n] = 170       # its unknown boundary: don't care
        gt[16:18, 10 + n:14 + n] = 50    # its shadow: no change
    if n == 8:
        gt[0, 31] = 255                  # a 1-pixel speck
    if n == 6:
        gt[3:5, 3:5] = 50                # shadow only
    return gt


def test_cdnet_reference_and_motion_queries(tmp_path: Path) -> None:
    make_cdnet(tmp_path / "dataset")
    out = cdnet.build_manifest(tmp_path / "dataset", tmp_path / "cd.json", min_area=2)
    m = load_manifest(out)
    assert [p.id for p in m.pairs] == ["baseline-highway-000005", "baseline-highway-000007",
                                       "baseline-highway-000008"]
    for p in m.pairs:
        assert p.reference.name == "in000003.jpg"
    p8 = m["baseline-highway-000008"]
    assert p8.changes.tolist() == [[18, 10, 22, 15]]
    assert p8.change_mask is not None and p8.ignore_mask is not None
    assert read_binary(p8.change_mask).sum() == 5 * 4 + 1
    assert (read_binary(p8.ignore_mask) == np.isin(cdnet_labels(8), (85, 170))).all()
    assert json.loads(out.read_text())["pairs"][2]["ignore_mask"] == (
        "cd_masks/ignore/baseline-highway-000008.png")
    fixed = load_manifest(cdnet.build_manifest(tmp_path / "dataset", tmp_path / "f.json",
                                               reference_frame=6, frame_step=2))
    assert [p.id for p in fixed.pairs] == ["baseline-highway-000005",
                                           "baseline-highway-000007"]
    assert fixed.pairs[0].reference.name == "in000006.jpg"
    with pytest.raises(ValueError, match="videos"):
        cdnet.build_manifest(tmp_path / "dataset", tmp_path / "v.json", videos=["office"])
    with pytest.raises(FileNotFoundError, match="reference_frame"):
        cdnet.build_manifest(tmp_path / "dataset", tmp_path / "v.json", reference_frame=99)


def make_cd2014(root: Path) -> Path:
    """The re-packaged CD2014 layout of peer papers: t0/, t1/, binary gt_binary/ per video,
    and a pair list (with a comment, a blank line and a pair of official CDnet labels)."""
    video = root / "baseline" / "highway"
    save(video / "t0" / "in000474.jpg", photo(1))
    save(video / "t1" / "in000776.jpg", photo(2))
    binary = np.zeros((24, 32), np.uint8)
    binary[3:9, 4:10] = 255
    save(video / "gt_binary" / "gt000776.png", binary)
    save(video / "t1" / "in000780.jpg", photo(3))
    save(video / "gt_binary" / "gt000780.png", (binary > 0).astype(np.uint8))   # 0 / 1
    make_cdnet(root / "official")
    lines = ["# CD2014 test pairs", "",
             "baseline/highway/t0/in000474.jpg baseline/highway/t1/in000776.jpg "
             "baseline/highway/gt_binary/gt000776.png",
             "baseline/highway/t0/in000474.jpg  baseline/highway/t1/in000780.jpg\t"
             "baseline/highway/gt_binary/gt000780.png",
             "official/baseline/highway/input/in000003.jpg "
             "official/baseline/highway/input/in000008.jpg "
             "official/baseline/highway/groundtruth/gt000008.png"]
    (root / "test.txt").write_text("\n".join(lines) + "\n")
    return root / "test.txt"


def test_cdnet_pair_list(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    listing = make_cd2014(tmp_path / "CD2014")
    out = tmp_path / "pairs.json"
    assert main(["dataset", "cdnet", str(tmp_path / "CD2014"), "--pairs", str(listing),
                 "--out", str(out)]) == 0
    assert "3 pairs" in capsys.readouterr().out
    m = load_manifest(out)
    assert [p.id for p in m.pairs] == ["baseline-highway-in000474-in000776",
                                       "baseline-highway-in000474-in000780",
                                       "official-baseline-highway-in000003-in000008"]
    first = m.pairs[0]
    assert first.reference.name == "in000474.jpg" and first.query.name == "in000776.jpg"
    assert first.changes.tolist() == [[4, 3, 10, 9]] == m.pairs[1].changes.tolist()
    assert first.ignore_mask is not None and not read_binary(first.ignore_mask).any()
    official = m.pairs[2]
    assert official.change_mask is not None and official.ignore_mask is not None
    labels = cdnet_labels(8)
    assert (read_binary(official.change_mask) == (labels == 255)).all()
    assert (read_binary(official.ignore_mask) == np.isin(labels, (85, 170))).all()
    lines = listing.read_text().splitlines()
    listing.write_text("\n".join([*lines, lines[2]]))
    with pytest.raises(ValueError, match=r"line 6: pair 'baseline-highway-in000474-in000776' "
                                         r"already listed on line 3"):
        cdnet.build_from_pairs(tmp_path / "CD2014", listing, out)
    listing.write_text("a.jpg b.jpg\n")
    with pytest.raises(ValueError, match=r"line 1: expected 3 paths"):
        cdnet.build_from_pairs(tmp_path / "CD2014", listing, out)
    listing.write_text(lines[2].replace("in000776", "in000999", 1))
    with pytest.raises(FileNotFoundError, match=r"line 1: no query file .*in000999"):
        cdnet.build_from_pairs(tmp_path / "CD2014", listing, out)
    assert main(["dataset", "cdnet", str(tmp_path / "CD2014"), "--pairs", str(listing),
                 "--video", "highway", "--out", str(out)]) == 2
    assert "--pairs: expected no --reference-frame" in capsys.readouterr().err


def test_cdnet_dont_care_on_real_labels(shared_dir: Path, tmp_path: Path) -> None:
    """On the real pedestrians video: every pair's ignore mask is its 85 / 170 pixels, its
    change mask its 255 pixels, read back from the official label image."""
    root = shared_dir / "data" / "cdnet2014"
    m = load_manifest(cdnet.build_manifest(root, tmp_path / "real.json", videos=["pedestrians"],
                                           frame_step=50))
    assert len(m) >= 5
    unknown = 0
    for p in m.pairs:
        assert p.change_mask is not None and p.ignore_mask is not None
        labels = np.asarray(Image.open(root / "baseline/pedestrians/groundtruth" /
                                       f"gt{p.extra['frame']:06d}.png"))
        assert (read_binary(p.change_mask) == (labels == 255)).all()
        assert (read_binary(p.ignore_mask) == np.isin(labels, (85, 170))).all()
        unknown += int((labels == 170).sum())
    assert unknown > 100                      # the real labels do carry don't-care pixels


# ---------------------------------------------------------------- folder


def test_folder_pairs_by_name_with_csv_and_json(tmp_path: Path) -> None:
    for name in ("a.png", "b.png", "c.png"):
        save(tmp_path / "reference" / name, photo(1))
    for name in ("a.jpg", "b.png", "d.png"):
        save(tmp_path / "query" / name, photo(2))
    csv_file = tmp_path / "boxes.csv"
    csv_file.write_text("name,x1,y1,x2,y2\na.jpg,1,2,5,6\na.jpg,0,0,3,3\n")
    out = folder.build_manifest(tmp_path / "reference", tmp_path / "query",
                                tmp_path / "m.json", boxes=csv_file)
    m = load_manifest(out)
    assert [p.id for p in m.pairs] == ["a", "b"]
    assert m["a"].changes.tolist() == [[1, 2, 5, 6], [0, 0, 3, 3]]
    assert m["b"].changes.shape == (0, 4)
    json_file = tmp_path / "boxes.json"
    json_file.write_text(json.dumps({"b": [[2, 2, 4, 4.5]]}))
    m2 = load_manifest(folder.build_manifest(tmp_path / "reference", tmp_path / "query",
                                             tmp_path / "m2.json", boxes=json_file))
    assert m2["b"].changes.tolist() == [[2, 2, 4, 4.5]]
    json_file.write_text(json.dumps({"z.png": [[2, 2, 4, 4]]}))
    with pytest.raises(ValueError, match=r"boxes: names that match no pair.*z\.png"):
        folder.build_manifest(tmp_path / "reference", tmp_path / "query", tmp_path / "m3.json",
                              boxes=json_file)
    csv_file.write_text("file,x1,y1,x2,y2\n")
    with pytest.raises(ValueError, match="header"):
        folder.read_boxes(csv_file)


def test_cli_dataset_folder_and_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save(tmp_path / "reference" / "a.png", photo(1))
    save(tmp_path / "query" / "a.png", photo(2))
    assert main(["dataset", "folder", str(tmp_path), "--out", str(tmp_path / "m.json")]) == 0
    assert "1 pairs" in capsys.readouterr().out
    code = main(["dataset", "pcd", str(tmp_path / "missing"), "--out", str(tmp_path / "x.json")])
    assert code == 2
    assert "root: no such folder" in capsys.readouterr().err


# ---------------------------------------------------------------- Malaga

LAT0, LON0 = 36.7147, -4.4785
T0 = 1261230000.0
SPEED, RADIUS = 4.0, 120.0 / (2 * np.pi)   # a 120 m loop driven at 4 m/s


def circle(s: np.ndarray) -> np.ndarray:
    theta = s / RADIUS
    return np.stack([RADIUS * np.sin(theta), RADIUS * (1 - np.cos(theta))], axis=1)


def make_malaga(root: Path) -> tuple[list[str], np.ndarray]:
    """An extract with a 1 Hz GPS log over 50 s and left/right images at 1 Hz (+0.5 s)."""
    name = "malaga-urban-dataset-extract-99"
    ext = root / name
    images = ext / f"{name}_rectified_1024x768_Images"
    gps_t = T0 + np.arange(50.0)
    en = circle(SPEED * (gps_t - T0))
    lat = LAT0 + np.degrees(en[:, 1] / 6378137.0)
    lon = LON0 + np.degrees(en[:, 0] / (6378137.0 * np.cos(np.radians(LAT0))))
    lines = ["%  Time  Lat  Lon  Alt  fix  #sats  speed  dir"]
    lines += [f"{t:.6f} {a:.10f} {o:.10f} 60.0 1 8 4.0 0.0" for t, a, o in zip(gps_t, lat, lon,
                                                                            strict=True)]
    ext.mkdir(parents=True)
    (ext / f"{name}_all-sensors_GPS.txt").write_text("\n".join(lines) + "\n")
    img_t = np.concatenate([[T0 - 5.0], T0 + 0.5 + np.arange(49.0)])
    names = []
    for k, t in enumerate(img_t):
        for side in ("left", "right"):
            fname = f"img_CAMERA1_{t:.6f}_{side}.jpg"
            save(images / fname, photo(k % 7, 6, 8))
            if side == "left":
                names.append(fname)
    (ext / f"{name}_all-sensors_IMAGES.txt").write_text("\n".join(sorted(names)) + "\n")
    return names, img_t


def expected_pairs(img_t: np.ndarray, *, later: bool, spacing: float = 0.0) -> list[tuple[int,
                                                                                          int]]:
    """Brute force on the analytic loop: nearest earlier (later) view within 5 m after >= 100 m."""
    inside = img_t >= T0
    s = SPEED * (img_t - T0)
    pos = circle(s)
    order = sorted(np.flatnonzero(inside), key=lambda i: s[i] if later else -s[i])
    out, last = [], None
    for q in order:
        if last is not None and abs(s[q] - last) < spacing:
            continue
        best = None
        for r in np.flatnonzero(inside):
            travel = s[q] - s[r] if later else s[r] - s[q]
            d = float(np.hypot(*(pos[q] - pos[r])))
            if travel >= 100 and d <= 5 and (best is None or d < best[1] - 1e-6):
                best = (int(r), d)
        if best is not None:
            out.append((int(q), best[0]))
            last = s[q]
    return out


def test_malaga_loop_closures(tmp_path: Path) -> None:
    names, img_t = make_malaga(tmp_path)
    stem = [n[:-4] for n in names]
    root = tmp_path / "malaga-urban-dataset-extract-99"
    m = load_manifest(malaga.build_manifest(root, tmp_path / "malaga.json"))
    got = [(p.query.name, p.reference.name) for p in m.pairs]
    want = [(names[q], names[r]) for q, r in expected_pairs(img_t, later=True)]
    assert len(want) == 20 and got == want
    assert all(p.query.name.endswith("_left.jpg") for p in m.pairs)
    raw = json.loads((tmp_path / "malaga.json").read_text())["pairs"]
    assert raw[1]["id"] == stem[31]          # the query 30 s after image 1, same place
    assert raw[1]["place_distance_m"] < 0.05 and 110 < raw[1]["travel_m"] < 121
    assert raw[1]["time_gap_s"] == 30.0
    earlier = load_manifest(malaga.build_manifest(root, tmp_path / "e.json", query="earlier",
                                                  min_query_spacing=10.0))
    want_e = [(names[q], names[r]) for q, r in expected_pairs(img_t, later=False, spacing=10.0)]
    assert [(p.query.name, p.reference.name) for p in earlier.pairs] == want_e
    assert len(want_e) >= 5


def test_malaga_annotations(tmp_path: Path) -> None:
    names, _ = make_malaga(tmp_path)
    root = tmp_path / "malaga-urban-dataset-extract-99"
    ann = tmp_path / "changes.json"
    ann.write_text(json.dumps({names[35]: [[1, 1, 5, 4]]}))
    m = load_manifest(malaga.build_manifest(root, tmp_path / "a.json", annotations=ann))
    assert len(m) == 20
    assert m[names[35][:-4]].changes.tolist() == [[1, 1, 5, 4]]
    assert sum(len(p.changes) for p in m.pairs) == 1
    only = load_manifest(malaga.build_manifest(root, tmp_path / "o.json", annotations=ann,
                                               annotated_only=True))
    assert [p.id for p in only.pairs] == [names[35][:-4]]
    ann.write_text(json.dumps({"img_CAMERA1_1.0_left.jpg": []}))
    with pytest.raises(ValueError, match="annotations: image names not in"):
        malaga.build_manifest(root, tmp_path / "a.json", annotations=ann)
    with pytest.raises(ValueError, match="max_place_distance"):
        malaga.build_manifest(root, tmp_path / "a.json", max_place_distance=0)


def test_malaga_gps_header_and_jitter(tmp_path: Path) -> None:
    log = tmp_path / "x_GPS.txt"
    log.write_text("% Alt Lon Lat Time\n0 -4.4785 36.7147 10\n0 -4.4785 36.71471 11\n")
    track = malaga.read_gps(log)
    assert track.times.tolist() == [10.0, 11.0]
    assert track.east_north[1, 1] == pytest.approx(1.11, abs=0.01)   # 1e-5 deg of latitude
    # Jitter of 1 m around a point never reaches the 2 m step: no travel; a 3 m move counts.
    pts = np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [3, 0], [3.5, 0]], np.float64)
    assert malaga.travelled(pts, step=2.0).tolist() == [0, 0, 0, 0, 3, 3]
    assert malaga.travelled(pts, step=0.0)[1] == 1.0


def test_mask_files_of_hostile_pair_ids_stay_in_the_masks_folder(tmp_path: Path) -> None:
    from objchange.datasets.masks import mask_record

    save(tmp_path / "img" / "r.png", photo(1, 16, 64))
    save(tmp_path / "img" / "q.png", photo(2, 16, 64))
    save(tmp_path / "img" / "m.png", np.zeros((16, 64), np.uint8))
    change = np.zeros((16, 64), bool)
    change[2:5, 3:9] = True
    out = tmp_path / "sets" / "m.json"
    names = []
    for pid in ["../../../escape", str(tmp_path / "abs"), "a b", "a_b"]:
        rec = mask_record(pid, tmp_path / "img/r.png", tmp_path / "img/q.png", change,
                          tmp_path / "img/m.png", out=out)
        mask = (out.parent / rec["change_mask"]).resolve()
        assert mask.parent == (tmp_path / "sets" / "m_masks").resolve()
        names.append(mask.name)
    assert len(set(names)) == 4 and names[3] == "a_b.png"
    assert sorted(p.name for p in tmp_path.rglob("*.png") if "img" not in p.parts) == sorted(
        names)


def test_pcd_subset_names_with_spaces_give_distinct_safe_ids(tmp_path: Path) -> None:
    make_pcd(tmp_path / "pcd", original=False)
    (tmp_path / "pcd" / "GSV").rename(tmp_path / "pcd" / "G V")
    m = load_manifest(pcd.build_manifest(tmp_path / "pcd", tmp_path / "pcd.json"))
    ids = [p.id for p in m.pairs]
    assert ids[2:] == ["TSUNAMI-00000000", "TSUNAMI-00000001"]
    assert all(i.startswith("G_V-0000000") and len(i) > len("G_V-00000000") for i in ids[:2])
    assert len(set(ids)) == 4
