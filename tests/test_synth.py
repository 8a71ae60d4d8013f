"""The real-image benchmark generator: real Penn-Fudan cut-outs (and ellipses made by hand, for the
fast layer) on small backgrounds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.cli import main
from objchange.datasets import synth
from objchange.io.manifest import load_manifest, pair_record, write_manifest

OPTIONS = synth.SynthOptions(new_objects=(2, 2), distractors=(2, 2), min_height=20)


@pytest.fixture(scope="module")
def penn_fudan(shared_dir: Path) -> Path:
    return shared_dir / "data" / "PennFudanPed"


def synthetic_cutout(height: int, width: int, seed: int) -> synth.Cutout:
    """A pedestrian-sized object made by hand: an ellipse touching its crop's four borders,
    in noisy colours."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width]
    mask = ((2 * x + 1 - width) / width) ** 2 + ((2 * y + 1 - height) / height) ** 2 <= 1
    image = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    return synth.Cutout(image, mask, f"ellipse{seed}")


@pytest.fixture(scope="module", params=["synthetic",
                                        pytest.param("penn-fudan", marks=pytest.mark.shared)])
def cutouts(request: pytest.FixtureRequest) -> list[synth.Cutout]:
    """Two cut-outs: ellipses made by hand, or real Penn-Fudan pedestrians (../shared)."""
    if request.param == "synthetic":
        return [synthetic_cutout(279, 157, 1), synthetic_cutout(180, 70, 2)]
    penn_fudan: Path = request.getfixturevalue("penn_fudan")
    return synth.load_penn_fudan(penn_fudan, names=["FudanPed00001", "PennPed00010"])


def background(seed: int, h: int = 120, w: int = 200) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    base = np.stack([x * 255 // w, y * 255 // h, (x + y) * 255 // (w + h)], -1)
    return np.clip(base + rng.integers(-20, 21, (h, w, 3)), 0, 255).astype(np.uint8)


def changed(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    return (before != after).any(axis=2)


def inside_any(shape: tuple[int, ...], boxes: np.ndarray) -> np.ndarray:
    out = np.zeros(shape[:2], bool)
    for x1, y1, x2, y2 in boxes.astype(int):
        out[y1:y2, x1:x2] = True
    return out


def test_added_object_list_and_skips(penn_fudan: Path) -> None:
    added = synth.read_added_objects(penn_fudan / "added-object-list.txt")
    assert ("FudanPed00004.png", 2) in added and ("PennPed00001.png", 5) in added
    kept = synth.load_penn_fudan(penn_fudan, names=["FudanPed00004"])
    assert [c.name for c in kept] == ["FudanPed00004.png#1"]
    every = synth.load_penn_fudan(penn_fudan, names=["FudanPed00004"], skip_added=False,
                                  min_height=1)
    assert [c.name for c in every] == ["FudanPed00004.png#1", "FudanPed00004.png#2"]
    cut = kept[0]
    # The annotation box of pedestrian 1 is (168, 60) - (324, 338), 1-based inclusive.
    assert cut.mask.shape == (338 - 60 + 1, 324 - 168 + 1)
    assert cut.mask[0].any() and cut.mask[-1].any() and cut.mask[:, 0].any()


def test_ground_plane_scale_rule_hand_worked() -> None:
    plane = synth.GroundPlane(horizon_y=100.0)
    # 1.7 / 1.65 * (265 - 100) = 1.7 * 100 = 170.
    assert plane.height_at(265.0) == pytest.approx(170.0)
    assert plane.foot_for(170.0) == pytest.approx(265.0)
    assert plane.height_at(90.0) == 0.0
    # KITTI: f = 720 px, a 1.7 m person 10 m away stands 122.4 px tall with the foot 118.8 px
    # below the horizon.
    assert plane.height_at(100 + 720 * 1.65 / 10) == pytest.approx(720 * 1.7 / 10)


def test_feathering_stays_inside_the_mask(cutouts: list[synth.Cutout]) -> None:
    hard_colour, hard = synth.scaled_cutout(cutouts[0], 60, feather=0.0)
    soft_colour, soft = synth.scaled_cutout(cutouts[0], 60, feather=2.0)
    assert hard.shape[0] == 60 and set(np.unique(hard).tolist()) == {0.0, 1.0}
    np.testing.assert_array_equal(soft > 0, hard > 0)
    assert ((soft > 0) & (soft < 0.9)).any() and soft.max() > 0.95
    np.testing.assert_array_equal(soft_colour, hard_colour)
    _, flipped = synth.scaled_cutout(cutouts[0], 60, feather=0.0, flip=True)
    np.testing.assert_array_equal(flipped, hard[:, ::-1])


def test_pasted_objects_follow_the_scale_rule(cutouts: list[synth.Cutout]) -> None:
    bg = background(0)
    pair = synth.synthesize_pair(bg, bg, cutouts, rng=np.random.default_rng(3), options=OPTIONS)
    assert len(pair.objects) == 4
    for obj in pair.objects:
        _, y1, _, y2 = obj["query_box"]
        assert abs(y2 - obj["foot_y"]) <= 1.0
        assert abs((y2 - y1) - synth.KITTI_PERSON_RATIO * (y2 - 60.0)) <= 2.0


def test_changes_only_inside_boxes_and_distractors_identical(
    cutouts: list[synth.Cutout],
) -> None:
    ref_bg, qry_bg = background(1), background(1)
    pair = synth.synthesize_pair(ref_bg, qry_bg, cutouts, rng=np.random.default_rng(0),
                                 options=OPTIONS)
    h, w = qry_bg.shape[:2]
    assert len(pair.changes) == 2 and len(pair.distractors_query) == 2
    for box in np.concatenate([pair.changes, pair.distractors_query]):
        assert 0 <= box[0] < box[2] <= w and 0 <= box[1] < box[3] <= h
    q_changed = changed(qry_bg, pair.query)
    allowed_q = inside_any(qry_bg.shape, np.concatenate([pair.changes, pair.distractors_query]))
    assert q_changed.any() and not (q_changed & ~allowed_q).any()
    r_changed = changed(ref_bg, pair.reference)
    assert r_changed.any() and not (r_changed & ~inside_any(ref_bg.shape,
                                                            pair.distractors_reference)).any()
    # Each change box is tight: every side touches a changed pixel.
    for x1, y1, x2, y2 in pair.changes.astype(int):
        region = changed(qry_bg[y1:y2, x1:x2], pair.query[y1:y2, x1:x2])
        assert region[0].any() and region[-1].any() and region[:, 0].any() and region[:, -1].any()
    # New objects are absent from the reference; distractors are the same in both views.
    assert not inside_any(ref_bg.shape, pair.changes)[r_changed].any()
    for (a1, b1, a2, b2), (c1, d1, c2, d2) in zip(pair.distractors_reference.astype(int),
                                                  pair.distractors_query.astype(int),
                                                  strict=True):
        np.testing.assert_array_equal(pair.reference[b1:b2, a1:a2], pair.query[d1:d2, c1:c2])


def test_stereo_disparity_shift_on_gray_background(cutouts: list[synth.Cutout]) -> None:
    flat = np.full((120, 200, 3), 100, np.uint8)
    options = synth.SynthOptions(new_objects=(1, 1), distractors=(2, 2), min_height=20)
    pair = synth.synthesize_pair(flat, flat, cutouts, rng=np.random.default_rng(5),
                                 options=options, disparity_ratio=synth.KITTI_DISPARITY_RATIO)
    assert len(pair.distractors_reference) == 2
    for obj, r, q in zip([o for o in pair.objects if o["kind"] == "distractor"],
                         pair.distractors_reference, pair.distractors_query, strict=True):
        shift = round(synth.KITTI_DISPARITY_RATIO * (obj["foot_y"] - 60.0))
        assert shift > 0
        np.testing.assert_array_equal(q, r - np.array([shift, 0, shift, 0], np.float32))
    # Cut-outs are made gray in a gray background.
    assert synth.is_gray(pair.query) and synth.is_gray(pair.reference)


def test_seeded_and_deterministic(cutouts: list[synth.Cutout]) -> None:
    bg_r, bg_q = background(2), background(3)

    def make(seed: int) -> synth.SynthPair:
        return synth.synthesize_pair(bg_r, bg_q, cutouts, rng=np.random.default_rng(seed),
                                     options=OPTIONS)

    a, b, c = make(11), make(11), make(12)
    np.testing.assert_array_equal(a.query, b.query)
    np.testing.assert_array_equal(a.reference, b.reference)
    np.testing.assert_array_equal(a.changes, b.changes)
    assert not np.array_equal(a.query, c.query)


def test_too_small_background_is_an_error(cutouts: list[synth.Cutout]) -> None:
    tiny = background(0, 40, 60)
    with pytest.raises(ValueError, match="min_height"):
        synth.synthesize_pair(tiny, tiny, cutouts, rng=np.random.default_rng(0),
                              options=synth.SynthOptions(min_height=48))
    with pytest.raises(ValueError, match="new_objects"):
        synth.SynthOptions(new_objects=(0, 1))


def write_backgrounds(tmp_path: Path) -> list[synth.Background]:
    out = []
    for i in range(2):
        ref = tmp_path / "bg" / f"{i}_l.png"
        qry = tmp_path / "bg" / f"{i}_r.png"
        ref.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(background(10 + i)).save(ref)
        Image.fromarray(background(10 + i)).save(qry)
        out.append(synth.Background(f"pair{i}", ref, qry, horizon_y=55.0))
    return out


def test_build_benchmark_writes_a_valid_deterministic_manifest(
    tmp_path: Path, cutouts: list[synth.Cutout],
) -> None:
    bgs = write_backgrounds(tmp_path)
    m1 = synth.build_benchmark(bgs, cutouts, tmp_path / "b1", seed=4, options=OPTIONS)
    m2 = synth.build_benchmark(bgs, cutouts, tmp_path / "b2", seed=4, options=OPTIONS)
    manifest = load_manifest(m1)
    assert [p.id for p in manifest.pairs] == ["pair0", "pair1"]
    for p in manifest.pairs:
        assert len(p.changes) == 2
        assert len(p.extra["distractors"]) == 2
        assert p.query.read_bytes() == (tmp_path / "b2" / "images" / p.query.name).read_bytes()
    raw = json.loads(m1.read_text())["pairs"][0]
    assert raw["query"] == "images/pair0_query.png"
    assert raw["background"]["reference"] == "../bg/0_l.png"
    assert m1.read_text() == m2.read_text()


def test_cli_synth(tmp_path: Path, penn_fudan: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bgs = write_backgrounds(tmp_path)
    manifest = tmp_path / "backgrounds.json"
    write_manifest(manifest, [pair_record(b.id, b.reference, b.query, [], base=tmp_path,
                                          horizon_y=55.0) for b in bgs[:1]])
    code = main(["synth", str(manifest), "--objects", str(penn_fudan), "--out",
                 str(tmp_path / "out"), "--min-height", "20", "--new", "1", "1"])
    assert code == 0
    assert "1 pairs, 1 new objects" in capsys.readouterr().out
    assert len(load_manifest(tmp_path / "out" / "manifest.json").pairs[0].changes) == 1


def test_build_benchmark_keeps_hostile_ids_inside_out(
    tmp_path: Path, cutouts: list[synth.Cutout],
) -> None:
    bgs = write_backgrounds(tmp_path / "deep" / "er")
    hostile = [synth.Background(pid, b.reference, b.query, horizon_y=55.0)
               for pid, b in zip(["../../escape", str(tmp_path / "abs")], bgs, strict=True)]
    out = tmp_path / "deep" / "er" / "out"
    manifest = load_manifest(synth.build_benchmark(hostile, cutouts, out, seed=1,
                                                   options=OPTIONS))
    assert [p.id for p in manifest.pairs] == ["../../escape", str(tmp_path / "abs")]
    written = sorted(p for p in tmp_path.rglob("*.png") if "bg" not in p.parts)
    assert written and all(p.parent == out / "images" for p in written)
    assert {p.query for p in manifest.pairs} <= set(written)


@pytest.mark.parametrize(("flags", "message"), [
    (["--seed", "-1"], "--seed: expected a non-negative integer, got -1"),
    (["--new", "100000", "100000"],
     "--new: expected MIN MAX with 1 <= MIN <= MAX <= 100, got 100000 100000"),
    (["--distractors", "0", "101"],
     "--distractors: expected MIN MAX with 0 <= MIN <= MAX <= 100, got 0 101"),
    (["--feather", "1e9"], "--feather: expected a sigma in [0, 64] pixels, got 1e+09"),
    (["--feather", "nan"], "--feather: expected a sigma in [0, 64] pixels, got nan"),
])
def test_cli_synth_bounds_seed_counts_and_feather_before_any_work(
        tmp_path: Path, penn_fudan: Path, capsys: pytest.CaptureFixture[str],
        flags: list[str], message: str) -> None:
    bgs = write_backgrounds(tmp_path)
    manifest = tmp_path / "backgrounds.json"
    write_manifest(manifest, [pair_record(b.id, b.reference, b.query, [], base=tmp_path,
                                          horizon_y=55.0) for b in bgs[:1]])
    code = main(["synth", str(manifest), "--objects", str(penn_fudan), "--out",
                 str(tmp_path / "out"), "--min-height", "20", *flags])
    assert code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line == f"objchange synth: error: {message}"
    assert not (tmp_path / "out").exists()


def test_library_bounds_name_the_parameters(tmp_path: Path, cutouts: list[synth.Cutout]) -> None:
    with pytest.raises(ValueError, match=r"^new_objects: expected 1 <= min <= max <= 100, got"):
        synth.SynthOptions(new_objects=(1, 101))
    with pytest.raises(ValueError, match=r"^feather: expected a sigma in \[0, 64\] pixels"):
        synth.SynthOptions(feather=1e9)
    with pytest.raises(ValueError, match=r"^feather: expected a sigma in \[0, 64\] pixels"):
        synth.scaled_cutout(cutouts[0], 60, feather=65.0)
    with pytest.raises(ValueError, match=r"^seed: expected a non-negative integer, got -1"):
        synth.build_benchmark(write_backgrounds(tmp_path), cutouts, tmp_path / "o", seed=-1)
    assert not (tmp_path / "o").exists()
