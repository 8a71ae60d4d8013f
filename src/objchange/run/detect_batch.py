"""Many pairs detected in one process, without ground truth (``objchange detect --pairs`` or
``--references DIR --queries DIR``).

One :class:`~objchange.detector.ChangeDetector` serves every pair, so the models load once; a
reference is prepared once and its values stay in memory while later pairs still use it (then
they are dropped, so memory does not grow with the number of references). ``OUT/<pair name>/``
gets detect's outputs (:func:`objchange.render.outputs.write_detection`, one set each) and
``OUT/detect.csv`` one row per pair, in the given order, written last.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from objchange.core.image import ImageInput
from objchange.core.prepare import PreparedImage
from objchange.core.timings import add_up
from objchange.detector import ChangeDetector
from objchange.io import atomic
from objchange.io.pairs import DetectPair
from objchange.io.progress import ProgressCallback
from objchange.render.outputs import write_detection
from objchange.result import ChangeResult, objects_json

#: Columns of detect.csv.
CSV_COLUMNS = ("name", "reference", "query", "max_loc", "objects", "top_label", "top_source",
               "top_loc", "top_box")
#: The summary file of a batch.
SUMMARY = "detect.csv"


def pair_record(pair: DetectPair, result: ChangeResult) -> dict[str, Any]:
    """A pair's row of detect.csv (JSON-ready): its highest cell LOC and top object."""
    top = objects_json(result.top_objects(1))
    first = top[0] if top else {}
    return {"name": pair.name, "reference": str(pair.reference), "query": str(pair.query),
            "max_loc": float(result.loc.max()) if result.loc.size else None,
            "objects": len(result.objects), "top_label": first.get("label"),
            "top_source": first.get("source"), "top_loc": first.get("loc"),
            "top_box": " ".join(f"{v:g}" for v in first["box"]) if first else None}


def summary_csv(records: Sequence[dict[str, Any]]) -> str:
    """detect.csv of ``records`` (:func:`pair_record`)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in records:
        writer.writerow(["" if r.get(c) is None else r[c] for c in CSV_COLUMNS])
    return buf.getvalue()


def detect_files(detector: ChangeDetector, reference: ImageInput, query: ImageInput, out: Path,
                 *, top: float = 0.1, pictures: bool = True
                 ) -> tuple[dict[str, Path], ChangeResult]:
    """Detect ``query`` against ``reference`` (files or RGB arrays) and write detect's outputs
    into ``out`` (:func:`objchange.render.outputs.write_detection`; ``pictures`` False: the
    grid, result and mask only); returns (the files written by name, the result with its
    write time)."""
    ref = detector.prepare(reference, name="reference")
    qry = detector.prepare(query, name="query")
    result = detector.detect(ref, qry)
    return write_detection(result, ref.rgb if pictures else None, qry.rgb if pictures else None,
                           out, top=top)


def detect_pairs(detector: ChangeDetector, pairs: Sequence[DetectPair], out: Path, *,
                 top: float = 0.1, pictures: bool = True,
                 progress: ProgressCallback | None = None
                 ) -> tuple[list[dict[str, Any]], dict[str, float]]:
    """Detect every pair into ``out`` (see the module docstring); returns (the records of
    detect.csv, the stage timings summed over the pairs). ``progress`` gets (pairs done,
    pairs)."""
    uses = Counter(str(p.reference) for p in pairs)
    prepared: dict[str, PreparedImage] = {}
    records, timings = [], []
    if progress is not None:
        progress(0, len(pairs))
    for done, pair in enumerate(pairs, start=1):
        key = str(pair.reference)
        reference = prepared.get(key) or detector.prepare(
            pair.reference, name=f"pair {pair.name!r} reference")
        query = detector.prepare(pair.query, name=f"pair {pair.name!r} query")
        result = detector.detect(reference, query)
        _, result = write_detection(result, reference.rgb if pictures else None,
                                    query.rgb if pictures else None, out / pair.name, top=top)
        uses[key] -= 1
        if uses[key]:  # kept, its preparation counted once
            prepared[key] = dataclasses.replace(reference, seconds=0.0)
        else:
            prepared.pop(key, None)
            detector.cache.forget(reference)
        records.append(pair_record(pair, result))
        timings.append(result.timings)
        if progress is not None:
            progress(done, len(pairs))
    atomic.write_text(out / SUMMARY, summary_csv(records))
    return records, add_up(timings)
