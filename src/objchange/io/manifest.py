"""Pair manifests: the dataset format every command reads.

A manifest is JSON::

    {"pairs": [{"id": "p1", "reference": "ref/a.png", "query": "qry/a.png",
                "changes": [[x1, y1, x2, y2], ...],
                "disappeared": [[x1, y1, x2, y2], ...],
                "change_mask": "gt/a.png", "ignore_mask": "gt/a_ignore.png"}]}

Paths are relative to the manifest file (absolute paths are kept). The manifest and its images
may also be URLs (:mod:`objchange.core.locations`: ``s3://``, ``gs://``, ``memory://``,
``file://``...): relative paths in a manifest read from a URL resolve against the URL's folder.
``changes`` are the ground-truth change boxes in query pixels (float xyxy, half-open); ``[]``
marks a pair without change. ``disappeared`` (optional) are the boxes of objects in the
reference only, in reference pixels (they do not enter the cell ground truth, which is the
query's; the object metrics score them, :mod:`objchange.eval.objects`).
``change_mask`` is optional: a mask image in query pixels (nonzero = change) that, when present,
is the ground truth instead of the boxes. ``ignore_mask`` is optional too: a mask image of the
query's size whose nonzero pixels are "don't care" (neither change nor no change; see
:mod:`objchange.eval.protocol` for how scoring skips them). Unknown keys, at the top and in
pairs, are kept (``extra``) and otherwise ignored.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import image_size, read_mask
from objchange.core.locations import Location, is_file, location, parent, resolve
from objchange.io import atomic
from objchange.io.jsonfile import box_rows, read_json
from objchange.io.paths import safe_name, safe_names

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


def _resolve(base: Location, value: object, *, where: str, key: str) -> Location:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{where}: expected {key!r} to be a non-empty path string, got {value!r}")
    return resolve(base, value)


def _parse_pair(base: Location, raw: object, index: int, *, check_images: bool) -> Pair:
    if not isinstance(raw, dict):
        raise ValueError(f"pairs[{index}]: expected an object, got {type(raw).__name__}")
    pid = raw.get("id")
    if not isinstance(pid, str) or not pid:
        raise ValueError(f"pairs[{index}]: expected 'id' to be a non-empty string, got {pid!r}")
    where = f"pair {pid!r}"
    for key in ("reference", "query", "changes"):
        if key not in raw:
            raise ValueError(f"{where}: missing required key {key!r}")
    reference = _resolve(base, raw["reference"], where=where, key="reference")
    query = _resolve(base, raw["query"], where=where, key="query")
    masks = {key: None if raw.get(key) is None else _resolve(base, raw[key], where=where, key=key)
             for key in MASK_KEYS}
    changes = _boxes(raw, "changes", where)
    disappeared = _boxes(raw, "disappeared", where) if "disappeared" in raw else None
    if check_images:
        for label, path in (("reference", reference), ("query", query), *masks.items()):
            if path is not None and not is_file(path, name=f"{where} {label}"):
                raise FileNotFoundError(f"{where}: {label} image not found: {path}")
        width, height = image_size(query, name=f"{where} query")
        outside = np.flatnonzero(
            (changes[:, 0] < 0) | (changes[:, 1] < 0) | (changes[:, 2] > width)
            | (changes[:, 3] > height)
        )
        if outside.size:
            raise ValueError(
                f"{where}: expected change boxes inside the {width} x {height} query image, got "
                f"box {int(outside[0])} = {changes[outside[0]].tolist()}"
            )
        if disappeared is not None:
            _check_inside(disappeared, image_size(reference, name=f"{where} reference"),
                          where=where, key="disappeared", image="reference")
        for key, mask_path in masks.items():
            if mask_path is None:
                continue
            # Decoded in full: a truncated mask is an error now, not after the computation.
            mh, mw = read_mask(mask_path, name=f"{where} {key}").shape[:2]
            if (mw, mh) != (width, height):
                raise ValueError(
                    f"{where}: expected {key} of the query's size {width} x {height}, "
                    f"got {mw} x {mh}"
                )
    extra = {k: v for k, v in raw.items() if k not in _KNOWN_KEYS}
    return Pair(pid, reference, query, changes.astype(np.float32), masks["change_mask"], extra,
                masks["ignore_mask"],
                disappeared=(np.zeros((0, 4), np.float32) if disappeared is None
                             else disappeared.astype(np.float32)))


def _boxes(raw: Mapping[str, Any], key: str, where: str) -> NDArray[np.float64]:
    """(K, 4) float64 boxes of ``raw[key]``, checked: finite, x2 > x1 and y2 > y1."""
    noun = "change" if key == "changes" else key
    rows = box_rows(raw[key])
    if rows is None:
        raise ValueError(f"{where}: expected {key!r} as [[x1, y1, x2, y2], ...] of JSON "
                         f"numbers, got {raw[key]!r:.80}")
    boxes = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    if not np.isfinite(boxes).all():
        raise ValueError(f"{where}: expected finite {noun} boxes, got NaN or inf")
    bad = np.flatnonzero((boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1]))
    if bad.size:
        raise ValueError(
            f"{where}: expected {noun} boxes with x2 > x1 and y2 > y1, got box {int(bad[0])} "
            f"= {boxes[bad[0]].tolist()}"
        )
    return boxes


def _check_inside(boxes: NDArray[np.float64], size: tuple[int, int], *, where: str, key: str,
                  image: str) -> None:
    width, height = size
    outside = np.flatnonzero((boxes[:, 0] < 0) | (boxes[:, 1] < 0) | (boxes[:, 2] > width)
                             | (boxes[:, 3] > height))
    if outside.size:
        raise ValueError(f"{where}: expected {key} boxes inside the {width} x {height} {image} "
                         f"image, got box {int(outside[0])} = {boxes[outside[0]].tolist()}")


def load_manifest(path: str | Path, *, check_images: bool = True) -> Manifest:
    """Read and validate a manifest (a local path or a URL); errors name the pair id.

    With ``check_images`` every image must exist, every change box must lie inside its query
    image (read from the image header) and every change mask must decode, at the query's size.
    """
    mpath = location(path)
    raw = read_json(mpath, name="manifest")
    if not isinstance(raw, dict) or not isinstance(raw.get("pairs"), list):
        raise ValueError(f"manifest: expected an object with a 'pairs' list in {mpath}")
    base = parent(mpath)
    pairs = tuple(
        _parse_pair(base, p, i, check_images=check_images) for i, p in enumerate(raw["pairs"])
    )
    seen: set[str] = set()
    for p in pairs:
        if p.id in seen:
            raise ValueError(f"manifest: expected unique pair ids, got {p.id!r} twice")
        seen.add(p.id)
    names = safe_names(seen)
    return Manifest(mpath, tuple(replace(p, file_name=names[p.id]) for p in pairs))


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


def write_manifest(path: str | Path, records: Sequence[Mapping[str, Any]]) -> Path:
    """Write ``{"pairs": records}`` atomically (records from :func:`pair_record`)."""
    return atomic.write_json(path, {"pairs": list(records)})
