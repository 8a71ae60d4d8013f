"""Pair manifests: the dataset format every command reads.

A manifest is JSON::

    {"pairs": [{"id": "p1", "reference": "ref/a.png", "query": "qry/a.png",
                "changes": [[x1, y1, x2, y2], ...], "disappeared": [[x1, y1, x2, y2], ...],
                "change_mask": "gt/a.png", "ignore_mask": "gt/a_ignore.png"}]}

Paths are relative to the manifest, or to its URL's folder (:mod:`objchange.core.locations`).
``changes``: float xyxy query pixels (``[]``: no change); optional ``disappeared`` (reference
pixels; scored by :mod:`objchange.eval.objects`), ``change_mask`` (nonzero = change; the ground
truth instead of the boxes) and ``ignore_mask`` (nonzero = don't care). Unknown keys are kept
(``extra``) and otherwise ignored. The format for users: docs/evaluation.md.
"""

from __future__ import annotations

import os
import posixpath
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import image_size, read_mask
from objchange.core.locations import Location, is_file, is_url, location, parent, resolve
from objchange.io import atomic
from objchange.io.jsonfile import box_error, box_rows, read_json
from objchange.io.paths import safe_name, safe_names
from objchange.io.progress import Progress

_KNOWN_KEYS = frozenset({"id", "reference", "query", "changes", "disappeared", "change_mask",
                         "ignore_mask"})
MASK_KEYS: tuple[str, ...] = ("change_mask", "ignore_mask")


@dataclass(frozen=True, eq=False)
class Pair:
    """One query/reference pair with its ground truth.

    Attributes:
        id: unique within the manifest.
        reference, query: image locations (resolved Paths, or URLs).
        changes: (K, 4) float32 change boxes in query pixels.
        change_mask: optional change mask image location (nonzero = change).
        extra: the pair's other keys, as read.
        ignore_mask: optional don't-care mask image location (nonzero = don't care).
        file_name: the id as a safe file-name component, distinct within the manifest
            (:func:`objchange.io.paths.safe_names`); every output of the pair is named by it.
        disappeared: (D, 4) float32 boxes of disappeared objects in reference pixels.
    """

    id: str
    reference: Location
    query: Location
    changes: NDArray[np.float32]
    change_mask: Location | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    ignore_mask: Location | None = None
    file_name: str = ""
    disappeared: NDArray[np.float32] = field(
        default_factory=lambda: np.zeros((0, 4), np.float32))

    @property
    def has_change(self) -> bool:
        """Whether the pair holds a change: a change box, a change mask or a disappeared
        object."""
        return bool(len(self.changes) or len(self.disappeared) or self.change_mask is not None)

    def __post_init__(self) -> None:
        if not self.file_name:
            object.__setattr__(self, "file_name", safe_name(self.id))


@dataclass(frozen=True)
class Manifest:
    """The pairs of a manifest file (its location), in file order."""

    path: Location
    pairs: tuple[Pair, ...]

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, pair_id: str) -> Pair:
        for p in self.pairs:
            if p.id == pair_id:
                return p
        raise KeyError(f"pair id {pair_id!r} is not in {self.path}")


class _Places:
    """The locations, files and image sizes of one manifest, each distinct entry resolved,
    checked or read once (pairs share reference images and masks)."""

    def __init__(self, base: Location) -> None:
        self.base = base
        self._locations: dict[str, Location] = {}
        self._folders: dict[str, Location] = {}
        self._files: set[Location] = set()
        self._sizes: dict[tuple[Location, bool], tuple[int, int]] = {}

    def location(self, value: object, *, where: str, key: str) -> Location:
        """The manifest entry ``value`` (a path string) resolved against the manifest's folder."""
        if not isinstance(value, str) or not value:
            raise ValueError(f"{where}: expected {key!r} to be a non-empty path string, got "
                             f"{value!r}")
        loc = self._locations.get(value)
        if loc is None:
            try:
                os.fsencode(value)
            except UnicodeEncodeError:
                raise ValueError(f"{where}: expected {key!r} to be a path of Unicode text, got "
                                 f"{value!r} (a lone surrogate)") from None
            loc = self._locations[value] = self._resolve(value)
        return loc

    def _resolve(self, value: str) -> Location:
        """:func:`objchange.core.locations.resolve`, the folder part resolved once per folder:
        resolving ``folder/name`` is resolving ``folder``, then ``name`` when it is a link."""
        head, name = posixpath.split(value)
        if is_url(value) or is_url(self.base) or name in (".", ".."):
            return resolve(self.base, value)
        folder = self._folders.get(head)
        if folder is None:
            folder = self._folders[head] = resolve(self.base, head or ".")
        path = Path(folder) / name
        return path.resolve() if path.is_symlink() else path

    def check_file(self, loc: Location, *, where: str, label: str) -> None:
        if loc not in self._files:
            if not is_file(loc, name=f"{where} {label}"):
                raise FileNotFoundError(f"{where}: {label} image not found: {loc}")
            self._files.add(loc)

    def size(self, loc: Location, *, where: str, label: str, mask: bool = False
             ) -> tuple[int, int]:
        """(width, height) of the image ``loc``, read from its header, or for a ``mask`` by
        decoding it in full (a truncated mask is an error now, not after the computation)."""
        if (loc, mask) not in self._sizes:
            if mask:
                height, width = read_mask(loc, name=f"{where} {label}").shape[:2]
                self._sizes[loc, mask] = (width, height)
            else:
                self._sizes[loc, mask] = image_size(loc, name=f"{where} {label}")
        return self._sizes[loc, mask]


#: Largest float32: boxes are kept as float32, so larger coordinates are not finite.
_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _valid_boxes(rows: list[list[float]]) -> bool:
    """Whether every box is finite in float32 with x2 > x1 and y2 > y1 (NaN compares False)."""
    top = _FLOAT32_MAX
    return all(-top < x1 < x2 < top and -top < y1 < y2 < top for x1, y1, x2, y2 in rows)


def _inside(rows: list[list[float]], width: int, height: int) -> bool:
    return all(x1 >= 0 and y1 >= 0 and x2 <= width and y2 <= height for x1, y1, x2, y2 in rows)


def _parse_pair(places: _Places, raw: dict[str, Any], pid: str, file_name: str, *,
                check_images: bool) -> Pair:
    where = f"pair {pid!r}"
    for key in ("reference", "query", "changes"):
        if key not in raw:
            raise ValueError(f"{where}: missing required key {key!r}")
    reference = places.location(raw["reference"], where=where, key="reference")
    query = places.location(raw["query"], where=where, key="query")
    masks = {key: None if raw.get(key) is None else places.location(raw[key], where=where,
                                                                     key=key)
             for key in MASK_KEYS}
    rows = _checked_rows(raw, "changes", where)
    disappeared = (np.array(_checked_rows(raw, "disappeared", where), dtype=np.float64
                            ).reshape(-1, 4) if "disappeared" in raw else None)
    if check_images:
        for label, path in (("reference", reference), ("query", query), *masks.items()):
            if path is not None:
                places.check_file(path, where=where, label=label)
        width, height = places.size(query, where=where, label="query")
        if not _inside(rows, width, height):
            k = next(k for k, box in enumerate(rows) if not _inside([box], width, height))
            raise ValueError(
                f"{where}: expected change boxes inside the {width} x {height} query image, got "
                f"box {k} = {rows[k]}"
            )
        if disappeared is not None:
            _check_inside(disappeared, places.size(reference, where=where, label="reference"),
                          where=where, key="disappeared", image="reference")
        for key, mask_path in masks.items():
            if mask_path is None:
                continue
            mw, mh = places.size(mask_path, where=where, label=key, mask=True)
            if (mw, mh) != (width, height):
                raise ValueError(
                    f"{where}: expected {key} of the query's size {width} x {height}, "
                    f"got {mw} x {mh}"
                )
    extra = {k: v for k, v in raw.items() if k not in _KNOWN_KEYS}
    changes = np.array(rows, dtype=np.float32).reshape(-1, 4)
    return Pair(pid, reference, query, changes, masks["change_mask"], extra,
                masks["ignore_mask"], file_name,
                disappeared=(np.zeros((0, 4), np.float32) if disappeared is None
                             else disappeared.astype(np.float32)))


def _checked_rows(raw: Mapping[str, Any], key: str, where: str) -> list[list[float]]:
    """The boxes of ``raw[key]`` as rows of 4 numbers, checked: finite in float32, x2 > x1 and
    y2 > y1."""
    noun = "change" if key == "changes" else key
    rows = box_rows(raw[key])
    if rows is None:
        raise ValueError(f"{where}: expected {key!r} as [[x1, y1, x2, y2], ...] of JSON "
                         f"numbers, got {raw[key]!r:.80}")
    if not _valid_boxes(rows):
        with np.errstate(over="ignore"):
            error = box_error(np.asarray(rows, dtype=np.float32), what=f"{noun} boxes")
        raise ValueError(f"{where}: {error}")
    return rows


def _check_inside(boxes: NDArray[np.float64], size: tuple[int, int], *, where: str, key: str,
                  image: str) -> None:
    width, height = size
    outside = np.flatnonzero((boxes[:, 0] < 0) | (boxes[:, 1] < 0) | (boxes[:, 2] > width)
                             | (boxes[:, 3] > height))
    if outside.size:
        raise ValueError(f"{where}: expected {key} boxes inside the {width} x {height} {image} "
                         f"image, got box {int(outside[0])} = {boxes[outside[0]].tolist()}")


def _pair_ids(raw_pairs: Sequence[object]) -> dict[str, dict[str, Any]]:
    """{id: pair object} in order; every pair an object, its id a non-empty string of Unicode
    text (no lone surrogate: it could not be written to any output), all ids distinct."""
    first: dict[str, int] = {}
    pairs: dict[str, dict[str, Any]] = {}
    for index, raw in enumerate(raw_pairs):
        if not isinstance(raw, dict):
            raise ValueError(f"pairs[{index}]: expected an object, got {type(raw).__name__}")
        pid = raw.get("id")
        if not isinstance(pid, str) or not pid:
            raise ValueError(f"pairs[{index}]: expected 'id' to be a non-empty string, got "
                             f"{pid!r}")
        try:
            pid.encode("utf-8")
        except UnicodeEncodeError:
            raise ValueError(f"pairs[{index}]: expected 'id' to be Unicode text, got {pid!r} "
                             "(a lone surrogate)") from None
        if pid in first:
            raise ValueError(f"manifest: expected unique pair ids, got {pid!r} twice "
                             f"(pairs[{first[pid]}] and pairs[{index}])")
        first[pid] = index
        pairs[pid] = raw
    return pairs


#: With ``progress``, manifests of at least this many pairs show their check on stderr.
PROGRESS_MIN_PAIRS = 10_000


def parse_pairs(base: Location, raw_pairs: Sequence[object], *, check_images: bool = True,
                progress: bool = False) -> tuple[Pair, ...]:
    """The pairs of a manifest's ``pairs`` list (paths relative to the folder ``base``),
    validated; errors name the pair (see :func:`load_manifest`)."""
    items = list(_pair_ids(raw_pairs).items())
    names = safe_names(pid for pid, _ in items)
    places = _Places(base)
    step = max(1, -(-len(items) // 100))
    hundredths = [items[k:k + step] for k in range(0, len(items), step)]
    shown = progress and len(items) >= PROGRESS_MIN_PAIRS
    return tuple(
        _parse_pair(places, raw, pid, names[pid], check_images=check_images)
        for part in Progress(hundredths, total=len(hundredths), enabled=shown,
                             label=f"checking {len(items)} pairs, hundredths")
        for pid, raw in part
    )


def load_manifest(path: str | Path, *, check_images: bool = True, progress: bool = False
                  ) -> Manifest:
    """Read and validate a manifest (a local path or a URL); errors name the pair id.

    With ``check_images`` every image must exist, every change box must lie inside its query
    image (read from the image header) and every change mask must decode, at the query's size.
    Each distinct image is checked once. With ``progress`` a manifest of at least
    :data:`PROGRESS_MIN_PAIRS` pairs shows the check's progress on stderr.
    """
    mpath = location(path)
    raw = read_json(mpath, name="manifest")
    if not isinstance(raw, dict) or not isinstance(raw.get("pairs"), list):
        raise ValueError(f"manifest: expected an object with a 'pairs' list in {mpath}")
    return Manifest(mpath, parse_pairs(parent(mpath), raw["pairs"], check_images=check_images,
                                       progress=progress))


def relative_posix(path: str | Path, base: str | Path) -> str:
    """``path`` relative to the folder ``base`` as a POSIX string (absolute where no relative
    path exists, e.g. another drive)."""
    resolved = Path(path).resolve()
    try:
        return Path(os.path.relpath(resolved, Path(base).resolve())).as_posix()
    except ValueError:
        return resolved.as_posix()


def pair_record(
    pair_id: str, reference: Path, query: Path, changes: Sequence[Sequence[float]] | NDArray[Any],
    *, base: Path, change_mask: Path | None = None, ignore_mask: Path | None = None, **extra: Any,
) -> dict[str, Any]:
    """A pair as a JSON-ready dict with paths relative to ``base`` (the manifest's folder)."""

    def rel(p: Path) -> str:
        return relative_posix(p, base)

    record: dict[str, Any] = {
        "id": pair_id,
        "reference": rel(reference),
        "query": rel(query),
        "changes": [[float(v) for v in box] for box in np.asarray(changes).reshape(-1, 4)],
    }
    for key, path in (("change_mask", change_mask), ("ignore_mask", ignore_mask)):
        if path is not None:
            record[key] = rel(path)
    record.update(extra)
    return record


def write_manifest(path: str | Path, records: Sequence[Mapping[str, Any]], *,
                   check_images: bool = True) -> Path:
    """Write ``{"pairs": records}`` atomically (records from :func:`pair_record`), after
    validating them as :func:`load_manifest` would read them back (nothing invalid is written,
    nothing already at ``path`` replaced by it)."""
    parse_pairs(parent(Path(path)), [dict(r) for r in records], check_images=check_images)
    return atomic.write_json(path, {"pairs": list(records)})
