"""Drive mode on real data: a reference map from KITTI's left camera, a drive from its right camera
(0.54 m to the right, positions with 1 m of seeded noise, Penn-Fudan pedestrians pasted into some
frames), run through ``objchange index --positions`` and ``objchange drive``.

The point-wise method (LCF only) keeps the test short and already ranks the pedestrian frames
first; the working size is the default 1024. On all 102 KITTI frames (``benchmarks/
bench_drive.py``, pedestrians in every 4th frame) the right reference was chosen for 100 % of the
frames with positions and 100 % by descriptor alone at 1024 (96.1 % and 96.1 % at 512), so the
floors asserted here are those measured on this subset: every frame.
"""

from __future__ import annotations

import csv
import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from faults import read_only
from kitti_drive import DriveScene, build_scene
from objchange.changes import ChangeObject, Changes
from objchange.cli import main
from objchange.drive import Drive, Position, read_positions
from objchange.io.store import ReferenceStore

METHOD = "pointwise"
REFERENCE_FRAMES = {1: range(0, 16), 2: range(0, 3)}
QUERY_FRAMES = [(1, f) for f in range(1, 16, 2)]
PEDESTRIAN_FRAMES = ((1, 5), (1, 9), (1, 13))
#: Floor of the descriptor-only accuracy, as measured on these frames (all 8 right; see the
#: module docstring for the 102-frame figures).
DESCRIPTOR_ONLY_FLOOR = 1.0


@pytest.fixture(scope="module")
def scene(real_models: None, tmp_path_factory: pytest.TempPathFactory, shared_dir: Path
          ) -> tuple[DriveScene, Path]:
    root = tmp_path_factory.mktemp("drive")
    s = build_scene(shared_dir, root, reference_frames=REFERENCE_FRAMES,
                    query_frames=QUERY_FRAMES, pedestrian_frames=PEDESTRIAN_FRAMES,
                    far_frame=10)
    db = root / "refs.sqlite"
    code = main(["index", *map(str, s.references), "--db", str(db), "--positions",
                 str(s.reference_csv), "--methods", METHOD, "--quiet"])
    assert code == 0
    return s, db


def drive_args(s: DriveScene, db: Path, out: Path, *extra: str) -> list[str]:
    return ["drive", *map(str, s.queries), "--db", str(db), "--out", str(out),
            "--method", METHOD, "--quiet", *extra]


def test_index_stores_positions_and_descriptors(scene: tuple[DriveScene, Path]) -> None:
    s, db = scene
    with sqlite3.connect(db) as con:
        rows = con.execute("SELECT path, kind, c1, c2, heading FROM refmap_images "
                           "ORDER BY created").fetchall()
        (descriptors,) = con.execute("SELECT COUNT(*) FROM refmap_descriptors").fetchone()
    assert [r[0] for r in rows] == [str(p) for p in s.references]
    assert {r[1] for r in rows} == {"xy"} and descriptors == len(s.references)
    with s.reference_csv.open() as fh:
        expected = [(float(r["x"]), float(r["y"]), float(r["heading"]))
                    for r in csv.DictReader(fh)]
    np.testing.assert_allclose([r[2:] for r in rows], expected)


def test_drive_with_positions(scene: tuple[DriveScene, Path], tmp_path: Path) -> None:
    s, db = scene
    out = tmp_path / "out"
    assert main(drive_args(s, db, out, "--positions", str(s.query_csv))) == 0
    frames = json.loads((out / "drive.json").read_text())["frames"]
    by_query = {f["query"]: f for f in frames}
    assert list(by_query) != [str(q) for q in s.queries]      # ranked, not in drive order
    matched = [(by_query[str(q)]["reference"], t) for q, t in zip(s.queries, s.truth, strict=True)
               if t is not None]
    accuracy = np.mean([got == t for got, t in matched])
    assert accuracy >= 0.95, matched
    # The far frame is skipped with its reason, never paired; it ranks last.
    far = by_query[str(s.queries[-1])]
    assert far["reference"] is None and far["max_loc"] is None and frames[-1] is far
    assert far["skipped"].startswith("no reference within 20 m (the nearest is")
    assert not (out / far["frame"] / "result.json").exists()
    # The pedestrian frames rank above every other frame.
    ranked = [f["query"] for f in frames if f["skipped"] is None]
    pedestrians = {str(q) for q, p in zip(s.queries, s.pedestrian, strict=True) if p}
    assert set(ranked[:len(pedestrians)]) == pedestrians, [
        (f["query"][-10:], f["max_loc"]) for f in frames]
    for f in frames[:-1]:
        assert f["distance_m"] < 5 and 0 < f["similarity"] <= 1 and f["objects"]
        assert {"result.json", "loc.npy", "panel.png", "overlay.png", "frame.json"} <= {
            p.name for p in (out / f["frame"]).iterdir()}
    with (out / "drive.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["query"] for r in rows] == [f["query"] for f in frames]
    assert rows[-1]["reference"] == "" and rows[-1]["skipped"] == far["skipped"]
    page = (out / "index.html").read_text()
    assert page.index(f"{frames[0]['frame']}/panel.png") < page.index(
        f"{frames[1]['frame']}/panel.png")
    assert not list(out.rglob("*.tmp"))

    # Resumed: frames already done are not processed again; a changed setting redoes them.
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/frame.json")}
    assert main(drive_args(s, db, out, "--positions", str(s.query_csv))) == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/frame.json")} == stamps
    assert json.loads((out / "drive.json").read_text())["frames"] == frames
    assert main(drive_args(s, db, out, "--positions", str(s.query_csv), "--radius", "0.01")) == 0
    again = json.loads((out / "drive.json").read_text())["frames"]
    assert all(f["skipped"] is not None for f in again)
    # The detection files of the earlier, matched run are gone: only what objchange wrote.
    assert {p.name for p in out.glob("*/*")} == {"frame.json"}


def test_descriptor_only_and_live_api(scene: tuple[DriveScene, Path]) -> None:
    s, db = scene
    with ReferenceStore(db, create=False) as store:
        before = len(store)
        drive = Drive(store, method=METHOD)
        matches = [drive.match(q) for q in s.queries[:-1]]
        assert all(m.distance_m is None and m.candidates == len(s.references) for m in matches)
        accuracy = np.mean([m.reference == t for m, t in zip(matches, s.truth, strict=False)])
        assert accuracy >= DESCRIPTOR_ONLY_FLOOR, [m.reference for m in matches]
        # A live frame: matched by position, compared, nothing of the query stored.
        frame = drive.process(s.queries[2], read_positions(s.query_csv, s.queries)[2])
        assert frame.result is not None and frame.match.reference is not None
        assert frame.max_loc == pytest.approx(float(frame.result.loc.max()))
        far = drive.match(s.queries[0], Position.xy(5000.0, 0.0))
        assert far.skipped is not None and far.reference is None
        assert len(store) == before


def test_store_without_positions_and_kind_mismatch(scene: tuple[DriveScene, Path],
                                                   tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    s, db = scene
    plain = tmp_path / "plain.sqlite"
    assert main(["index", str(s.references[0]), "--db", str(plain), "--methods", METHOD,
                 "--quiet"]) == 0
    capsys.readouterr()
    assert main(drive_args(s, plain, tmp_path / "o", "--positions", str(s.query_csv))) == 2
    err = capsys.readouterr().err
    assert "--positions: expected a store with reference positions" in err
    assert err.count("\n") == 1
    # Lat/lon positions into a store of x, y ones: refused before any work.
    ll = tmp_path / "ll.csv"
    ll.write_text(f"image,lat,lon\n{s.references[0]},48.0,11.0\n")
    assert main(["index", str(s.references[0]), "--db", str(db), "--positions", str(ll),
                 "--methods", METHOD, "--quiet"]) == 2
    assert "expected x,y positions like those in" in capsys.readouterr().err
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT COUNT(*) FROM refmap_images WHERE kind = 'latlon'"
                           ).fetchone() == (0,)
    # References indexed at another working size are not served as these.
    assert main(drive_args(s, db, tmp_path / "o", "--long-side", "512")) == 2
    assert "none indexed with these models" in capsys.readouterr().err


def test_empty_and_missing_store(scene: tuple[DriveScene, Path], tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    s, _ = scene
    empty = tmp_path / "empty.sqlite"
    ReferenceStore(empty).close()
    assert main(drive_args(s, empty, tmp_path / "o")) == 2
    assert "holds none; index them first" in capsys.readouterr().err
    assert main(drive_args(s, tmp_path / "none.sqlite", tmp_path / "o")) == 2
    assert "no such store" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_bad_csv_exits_2_naming_the_line(scene: tuple[DriveScene, Path], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    s, db = scene
    bad = tmp_path / "refs.csv"
    bad.write_text(f"image,x,y\n{s.references[0]},1,2\n{s.references[1]},1,oops\n")
    assert main(["index", *map(str, s.references[:2]), "--db", str(tmp_path / "n.sqlite"),
                 "--positions", str(bad)]) == 2
    assert "line 3: expected a number for y, got 'oops'" in capsys.readouterr().err
    assert not (tmp_path / "n.sqlite").exists()
    assert main(drive_args(s, db, tmp_path / "o", "--positions", str(s.reference_csv))) == 2
    assert f"got none for {s.queries[0]}" in capsys.readouterr().err
    missing = tmp_path / "q.csv"
    missing.write_text(f"image,x,y\n{s.queries[0]},1,2\nnot-there.png,1,2\n")
    assert main(["drive", str(s.queries[0]), "--db", str(db), "--out", str(tmp_path / "o"),
                 "--positions", str(missing)]) == 2
    assert "line 3: no such image file: 'not-there.png'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_read_only_store_serves_a_drive(scene: tuple[DriveScene, Path], tmp_path: Path) -> None:
    s, db = scene
    folder = tmp_path / "ro"
    folder.mkdir()
    copy = folder / "refs.sqlite"
    shutil.copyfile(db, copy)
    queries = [s.queries[0], s.queries[-1]]
    out = tmp_path / "out"
    with read_only(copy, folder):
        assert main(["drive", *map(str, queries), "--db", str(copy), "--out", str(out),
                     "--positions", str(s.query_csv), "--method", METHOD, "--quiet"]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["refs.sqlite"]
    frames = json.loads((out / "drive.json").read_text())["frames"]
    assert [f["reference"] for f in frames] == [s.truth[0], None]


def test_live_map_grows_with_add_reference(scene: tuple[DriveScene, Path],
                                           tmp_path: Path) -> None:
    s, db = scene
    copy = tmp_path / "refs.sqlite"
    shutil.copyfile(db, copy)
    query, position = s.queries[1], read_positions(s.query_csv, s.queries)[1]
    with ReferenceStore(copy, create=False) as store:
        drive = Drive(store, method=METHOD)
        assert drive.match(query, position).reference == s.truth[1]
        assert drive.add_reference(query, position) is True
        assert drive.add_reference(query, position) is False
        assert len(drive.references) == len(s.references) + 1
        m = drive.match(query, position)
        assert (m.reference, m.distance_m) == (str(query), 0.0)
        assert m.similarity == pytest.approx(1.0, abs=1e-5)
    with ReferenceStore(copy, create=False) as store:
        assert Drive(store, method=METHOD).references.paths[-1] == str(query)


def test_drive_page_in_a_browser(scene: tuple[DriveScene, Path], tmp_path: Path) -> None:
    """index.html of a drive of three frames (a pedestrian frame, another, one too far: skipped)
    in headless Chromium: every panel loads, no console error, each frame's change objects
    listed (one frame's hand-made ones, kept in its frame.json, and any the method made)."""
    from browser import open_page

    s, db = scene
    out = tmp_path / "out"
    args = ["drive", *map(str, [s.queries[1], s.queries[2], s.queries[-1]]), "--db", str(db),
            "--out", str(out), "--positions", str(s.query_csv), "--method", METHOD, "--quiet"]
    assert main(args) == 0
    frames = json.loads((out / "drive.json").read_text())["frames"]
    pedestrian = next(f for f in frames if f["query"] == str(s.queries[2]))
    saved = json.loads((out / pedestrian["frame"] / "frame.json").read_text())
    saved["record"]["changes"] = Changes((ChangeObject(
        (500.0, 120.0, 560.0, 300.0), "appeared", "query", "person", 0.91),), 0.9, 0.5).to_json()
    (out / pedestrian["frame"] / "frame.json").write_text(json.dumps(saved))
    assert main(args) == 0  # resumed: the page is written again from the frames' records
    page = open_page((out / "index.html").as_uri())
    assert page.errors == []
    assert len(page.images) == 2 and all(width > 0 for _, width in page.images), page.images
    assert "changed (score 0.90 >= 0.50), 1 change object" in page.text
    frames = json.loads((out / "drive.json").read_text())["frames"]
    listed = [ChangeObject(tuple(o["box"]), o["kind"], o["image"], o["label"], o["score"])
              for f in frames for o in (f.get("changes") or {}).get("objects", [])]
    assert "new person 0.91" in [o.caption for o in listed]
    for obj in listed:
        assert obj.caption in page.text
