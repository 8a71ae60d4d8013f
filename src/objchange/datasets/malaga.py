"""The Malaga urban data set (Blanco-Claraco et al., 2014) to a manifest of loop-closure pairs.

One extract holds an image folder (``Images`` or ``*_Images``; ``img_CAMERA1_<unix time>_left.jpg``)
and a GPS log (whitespace-separated numbers, ``%`` comments; a ``% Time Lat Lon ...`` line names
the columns, else they are the first three). Positions are interpolated on the GPS track in local
east/north metres; a query's reference is the nearest image within ``max_place_distance`` metres
with at least ``min_travel`` metres of travel between the visits. The layout follows the
release's documentation (not checked against a real archive); the rules in full:
docs/datasets.md.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from objchange.datasets.folder import parse_box_mapping
from objchange.io.jsonfile import read_json
from objchange.io.manifest import pair_record, write_manifest

Camera = Literal["left", "right"]
CAMERAS: tuple[Camera, ...] = get_args(Camera)
QueryVisit = Literal["later", "earlier"]
QUERY_VISITS: tuple[QueryVisit, ...] = get_args(QueryVisit)

_IMAGE_NAME = re.compile(r"^img_CAMERA\d+_(\d+(?:\.\d+)?)_(left|right)\.(?:jpe?g|png)$",
                         re.IGNORECASE)
_RESOLUTION = re.compile(r"(\d+)x(\d+)")
_WGS84_A, _WGS84_E2 = 6378137.0, 6.69437999014e-3


@dataclass(frozen=True)
class Track:
    """A GPS track: (N,) float64 times (s), (N, 2) east/north metres, (N,) travelled metres."""

    times: NDArray[np.float64]
    east_north: NDArray[np.float64]
    travel: NDArray[np.float64]


def geodetic_to_enu(lat_deg: NDArray[np.float64], lon_deg: NDArray[np.float64],
                    ) -> NDArray[np.float64]:
    """(N, 2) east/north metres of WGS84 (N,) latitudes/longitudes (degrees, altitude 0) in the
    local tangent plane at the first point."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = _WGS84_A / np.sqrt(1 - _WGS84_E2 * np.sin(lat) ** 2)
    ecef = np.stack([n * np.cos(lat) * np.cos(lon), n * np.cos(lat) * np.sin(lon),
                     n * (1 - _WGS84_E2) * np.sin(lat)], axis=1)
    d = ecef - ecef[0]
    lat0, lon0 = lat[0], lon[0]
    east = -np.sin(lon0) * d[:, 0] + np.cos(lon0) * d[:, 1]
    north = (-np.sin(lat0) * np.cos(lon0) * d[:, 0] - np.sin(lat0) * np.sin(lon0) * d[:, 1]
             + np.cos(lat0) * d[:, 2])
    return np.stack([east, north], axis=1)


def travelled(points: NDArray[np.float64], *, step: float) -> NDArray[np.float64]:
    """(N,) metres travelled up to each of (N, 2) track points, counting a move only once the
    point is ``step`` metres or more from the last counted point (``step=0``: every move)."""
    out = np.zeros(points.shape[0])
    anchor, total = points[0] if len(points) else None, 0.0
    for i in range(1, points.shape[0]):
        dist = float(np.hypot(*(points[i] - anchor)))
        if dist >= step:
            total += dist
            anchor = points[i]
        out[i] = total
    return out


def read_gps(path: Path, *, travel_step: float = 2.0) -> Track:
    """The track of a Malaga ``*_GPS.txt`` log (see the module docstring), sorted by time."""
    columns = {"time": 0, "lat": 1, "lon": 2}
    rows: list[list[float]] = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("%"):
            names = [t.lower() for t in text.lstrip("%").split()]
            if {"time", "lat", "lon"} <= set(names):
                columns = {k: names.index(k) for k in columns}
            continue
        try:
            values = [float(v) for v in text.split()]
            rows.append([values[columns["time"]], values[columns["lat"]],
                         values[columns["lon"]]])
        except (ValueError, IndexError) as exc:
            raise ValueError(f"{path} line {number}: expected numeric columns time, lat, lon "
                             f"({exc})") from exc
    data = np.array(rows, np.float64).reshape(-1, 3)
    data = data[np.isfinite(data).all(1) & ~((data[:, 1] == 0) & (data[:, 2] == 0))]
    if data.shape[0] < 2:
        raise ValueError(f"{path}: expected at least two GPS fixes, got {data.shape[0]}")
    if (np.abs(data[:, 1]) > 90).any() or (np.abs(data[:, 2]) > 180).any():
        raise ValueError(f"{path}: expected latitude/longitude in degrees, got values out of "
                         "range")
    data = data[np.argsort(data[:, 0], kind="stable")]
    en = geodetic_to_enu(data[:, 1], data[:, 2])
    return Track(data[:, 0], en, travelled(en, step=travel_step))


def find_images_dir(root: Path) -> Path:
    """The extract's image folder (see the module docstring)."""
    found = sorted({p for p in [root, *root.rglob("*")] if p.is_dir()
                    and (p.name == "Images" or p.name.endswith("_Images"))})
    if not found:
        raise FileNotFoundError(f"root: expected an 'Images' or '*_Images' folder below {root}")

    def pixels(p: Path) -> int:
        m = _RESOLUTION.search(p.name)
        return int(m.group(1)) * int(m.group(2)) if m else 0

    best = max(pixels(p) for p in found)
    top = [p for p in found if pixels(p) == best]
    if len(top) > 1:
        raise ValueError(f"images_dir: several image folders below {root} "
                         f"({[p.name for p in top]}); pass one")
    return top[0]


def find_gps(root: Path) -> Path:
    """The extract's ``*_GPS.txt`` log (exactly one below ``root``)."""
    found = sorted(root.rglob("*_GPS.txt"))
    if len(found) != 1:
        raise FileNotFoundError(
            f"gps: expected one '*_GPS.txt' log below {root}, found {[str(p) for p in found]}; "
            "pass gps"
        )
    return found[0]


def list_camera_images(folder: Path, camera: Camera) -> tuple[list[Path], NDArray[np.float64]]:
    """The ``camera``'s images in ``folder`` sorted by the time in their names, and those times."""
    named = []
    for p in folder.iterdir():
        m = _IMAGE_NAME.match(p.name)
        if m and m.group(2).lower() == camera:
            named.append((float(m.group(1)), p.name, p))
    named.sort()
    return [p for _, _, p in named], np.array([t for t, _, _ in named], np.float64)


def pair_indices(
    positions: NDArray[np.float64], travel: NDArray[np.float64], *, max_place_distance: float,
    min_travel: float, query: QueryVisit = "later", min_query_spacing: float = 0.0,
    allowed_queries: NDArray[np.bool_] | None = None,
) -> list[tuple[int, int, float]]:
    """(query index, reference index, place distance) per accepted query, in travel order.

    ``positions`` (N, 2) metres and ``travel`` (N,) metres of the images, in time order. A
    query's reference is the image nearest in position (ties: the earliest) among those at most
    ``max_place_distance`` away with at least ``min_travel`` of travel between the two visits;
    the later visit is the query (``query="earlier"`` swaps); a query closer than
    ``min_query_spacing`` of travel to the previous accepted one is skipped; ``allowed_queries``
    masks the images that may be queries.
    """
    from scipy.spatial import cKDTree

    n = positions.shape[0]
    if n == 0:
        return []
    tree = cKDTree(positions)
    sign = 1.0 if query == "later" else -1.0
    order = np.argsort(sign * travel, kind="stable")
    pairs: list[tuple[int, int, float]] = []
    last: float | None = None
    for q in order:
        if allowed_queries is not None and not allowed_queries[q]:
            continue
        if last is not None and abs(travel[q] - last) < min_query_spacing:
            continue
        near = np.asarray(tree.query_ball_point(positions[q], r=max_place_distance), np.intp)
        near = near[sign * (travel[q] - travel[near]) >= min_travel]
        if near.size == 0:
            continue
        dist = np.hypot(*(positions[near] - positions[q]).T)
        best = np.lexsort((near, dist))[0]
        pairs.append((int(q), int(near[best]), float(dist[best])))
        last = float(travel[q])
    return pairs


def _positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise ValueError(f"{name}: expected a {'non-negative' if allow_zero else 'positive'} "
                         f"number, got {value!r}")


def build_manifest(
    root: str | Path, out: str | Path, *, max_place_distance: float = 5.0,
    min_travel: float = 100.0, travel_step: float = 2.0, min_query_spacing: float = 0.0,
    camera: Camera = "left", query: QueryVisit = "later", annotations: str | Path | None = None,
    annotated_only: bool = False, images_dir: str | Path | None = None,
    gps: str | Path | None = None,
) -> Path:
    """Write the manifest ``out`` of loop-closure pairs of a Malaga extract at ``root``
    (:func:`pair_indices`; travel counted by :func:`read_gps` with ``travel_step``).

    ``annotations``: a JSON ``{image file name: [[x1, y1, x2, y2], ...]}`` of change boxes in
    query pixels; pairs without an entry get ``"changes": []``, and ``annotated_only`` keeps only
    the queries that have one. Each record has extra keys ``place_distance_m``, ``travel_m`` and
    ``time_gap_s``.
    """
    _positive("max_place_distance", max_place_distance)
    _positive("min_travel", min_travel, allow_zero=True)
    _positive("travel_step", travel_step, allow_zero=True)
    _positive("min_query_spacing", min_query_spacing, allow_zero=True)
    if camera not in CAMERAS:
        raise ValueError(f"camera: expected one of {list(CAMERAS)}, got {camera!r}")
    if query not in QUERY_VISITS:
        raise ValueError(f"query: expected one of {list(QUERY_VISITS)}, got {query!r}")
    root_p, out_p = Path(root), Path(out)
    if not root_p.is_dir():
        raise FileNotFoundError(f"root: no such folder: {root_p}")
    folder = Path(images_dir) if images_dir is not None else find_images_dir(root_p)
    if not folder.is_dir():
        raise FileNotFoundError(f"images_dir: no such folder: {folder}")
    track = read_gps(Path(gps) if gps is not None else find_gps(root_p),
                     travel_step=travel_step)
    images, times = list_camera_images(folder, camera)
    if not images:
        raise FileNotFoundError(f"images_dir: no img_CAMERA*_<time>_{camera}.jpg images in "
                                f"{folder}")
    inside = (times >= track.times[0]) & (times <= track.times[-1])
    images = [p for p, keep in zip(images, inside, strict=True) if keep]
    times = times[inside]
    positions = np.stack([np.interp(times, track.times, track.east_north[:, k])
                          for k in range(2)], axis=1).reshape(-1, 2)
    travel = np.interp(times, track.times, track.travel)
    boxes: dict[str, list[list[float]]] = {}
    if annotations is not None:
        ann = Path(annotations)
        raw = read_json(ann, name="annotations")
        boxes = parse_box_mapping(raw, source=ann)
        names = {p.name for p in folder.iterdir()}
        unknown = sorted(set(boxes) - names)
        if unknown:
            raise ValueError(f"annotations: image names not in {folder}: {unknown[:5]}")
    allowed = np.array([p.name in boxes for p in images]) if annotated_only else None
    records: list[dict[str, Any]] = []
    for q, r, dist in pair_indices(positions, travel, max_place_distance=max_place_distance,
                                   min_travel=min_travel, query=query,
                                   min_query_spacing=min_query_spacing,
                                   allowed_queries=allowed):
        records.append(pair_record(
            images[q].stem, images[r], images[q], boxes.get(images[q].name, []),
            base=out_p.parent, place_distance_m=round(dist, 3),
            travel_m=round(float(abs(travel[q] - travel[r])), 3),
            time_gap_s=round(float(abs(times[q] - times[r])), 3),
        ))
    return write_manifest(out_p, records)
