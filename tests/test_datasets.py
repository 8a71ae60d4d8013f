"""Data set loaders: each on a small fixture built in its real on-disk layout."""

from __future__ import annotations

import json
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


# ---------------------------------------------------------------- VL-CMU-CD


def make_vl_cmu_cd(root: Path) -> None:
    for seq, n in (("000", 2), ("001", 1)):
        for k in range(n):
            save(root / "raw" / seq / "RGB" / f"1_{k:02d}.png", photo(k))
            save(root / "raw" / seq / "RGB" / f"2_{k:02d}.png", photo(k + 10))
            gt = np.zeros((24, 32, 3), np.uint8)
            gt[2:6, 3:9] = (0, 0, 142)     # a "vehicle" coloured blob
            gt[20, 30] = (220, 20, 60)     # a 1-pixel speck
            save(root / "raw" / seq / "GT" / f"gt{k:02d}.png", gt)


def test_vl_cmu_cd_layout(tmp_path: Path) -> None:
    root = tmp_path / "VL-CMU-CD"
    make_vl_cmu_cd(root)
    out = vl_cmu_cd.build_manifest(root, tmp_path / "out" / "vl.json", min_area=2)
    m = load_manifest(out)
    assert [p.id for p in m.pairs] == ["raw-000-00", "raw-000-01", "raw-001-00"]
    first = m.pairs[0]
    assert first.reference == (root / "raw/000/RGB/1_00.png").resolve()
    assert first.query == (root / "raw/000/RGB/2_00.png").resolve()
    assert first.changes.tolist() == [[3, 2, 9, 6]]
    assert first.change_mask is not None
    written = read_binary(first.change_mask)
    assert written.sum() == 4 * 6 + 1 and written[20, 30]
    raw = json.loads(out.read_text())["pairs"][0]
    assert raw["reference"] == "../VL-CMU-CD/raw/000/RGB/1_00.png"
    assert raw["change_mask"] == "vl_masks/raw-000-00.png"


def test_vl_cmu_cd_missing_partner_names_file(tmp_path: Path) -> None:
    make_vl_cmu_cd(tmp_path / "d")
    (tmp_path / "d/raw/001/RGB/2_00.png").unlink()
    with pytest.raises(FileNotFoundError, match="2_00"):
        vl_cmu_cd.build_manifest(tmp_path / "d", tmp_path / "m.json")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="RGB/ and GT/"):
        vl_cmu_cd.build_manifest(tmp_path / "empty", tmp_path / "m.json")


# ---------------------------------------------------------------- PCD


def make_pcd(root: Path) -> None:
    for subset in ("TSUNAMI", "GSV"):
        for k in range(2):
            stem = f"{k:08d}"
            save(root / subset / "t0" / f"{stem}.jpg", photo(k, 16, 64))
            save(root / subset / "t1" / f"{stem}.jpg", photo(k + 5, 16, 64))
            mask = np.full((16, 64), 255, np.uint8)
            mask[4:10, 10 + k:20] = 0      # change drawn in black
            save(root / subset / "mask" / f"{stem}.png", mask)


def test_pcd_black_change_masks(tmp_path: Path) -> None:
    make_pcd(tmp_path / "pcd")
    out = pcd.build_manifest(tmp_path / "pcd", tmp_path / "pcd.json")
    m = load_manifest(out)
    assert [p.id for p in m.pairs] == ["GSV-00000000", "GSV-00000001", "TSUNAMI-00000000",
                                       "TSUNAMI-00000001"]
    p = m["TSUNAMI-00000001"]
    assert p.reference.parent.name == "t0" and p.query.parent.name == "t1"
    assert p.changes.tolist() == [[11, 4, 20, 10]]
    assert p.change_mask is not None
    assert read_binary(p.change_mask).sum() == 6 * 9
    white = load_manifest(pcd.build_manifest(tmp_path / "pcd" / "GSV", tmp_path / "w.json",
                                             change_value="white"))
    assert white.pairs[0].id == "GSV-00000000"
    assert white.pairs[0].changes.shape[0] >= 1
    assert white.pairs[0].change_mask is not None
    assert read_binary(white.pairs[0].change_mask).sum() == 16 * 64 - 6 * 10
    with pytest.raises(ValueError, match="change_value"):
        pcd.build_manifest(tmp_path / "pcd", tmp_path / "x.json",
                           change_value="gray")  # type: ignore[arg-type]


# ---------------------------------------------------------------- CDnet


def make_cdnet(root: Path) -> Path:
    video = root / "baseline" / "highway"
    (video).mkdir(parents=True)
    (video / "temporalROI.txt").write_text("3 9\n")
    for n in range(1, 11):
        save(video / "input" / f"in{n:06d}.jpg", photo(n))
        gt = np.zeros((24, 32), np.uint8)
        gt[:, :2] = 85                       # outside the ROI
        if n in (1, 2):
            gt[5:9, 5:9] = 255               # before the temporal ROI: ignored
        if n == 4:
            gt[1:3, 20:22] = 170             # unknown only: not a query
        if n in (5, 7, 8):
            gt[10:15, 10 + n:14 + n] = 255   # motion
            gt[16:18, 10 + n:14 + n] = 50    # its shadow: no change
        if n == 8:
            gt[0, 31] = 255                  # a 1-pixel speck
        if n == 6:
            gt[3:5, 3:5] = 50                # shadow only
        save(video / "groundtruth" / f"gt{n:06d}.png", gt)
    return video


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
    assert p8.change_mask is not None
    assert read_binary(p8.change_mask).sum() == 5 * 4 + 1
    fixed = load_manifest(cdnet.build_manifest(tmp_path / "dataset", tmp_path / "f.json",
                                               reference_frame=6, frame_step=2))
    assert [p.id for p in fixed.pairs] == ["baseline-highway-000005",
                                           "baseline-highway-000007"]
    assert fixed.pairs[0].reference.name == "in000006.jpg"
    with pytest.raises(ValueError, match="videos"):
        cdnet.build_manifest(tmp_path / "dataset", tmp_path / "v.json", videos=["office"])
    with pytest.raises(FileNotFoundError, match="reference_frame"):
        cdnet.build_manifest(tmp_path / "dataset", tmp_path / "v.json", reference_frame=99)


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
