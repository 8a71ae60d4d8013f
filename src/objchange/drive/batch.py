"""A whole drive of query files into an output folder, resumable.

``OUT/<frame>/`` gets the usual detect outputs (:func:`objchange.render.outputs.write_detection`)
and ``frame.json`` (the frame's record and the settings that made it), written as one set
(:func:`objchange.io.atomic.write_folder`; a set that a killed run had begun to rename into place
is finished when the next run starts): a frame whose ``frame.json`` holds the same query,
position and settings is done and is not processed again, so an interrupted drive resumes where
it stopped. A skipped frame's folder holds only ``frame.json`` (and what others put there).
Frame folder names are made safe (:func:`objchange.io.paths.safe_names`).
Then ``OUT/drive.json``, ``OUT/drive.csv`` and ``OUT/index.html`` list every frame, ranked by
change (highest ``max_loc`` first, skipped frames last, ties in drive order). Every file is
written atomically.
"""

from __future__ import annotations

import csv
import io
import json
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from objchange.components.config import ComponentConfig
from objchange.drive.matching import MatchOptions, check_positions
from objchange.drive.positions import Position
from objchange.drive.refmap import ReferenceMap
from objchange.drive.session import Drive, check_reference_map
from objchange.io import atomic
from objchange.io.paths import safe_names
from objchange.io.progress import ProgressCallback
from objchange.io.store import ReferenceStore, fingerprint
from objchange.methods.options import LocOptions
from objchange.render.drive import drive_index_html
from objchange.render.outputs import write_detection

#: Columns of drive.csv.
CSV_COLUMNS = ("rank", "order", "frame", "query", "reference", "distance_m", "similarity",
               "candidates", "max_loc", "top_label", "top_source", "top_loc", "top_box",
               "skipped")
#: A frame's record in its folder, and the drive's own files in the output folder.
FRAME_FILE = "frame.json"
DRIVE_FILES = ("drive.json", "drive.csv", "index.html")

def frame_names(queries: Sequence[str]) -> dict[str, str]:
    """{query path as given: frame folder name}: the file stems when they are distinct, else the
    paths; always safe folder names, distinct for distinct queries."""
    stems = {q: Path(q).stem for q in queries}
    distinct = len(set(stems.values())) == len(set(queries))
    names = safe_names(list(stems.values()) if distinct else list(queries))
    return {q: names[stems[q] if distinct else q] for q in queries}


def position_json(position: Position | None) -> dict[str, Any] | None:
    return None if position is None else {"kind": position.kind,
                                          "coords": list(position.coords),
                                          "heading": position.heading}


def drive_settings(drive: Drive, *, top: float) -> dict[str, Any]:
    """What a frame's outputs depend on besides its image and position (JSON-ready)."""
    detector = drive.detector
    refs = drive.references
    return {
        "method": detector.method.name, "radius_m": drive.matching.radius_m,
        "heading_tolerance_deg": drive.matching.heading_tolerance_deg, "top": top,
        "store": str(drive.store.path.resolve()),
        "models": fingerprint({"config": detector.config.flat(),
                               "options": repr(detector.options)}),
        "descriptor": drive.descriptor_fp,
        "references": fingerprint({"keys": list(refs.keys), "paths": list(refs.paths),
                                   "coords": refs.coords.tolist(),
                                   "headings": refs.headings.tolist()}),
    }


def _done(folder: Path, query: str, position: Position | None,
          settings: Mapping[str, Any]) -> dict[str, Any] | None:
    """The record of a frame already done with these inputs, or None."""
    path = folder / FRAME_FILE
    if not path.is_file():
        return None
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if (not isinstance(saved, dict) or saved.get("settings") != settings
            or saved.get("position") != position_json(position)
            or not isinstance(saved.get("record"), dict)
            or saved["record"].get("query") != query):
        return None
    record: dict[str, Any] = saved["record"]
    return record


def rank_records(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Records ranked by change: highest ``max_loc`` first, skipped frames last, ties in drive
    order; each gets its ``rank`` (1-based)."""
    ordered = sorted(records, key=lambda r: (r["max_loc"] is None, -(r["max_loc"] or 0.0),
                                             r["order"]))
    return [{"rank": k + 1, **r} for k, r in enumerate(ordered)]


def drive_csv(records: Sequence[Mapping[str, Any]]) -> str:
    """drive.csv: one row per ranked record, the top object in the ``top_*`` columns."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in records:
        top = r["objects"][0] if r["objects"] else None
        row = {**r, "top_label": top and top["label"], "top_source": top and top["source"],
               "top_loc": top and top["loc"],
               "top_box": top and " ".join(f"{v:g}" for v in top["box"])}
        writer.writerow(["" if row.get(c) is None else row[c] for c in CSV_COLUMNS])
    return buf.getvalue()


def run_drive(drive: Drive, queries: Sequence[tuple[str, Position | None]], out: Path, *,
              top: float = 0.1, progress: ProgressCallback | None = None
              ) -> list[dict[str, Any]]:
    """Process ``queries`` (path as given, optional position) into ``out`` (see the module
    docstring); returns the ranked records of drive.json. Frames already done are reused.
    ``progress`` gets (frames done, frames)."""
    names = frame_names([q for q, _ in queries])
    if len(names) != len(queries):
        twice = next(q for q, n in Counter(q for q, _ in queries).items() if n > 1)
        raise ValueError(f"queries: expected distinct query images, got {twice!r} twice")
    settings = drive_settings(drive, top=top)
    atomic.remove_leftovers(out)
    records: list[dict[str, Any]] = []
    if progress is not None:
        progress(0, len(queries))
    for order, (query, position) in enumerate(queries):
        name = names[query]
        folder = out / name
        record = _done(folder, query, position, settings)
        if record is None:
            frame = drive.process(drive.prepare(query, name=f"QUERY {query}"), position)
            record = {"frame": name, "order": order, **frame.record(query)}
            done = {FRAME_FILE: atomic.json_bytes({"settings": settings,
                                                     "position": position_json(position),
                                                     "record": record})}
            if frame.result is not None and frame.reference is not None:
                write_detection(frame.result, frame.reference.rgb, frame.query.rgb, folder,
                                top=top, extra=done)
            else:  # without the detection files of an earlier run that matched this frame
                stale = [n for n in atomic.written_set(folder) if n not in done]
                atomic.write_folder(folder, done, remove=stale)
        records.append(record)
        if progress is not None:
            progress(order + 1, len(queries))
    ranked = rank_records(records)
    atomic.write_json(out / "drive.json", {"settings": settings, "frames": ranked})
    atomic.write_text(out / "drive.csv", drive_csv(ranked))
    atomic.write_text(out / "index.html", drive_index_html(ranked, settings))
    return ranked


def drive_queries(store: ReferenceStore, queries: Sequence[str | Path], out: Path, *,
                  positions: Sequence[Position] | None = None, method: str | None = None,
                  config: ComponentConfig | None = None, options: LocOptions | None = None,
                  matching: MatchOptions | None = None, top: float = 0.1,
                  progress: ProgressCallback | None = None) -> list[dict[str, Any]]:
    """Drive the query image files ``queries`` (with ``positions``, one per query, or None)
    against the references of ``store`` into ``out`` (:func:`run_drive`, with a
    :class:`Drive` of ``method``, ``config``, ``options`` and ``matching``); returns the ranked
    records of drive.json. A store without references, or positions of another kind than the
    store's, is an error before any model loads."""
    refmap = ReferenceMap(store)
    check_reference_map(refmap)
    if positions:
        check_positions(refmap.positions_kind(), positions[0], store=str(store.path))
    drive = Drive(store, method=method, config=config, options=options, matching=matching)
    given = [None] * len(queries) if positions is None else list(positions)
    return run_drive(drive, [(str(q), p) for q, p in zip(queries, given, strict=True)], out,
                     top=top, progress=progress)
