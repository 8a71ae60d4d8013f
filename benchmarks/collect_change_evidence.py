"""Collect the object stage's candidates and features of every pair of manifests (for
``fit_calibration.py``), and the 0.2 baseline's ``top_objects(20)``.

One JSON per manifest and method in ``--out``: per pair its ground truth (query change boxes,
disappeared boxes, whether it holds a change), the candidates (box in the original pixels of
their image, image, origin, label, features), the absolute grid maximum, the baseline's boxes
ranked by grid evidence, and the object stage's seconds beside the detection's. Components
the store lacks are computed and stored (both images').

Run: .venv/bin/python benchmarks/collect_change_evidence.py --db /work/devdata/store.sqlite
     --methods aligned,hybrid --out /tmp/changes-ev [--stored-only] MANIFEST...
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from objchange.change_stage import Detector, collect_evidence
from objchange.core.change_objects import ORIGINS
from objchange.detector import ChangeDetector
from objchange.io.manifest import load_manifest
from objchange.io.store import ReferenceStore
from objchange.methods.registry import MethodInputs
from objchange.result import ChangeResult


def label_network(detector: ChangeDetector) -> Detector | None:
    """The method's YOLO network (what :meth:`ChangeDetector.detect` gives the object stage)."""
    if "yolo" not in detector.method.components:
        return None
    network: Detector = detector.components["yolo"].detector  # type: ignore[attr-defined]
    return network


def pair_record(detector: ChangeDetector, pair: Any, *, native: bool = True) -> dict[str, Any]:
    ref = detector.prepare(pair.reference, name="reference")
    qry = detector.prepare(pair.query, name="query")
    for image in (ref, qry):
        detector.analyse(image)
    inputs = MethodInputs(detector.method, detector.components, detector.cache, ref, qry)
    start = time.perf_counter()
    output = detector.method.run(inputs, detector.options)
    method_s = time.perf_counter() - start
    evidence = collect_evidence(inputs, output, label_network(detector) if native else None)
    stage_s = time.perf_counter() - start - method_s
    c = evidence.candidates
    reference = c.origin == ORIGINS.index("reference")
    boxes = c.own_xyxy.copy()
    for side, image in ((reference, ref), (~reference, qry)):
        sx = image.image_size[0] / image.working_size[0]
        sy = image.image_size[1] / image.working_size[1]
        boxes[side] *= [sx, sy, sx, sy]
    result = ChangeResult.from_output(detector.method.name, output, query=qry, reference=ref)
    top = result.top_objects(20)
    i0, i1, j0, j1 = result.grid.cell_ranges(top.xyxy)
    evidence_top = [float(result.loc[a:b, c0:c1].mean()) if b > a and c1 > c0 else 0.0
                    for a, b, c0, c1 in zip(i0, i1, j0, j1, strict=True)]
    return {"id": pair.id, "changes": pair.changes.tolist(),
            "disappeared": pair.disappeared.tolist(), "has_change": pair.has_change,
            "boxes": boxes.tolist(), "place": c.xyxy.tolist(),
            "own_working": c.own_xyxy.tolist(), "cross_iou": c.cross_iou.tolist(),
            "sizes": {"query": [qry.working_size, qry.image_size],
                      "reference": [ref.working_size, ref.image_size]},
            "image": ["reference" if r else "query" for r in reference],
            "origin": c.origin.tolist(), "labels": list(c.labels),
            "features": evidence.features.tolist(), "absolute_max": evidence.absolute_max,
            "baseline": {"boxes": top.xyxy.tolist(), "evidence": evidence_top},
            "seconds": {"method": method_s, "object_stage": stage_s}}


def stored(detector: ChangeDetector, pair: Any) -> bool:
    """Whether the store holds every component the method needs of both images."""
    store = detector.cache.store
    held = set() if store is None else set(store.keys())
    images = [detector.prepare(p, name="image") for p in (pair.reference, pair.query)]
    return all(detector.cache.key(im, detector.components[c]) in held
               for im in images for c in detector.method.components)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("manifests", nargs="+", type=Path)
    parser.add_argument("--db", type=Path, required=True)
    parser.add_argument("--methods", default="aligned")
    parser.add_argument("--out", type=Path, default=Path("/tmp/changes-ev"))
    parser.add_argument("--stored-only", action="store_true",
                        help="skip the pairs whose components the store does not hold yet")
    parser.add_argument("--no-native", action="store_true",
                        help="without the detector's boxes of small images at their own size")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    with ReferenceStore(args.db) as store:
        base = ChangeDetector(None, store=store)
        for path in args.manifests:
            manifest = load_manifest(path)
            for method in args.methods.split(","):
                detector = base.for_method(method)
                pairs = [p for p in manifest.pairs
                         if not args.stored_only or stored(detector, p)]
                records = [pair_record(detector, p, native=not args.no_native) for p in pairs]
                name = f"{path.stem if path.stem != 'manifest' else path.parent.name}"
                target = args.out / f"{name}.{method}.json"
                target.write_text(json.dumps({"manifest": str(path), "method": method,
                                              "pairs": records}))
                seconds = np.array([[r["seconds"]["method"], r["seconds"]["object_stage"]]
                                    for r in records]).reshape(-1, 2)
                print(f"{target}: {len(records)} of {len(manifest)} pairs; method "
                      f"{seconds[:, 0].sum():.2f} s, object stage "
                      f"{seconds[:, 1].sum():.2f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
