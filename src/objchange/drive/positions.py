"""Where images were taken: positions, distances, headings, and the positions CSV.

A position is either ``xy`` (x, y in metres in any local frame; Euclidean distances) or
``latlon`` (WGS84 latitude, longitude in degrees; great-circle distances by the haversine formula
on a sphere of the Earth's mean radius). A heading is in degrees in any convention used
consistently (e.g. clockwise from north); two headings are compared by the smallest angle between
them.

The CSV has a header row naming ``image`` and either ``x,y`` or ``lat,lon`` (any case, any order,
other columns ignored), and optionally ``heading``; one row per image, image paths relative to the
CSV's folder. Errors name the CSV's line.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from objchange.core.errors import InputError, InputFileMissing

CoordinateKind = Literal["xy", "latlon"]
COORDINATE_KINDS: tuple[CoordinateKind, ...] = get_args(CoordinateKind)
#: The CSV columns of each coordinate kind.
COLUMNS: dict[CoordinateKind, tuple[str, str]] = {"xy": ("x", "y"), "latlon": ("lat", "lon")}
#: Mean Earth radius (IUGG), metres.
EARTH_RADIUS_M = 6_371_008.8


@dataclass(frozen=True)
class Position:
    """Where one image was taken.

    Attributes:
        kind: "xy" (``coords`` = x, y metres) or "latlon" (``coords`` = latitude, longitude
            degrees, WGS84).
        coords: the two coordinates (finite; latitude in [-90, 90], longitude in [-180, 180]).
        heading: degrees, or None when unknown.
    """

    kind: CoordinateKind
    coords: tuple[float, float]
    heading: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in COORDINATE_KINDS:
            raise ValueError(f"kind: expected one of {list(COORDINATE_KINDS)}, got {self.kind!r}")
        a, b = self.coords
        names = COLUMNS[self.kind]
        for label, value in ((names[0], a), (names[1], b), ("heading", self.heading)):
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{label}: expected a finite number, got {value}")
        if self.kind == "latlon" and not (-90 <= a <= 90 and -180 <= b <= 180):
            raise ValueError(f"lat, lon: expected latitude in [-90, 90] and longitude in "
                             f"[-180, 180], got {a}, {b}")

    @classmethod
    def xy(cls, x: float, y: float, heading: float | None = None) -> Position:
        return cls("xy", (float(x), float(y)), None if heading is None else float(heading))

    @classmethod
    def latlon(cls, lat: float, lon: float, heading: float | None = None) -> Position:
        return cls("latlon", (float(lat), float(lon)),
                   None if heading is None else float(heading))


def distances_m(query: Position, coords: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N,) distances in metres from ``query`` to (N, 2) ``coords`` of the same kind (x, y
    metres or latitude, longitude degrees)."""
    c = np.asarray(coords, dtype=np.float64).reshape(-1, 2)
    a, b = query.coords
    if query.kind == "xy":
        return np.asarray(np.hypot(c[:, 0] - a, c[:, 1] - b))
    lat1, lon1 = math.radians(a), math.radians(b)
    lat2, lon2 = np.radians(c[:, 0]), np.radians(c[:, 1])
    h = (np.sin((lat2 - lat1) / 2) ** 2
         + math.cos(lat1) * np.cos(lat2) * np.sin((lon2 - lon1) / 2) ** 2)
    return np.asarray(2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0))))


def heading_difference(a: float | NDArray[np.float64], b: float | NDArray[np.float64]
                       ) -> NDArray[np.float64]:
    """The smallest angle in degrees, in [0, 180], between headings ``a`` and ``b``."""
    return np.asarray(np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0))


def _number(text: str, column: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: expected a number for {column}, got {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: expected a finite number for {column}, got {text!r}")
    return value


def _header(fields: list[str] | None, where: str) -> dict[str, int]:
    expected = "a header row naming image and x,y or lat,lon (optionally heading)"
    if not fields:
        raise ValueError(f"{where}: expected {expected}, got an empty file")
    columns: dict[str, int] = {}
    for i, raw in enumerate(fields):
        name = raw.strip().lower()
        if name in columns:
            raise ValueError(f"{where}: column {name!r} appears twice in the header")
        columns[name] = i
    if "image" not in columns:
        raise ValueError(f"{where}: expected {expected}, got columns {fields}")
    kinds = [k for k, cols in COLUMNS.items() if any(c in columns for c in cols)]
    for kind in kinds:
        missing = [c for c in COLUMNS[kind] if c not in columns]
        if missing:
            raise ValueError(f"{where}: expected {' and '.join(COLUMNS[kind])} columns, "
                             f"got no {missing[0]!r} column")
    if not kinds:
        raise ValueError(f"{where}: expected {expected}, got columns {fields}")
    return columns


def _row_kind(cells: dict[str, str], where: str) -> CoordinateKind:
    given = [k for k, cols in COLUMNS.items() if any(cells.get(c) for c in cols)]
    if len(given) != 1:
        raise ValueError(f"{where}: expected either x,y or lat,lon, got "
                         + ("both" if given else "neither"))
    kind = given[0]
    for column in COLUMNS[kind]:
        if not cells.get(column):
            raise ValueError(f"{where}: expected a number for {column}, got nothing")
    return kind


def read_positions(path: str | Path, images: Sequence[str | Path], *,
                   name: str = "positions") -> list[Position]:
    """The position of each of ``images`` (in order) from the CSV ``path``.

    Every image must have exactly one row (image paths relative to the CSV's folder); every row
    must name an existing image file (rows of images not in ``images`` are checked, then
    ignored) and all rows must use one coordinate kind. Errors (an InputError naming
    ``name``, the file and the line; InputFileMissing when the file is missing) leave nothing
    half-read.
    """
    csv_path = Path(path)
    if not csv_path.is_file():
        raise InputFileMissing(name, f"no such file: {csv_path}")
    try:
        return _read_positions(csv_path, images)
    except ValueError as exc:
        raise InputError(name, str(exc)) from None


def _read_positions(csv_path: Path, images: Sequence[str | Path]) -> list[Position]:
    """:func:`read_positions` of an existing file; ValueErrors name the file and the line."""
    wanted: dict[Path, list[int]] = {}
    for i, image in enumerate(images):
        wanted.setdefault(Path(image).resolve(), []).append(i)
    found: dict[Path, tuple[int, Position]] = {}
    first: tuple[CoordinateKind, int] | None = None
    try:
        with csv_path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            columns = _header(next(reader, None), str(csv_path))
            for fields in reader:
                where = f"{csv_path} line {reader.line_num}"
                if not any(f.strip() for f in fields):
                    continue
                if len(fields) > len(columns):
                    raise ValueError(f"{where}: expected {len(columns)} fields, got "
                                     f"{len(fields)}")
                cells = {c: fields[i].strip() if i < len(fields) else ""
                         for c, i in columns.items()}
                if not cells["image"]:
                    raise ValueError(f"{where}: expected an image path, got an empty cell")
                kind = _row_kind(cells, where)
                if first is None:
                    first = (kind, reader.line_num)
                elif kind != first[0]:
                    raise ValueError(
                        f"{where}: expected {','.join(COLUMNS[first[0]])} like line {first[1]}, "
                        f"got {','.join(COLUMNS[kind])} (mixed coordinate kinds)")
                a, b = (_number(cells[c], c, where) for c in COLUMNS[kind])
                heading = (_number(cells["heading"], "heading", where)
                           if cells.get("heading") else None)
                try:
                    position = Position(kind, (a, b), heading)
                except ValueError as exc:
                    raise ValueError(f"{where}: {exc}") from None
                image = (csv_path.parent / cells["image"]).resolve()
                if image not in wanted:
                    if not image.is_file():
                        raise ValueError(f"{where}: no such image file: {cells['image']!r} "
                                         f"({image})")
                    continue  # another image's row: the CSV may cover more than this run

                if image in found:
                    raise ValueError(f"{where}: image {cells['image']!r} already has a row "
                                     f"(line {found[image][0]})")
                found[image] = (reader.line_num, position)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{csv_path} is not UTF-8 text ({exc})") from None
    except csv.Error as exc:
        raise ValueError(f"{csv_path} is not a valid CSV file ({exc})") from None
    positions: list[Position | None] = [None] * len(images)
    for image, indices in wanted.items():
        if image not in found:
            raise ValueError(f"expected a row for every image, got none for "
                             f"{images[indices[0]]} in {csv_path}")
        for i in indices:
            positions[i] = found[image][1]
    return [p for p in positions if p is not None]
