"""Positions CSV, distances, headings, descriptor, and reference choice (pure, no models)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from objchange.core.integral import FeatureMap
from objchange.drive.descriptor import global_descriptor
from objchange.drive.matching import Match, MatchOptions, choose_reference, find_candidates
from objchange.drive.positions import (
    EARTH_RADIUS_M,
    Position,
    distances_m,
    heading_difference,
    read_positions,
)
from objchange.drive.refmap import References


def images(tmp_path: Path, *names: str) -> list[Path]:
    paths = []
    for name in names:
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"")
        paths.append(p)
    return paths


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "pos.csv"
    path.write_text(text, encoding="utf-8")
    return path


def test_reads_xy_and_latlon_rows_in_image_order(tmp_path: Path) -> None:
    a, b = images(tmp_path, "a.png", "sub/b.png")
    got = read_positions(write(tmp_path, "Image, X ,y,heading,note\nsub/b.png,1,2,,x\n"
                                         "a.png,-3.5,4e1,350,y\n"), [a, b])
    assert got == [Position.xy(-3.5, 40.0, 350.0), Position.xy(1.0, 2.0)]
    got = read_positions(write(tmp_path, "lat,lon,image\n48.1,11.5,a.png\n\n-33,151,sub/b.png\n"),
                         [a, b])
    assert got == [Position.latlon(48.1, 11.5), Position.latlon(-33.0, 151.0)]
    # Rows of other existing images are ignored (the CSV may cover a longer drive).
    assert read_positions(write(tmp_path, "image,x,y\na.png,1,2\nsub/b.png,3,4\n"), [a]) == [
        Position.xy(1, 2)]


@pytest.mark.parametrize(("text", "message"), [
    ("", "empty file"),
    ("image,x\na.png,1\n", "no 'y' column"),
    ("name,x,y\na.png,1,2\n", "columns"),
    ("image,heading\na.png,1\n", "columns"),
    ("image,x,y\na.png,1,2\n,3,4\n", "line 3: expected an image path"),
    ("image,x,y\na.png,1,2\nc.png,3,4\n", "line 3: no such image file: 'c.png'"),
    ("image,x,y\na.png,1,2\nb.png,zwei,4\n", "line 3: expected a number for x, got 'zwei'"),
    ("image,x,y\na.png,1,nan\n", "line 2: expected a finite number for y"),
    ("image,x,y\na.png,1,\n", "line 2: expected a number for y, got nothing"),
    ("image,x,y,heading\na.png,1,2,north\n", "line 2: expected a number for heading"),
    ("image,x,y,lat,lon\na.png,1,2,,\nb.png,,,48,11\n", "line 3: expected x,y like line 2, "
     "got lat,lon (mixed coordinate kinds)"),
    ("image,x,y,lat,lon\na.png,1,2,48,11\n", "line 2: expected either x,y or lat,lon, got both"),
    ("image,lat,lon\na.png,91,0\n", "line 2: lat, lon: expected latitude in [-90, 90]"),
    ("image,x,y\na.png,1,2\na.png,3,4\n", "line 3: image 'a.png' already has a row (line 2)"),
    ("image,x,y\na.png,1,2,3\n", "line 2: expected 3 fields, got 4"),
    ("image,x,y\na.png,1,2\n", "got none for"),
    ("image,x,x,y\na.png,1,2,3\n", "column 'x' appears twice"),
])
def test_bad_csv_names_the_line(tmp_path: Path, text: str, message: str) -> None:
    paths = images(tmp_path, "a.png", "b.png")
    with pytest.raises(ValueError, match=r"^positions: ") as info:
        read_positions(write(tmp_path, text), paths)
    assert message in str(info.value)


def test_missing_and_binary_csv(tmp_path: Path) -> None:
    paths = images(tmp_path, "a.png")
    with pytest.raises(FileNotFoundError, match="positions: no such file"):
        read_positions(tmp_path / "none.csv", paths)
    bad = tmp_path / "pos.csv"
    bad.write_bytes(b"image,x,y\n\xff\xfe,1,2\n")
    with pytest.raises(ValueError, match="not UTF-8"):
        read_positions(bad, paths)


def test_haversine_against_hand_worked_distances() -> None:
    # One degree of latitude along a meridian, and a quarter of the equator.
    arc = math.pi / 180 * EARTH_RADIUS_M
    d = distances_m(Position.latlon(10.0, 20.0),
                    np.array([[11.0, 20.0], [10.0, 20.0], [-10.0, 20.0]]))
    np.testing.assert_allclose(d, [arc, 0.0, 20 * arc], rtol=1e-12, atol=1e-6)
    quarter = distances_m(Position.latlon(0.0, 0.0), np.array([[0.0, 90.0], [0.0, -180.0]]))
    np.testing.assert_allclose(quarter, [math.pi / 2 * EARTH_RADIUS_M, math.pi * EARTH_RADIUS_M])
    np.testing.assert_allclose(distances_m(Position.xy(1, 2), np.array([[4.0, 6.0]])), [5.0])


def test_heading_difference_wraps() -> None:
    np.testing.assert_allclose(heading_difference(np.array([350.0, 10.0, -170.0, 90.0, 720.0]),
                                                  np.array([10.0, 350.0, 170.0, 270.0, 0.0])),
                               [20.0, 20.0, 20.0, 180.0, 0.0])


def test_descriptor_is_the_unit_concatenation_of_quadrant_means(rng: np.random.Generator
                                                                  ) -> None:
    data = rng.random((3, 5, 4)).astype(np.float32)
    parts = []
    for rows in (slice(0, 3), slice(2, 5)):       # 5 rows: the middle row is in both halves
        for cols in (slice(0, 2), slice(2, 4)):
            m = data[:, rows, cols].astype(np.float64).mean(axis=(1, 2))
            parts.append(m / np.linalg.norm(m))
    expected = np.concatenate(parts) / 2.0        # four unit vectors: norm 2
    got = global_descriptor(FeatureMap(data, 32.0))
    assert got.dtype == np.float32 and got.shape == (12,)
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    one_cell = global_descriptor(FeatureMap(data[:, :1, :1], 32.0))
    np.testing.assert_allclose(one_cell, np.tile(data[:, 0, 0] / np.linalg.norm(data[:, 0, 0]),
                                                 4) / 2.0, rtol=1e-6)
    assert not global_descriptor(FeatureMap(np.zeros((3, 2, 2), np.float32), 32.0)).any()


def refs(coords: list[tuple[float, float] | None], headings: list[float | None],
         descriptors: np.ndarray) -> References:
    n = len(coords)
    return References(
        keys=tuple(f"k{i}" for i in range(n)), paths=tuple(f"r{i}.png" for i in range(n)),
        files=tuple(Path(f"/r{i}.png") for i in range(n)),
        kind="xy" if any(c is not None for c in coords) else None,
        coords=np.array([(np.nan, np.nan) if c is None else c for c in coords]),
        headings=np.array([np.nan if h is None else h for h in headings]),
        descriptors=descriptors.astype(np.float32))


def brute_force(r: References, d: np.ndarray, p: Position, o: MatchOptions) -> int | None:
    """The oracle: a loop over references with the rule written out."""
    best: tuple[float, float, int] | None = None
    for i in range(len(r)):
        if not np.isfinite(r.coords[i, 0]):
            continue
        dist = math.dist(p.coords, r.coords[i])
        if dist > o.radius_m:
            continue
        if p.heading is not None and np.isfinite(r.headings[i]):
            diff = abs((p.heading - r.headings[i] + 180) % 360 - 180)
            if diff > o.heading_tolerance_deg:
                continue
        sim = float(np.dot(r.descriptors[i].astype(np.float64), d.astype(np.float64)))
        key = (-sim, dist, i)
        best = key if best is None or key < best else best
    return None if best is None else best[2]


def test_choice_matches_a_brute_force_oracle(rng: np.random.Generator) -> None:
    n = 60
    desc = rng.random((n, 8))
    desc[rng.integers(0, n, 10)] = desc[0]          # ties in similarity
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    coords: list[tuple[float, float] | None] = [
        None if k % 7 == 0 else (float(x), float(y))
        for k, (x, y) in enumerate(rng.uniform(0, 100, (n, 2)))]
    headings = [None if k % 5 == 0 else float(h) for k, h in enumerate(rng.uniform(0, 360, n))]
    r = refs(coords, headings, desc)
    skipped = 0
    for trial in range(300):
        p = Position.xy(*rng.uniform(-20, 120, 2),
                        heading=None if trial % 3 == 0 else float(rng.uniform(0, 360)))
        o = MatchOptions(radius_m=float(rng.uniform(1, 30)),
                         heading_tolerance_deg=float(rng.uniform(0, 180)))
        d = desc[rng.integers(0, n)] if trial % 2 else rng.random(8)
        d = d / np.linalg.norm(d)
        m = choose_reference(r, d, p, o)
        expected = brute_force(r, d, p, o)
        assert m.index == expected
        if expected is None:
            skipped += 1
            assert m.skipped and m.reference is None and m.similarity is None
        else:
            assert m.reference == f"r{expected}.png" and m.skipped is None
            assert m.distance_m == pytest.approx(math.dist(p.coords, r.coords[expected]))
    assert 0 < skipped < 300


def test_skip_reasons_and_descriptor_only_choice() -> None:
    desc = np.eye(3)
    r = refs([(0.0, 0.0), (5.0, 0.0), None], [90.0, None, None], desc)
    far = find_candidates(r, Position.xy(100.0, 0.0), MatchOptions(radius_m=10))
    assert isinstance(far, Match)
    assert far.skipped == "no reference within 10 m (the nearest is 95.0 m away)"
    # Huge coordinates: a short distance in the reason, never a 300-digit number.
    for x, shown in ((1e308, "1e+308"), (-1.7e308, "1.7e+308"), (123456.78, "1.23e+05")):
        huge = find_candidates(r, Position.xy(x, 0.0), MatchOptions(radius_m=10))
        assert isinstance(huge, Match) and huge.skipped is not None
        assert huge.skipped.endswith(f"(the nearest is {shown} m away)"), huge.skipped
    turned = choose_reference(r, desc[0], Position.xy(0.0, 1.0, heading=270.0),
                              MatchOptions(radius_m=2))
    assert turned.skipped == ("no reference within 2 m has a heading within 45 degrees of 270 "
                              "(1 within the radius)")
    # A reference without a heading stays a candidate; one without a position is never one.
    m = choose_reference(r, desc[2], Position.xy(1.0, 0.0, heading=270.0),
                         MatchOptions(radius_m=10))
    assert (m.index, m.candidates, m.distance_m) == (1, 1, 4.0)
    # Without a query position: the most similar of all, with no distance.
    m = choose_reference(r, desc[2])
    assert (m.index, m.distance_m, m.similarity, m.candidates) == (2, None, 1.0, 3)
    with pytest.raises(ValueError, match="position: expected x,y positions"):
        choose_reference(r, desc[0], Position.latlon(1.0, 2.0))
    with pytest.raises(ValueError, match="holds none"):
        choose_reference(refs([None], [None], desc[:1]), desc[0], Position.xy(0, 0))


@pytest.mark.parametrize(("radius", "tolerance", "flag"), [
    (0.0, 45.0, "radius_m"), (math.inf, 45.0, "radius_m"), (-1.0, 45.0, "radius_m"),
    (5.0, -1.0, "heading_tolerance_deg"), (5.0, 181.0, "heading_tolerance_deg"),
])
def test_bad_match_options(radius: float, tolerance: float, flag: str) -> None:
    with pytest.raises(ValueError, match=flag):
        MatchOptions(radius_m=radius, heading_tolerance_deg=tolerance)
