"""Two folders of images to a manifest: pairs by matching file names, boxes from CSV or JSON.

A query image and a reference image pair up when their file names agree without the suffix
(``a.png`` in the reference folder with ``a.jpg`` in the query folder); images in only one folder
are left out. Change boxes (query pixels, xyxy half-open) come from an optional file:

- CSV with a header ``name,x1,y1,x2,y2``, one box per row;
- JSON ``{name: [[x1, y1, x2, y2], ...]}``.

``name`` is the query's file name or its stem. Pairs without boxes get ``"changes": []``; a name
that matches no pair is an error (it is usually a typo), and so is a box that is not finite, not
x2 > x1 and y2 > y1 or not inside its query image: nothing is written then.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from objchange.io.image_files import images_by_stem
from objchange.io.jsonfile import box_error, box_rows, read_json
from objchange.io.manifest import pair_record, write_manifest

CSV_COLUMNS = ("name", "x1", "y1", "x2", "y2")


def read_boxes(path: str | Path) -> dict[str, list[list[float]]]:
    """Boxes per image name from a ``.csv`` (name,x1,y1,x2,y2) or ``.json`` ({name: [[...]]})."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"boxes: no such file: {p}")
    boxes: dict[str, list[list[float]]] = {}
    if p.suffix.lower() == ".csv":
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
                raise ValueError(f"boxes: expected the CSV header {','.join(CSV_COLUMNS)} in "
                                 f"{p}, got {reader.fieldnames}")
            for line, row in enumerate(reader, start=2):
                try:
                    box = [float(row[k]) for k in CSV_COLUMNS[1:]]
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"boxes: {p} line {line}: expected numbers ({exc})") from exc
                error = box_error(np.array([box]), label=f"the box of {row['name']!r}")
                if error is not None:
                    raise ValueError(f"boxes: {p} line {line}: {error}")
                boxes.setdefault(row["name"], []).append(box)
        return boxes
    if p.suffix.lower() == ".json":
        return parse_box_mapping(read_json(p, name="boxes"), source=p)
    raise ValueError(f"boxes: expected a .csv or .json file, got {p}")


def parse_box_mapping(raw: object, *, source: Path) -> dict[str, list[list[float]]]:
    """Validate a JSON ``{name: [[x1, y1, x2, y2], ...]}`` object read from ``source``."""
    if not isinstance(raw, Mapping):
        raise ValueError(f"boxes: expected a JSON object {{name: [[x1, y1, x2, y2], ...]}} in "
                         f"{source}")
    out: dict[str, list[list[float]]] = {}
    for name, value in raw.items():
        rows = box_rows(value)
        if rows is None:
            raise ValueError(f"boxes: expected [[x1, y1, x2, y2], ...] for {name!r} in {source}")
        error = box_error(np.array(rows, dtype=np.float64).reshape(-1, 4),
                          label=f"{name!r} box {{k}}")
        if error is not None:
            raise ValueError(f"boxes: {source}: {error}")
        out[str(name)] = rows
    return out


def boxes_for(boxes: Mapping[str, list[list[float]]], query: Path) -> list[list[float]]:
    """The boxes listed for ``query`` under its file name and/or its stem."""
    return [*boxes.get(query.name, []), *boxes.get(query.stem, [])]


def build_manifest(
    reference_dir: str | Path, query_dir: str | Path, out: str | Path, *,
    boxes: str | Path | None = None,
) -> Path:
    """Write the manifest ``out`` pairing ``reference_dir`` and ``query_dir`` images by name."""
    refs = images_by_stem(Path(reference_dir), name="reference_dir")
    queries = images_by_stem(Path(query_dir), name="query_dir")
    table = read_boxes(boxes) if boxes is not None else {}
    common = sorted(set(refs) & set(queries))
    if not common:
        raise ValueError(f"query_dir: expected images with the same names as in {reference_dir}, "
                         f"found none in {query_dir}")
    known = {n for stem in common for n in (stem, queries[stem].name)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"boxes: names that match no pair in {boxes}: {unknown[:5]}")
    out_p = Path(out)
    records: list[dict[str, Any]] = [
        pair_record(stem, refs[stem], queries[stem], boxes_for(table, queries[stem]),
                    base=out_p.parent)
        for stem in common
    ]
    return write_manifest(out_p, records)
