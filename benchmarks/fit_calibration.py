"""Fit the object stage's calibration on the development data and report the object metrics.

Reads the evidence JSONs of ``collect_change_evidence.py`` (``--evidence DIR``, files
``<set>.<method>.json``). Per method: a candidate is positive when its box has IoU >= 0.5 with a
ground-truth box of its image (change boxes for query candidates, disappeared boxes for
reference candidates); the object weights are an L2-regularised logistic regression of that on
the candidate features, the pair weights one of "the pair holds a change" on (1, best object
logit, best difference region logit, absolute grid maximum), over every pair of every set
given, both classes weighed equally. ``default`` is fitted on all
methods pooled. ``--write`` writes ``src/objchange/data/calibration.json``.

Then, per set and method, the metrics of :mod:`objchange.eval.objects` of the product's own
path (:func:`objchange.change_stage.changes_of`) with the fitted weights, beside the 0.2
baseline (``top_objects(20)`` ranked by grid evidence, its pair score the best evidence).
``--leave-out`` also fits without each set in turn and scores that set (held-out figures);
``--score-only SETS`` leaves those sets out of the fit (scored only); ``--drop-origins`` leaves
out the candidates of some origins, ``--min-detector-score`` the detector boxes (query, native
and reference) scoring below it, ``--drop-features`` some features (ablations). Evidence
collected before the last features were added is completed (:func:`completed`). ``--recall``
prints per set the counted ground-truth boxes (at least 0.1 % of their image) that some
candidate boxes at IoU >= 0.5, by origin and in all.

Run: .venv/bin/python benchmarks/fit_calibration.py --evidence /tmp/changes-ev [--write]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.calibration import NO_OBJECT_LOGIT, PAIR_FEATURES, Calibration, sigmoid
from objchange.change_stage import Evidence, changes_of
from objchange.changes import ChangeObject, Changes
from objchange.core.boxes import iou_matrix
from objchange.core.change_objects import FEATURES, ORIGINS, Candidates
from objchange.eval.objects import ObjectScores, split_truth

REPO = Path(__file__).resolve().parents[1]
TARGET = REPO / "src" / "objchange" / "data" / "calibration.json"
L2 = 1e-2


def logistic_fit(x: NDArray[np.float64], y: NDArray[np.float64], *, l2: float = L2,
                 iterations: int = 50, balanced: bool = False) -> NDArray[np.float64]:
    """Weights of an L2-regularised logistic regression (Newton's method; column 0 the bias,
    not regularised); ``balanced`` weighs both classes equally."""
    w = np.zeros(x.shape[1])
    penalty = np.full(x.shape[1], l2)
    penalty[0] = 0.0
    weight = np.ones(len(y))
    if balanced and 0 < y.sum() < len(y):
        weight = np.where(y > 0, 0.5 * len(y) / y.sum(), 0.5 * len(y) / (len(y) - y.sum()))
    for _ in range(iterations):
        p = sigmoid(x @ w)
        grad = x.T @ (weight * (p - y)) + penalty * w
        hess = (x * (weight * p * (1 - p))[:, None]).T @ x + np.diag(penalty + 1e-9)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return w


def evidence_of(record: dict[str, Any]) -> Evidence:
    n = len(record["origin"])
    candidates = Candidates(
        xyxy=np.array(record["place"], np.float64).reshape(-1, 4),
        own_xyxy=np.array(record["own_working"], np.float64).reshape(-1, 4),
        origin=np.array(record["origin"], np.intp).reshape(n),
        labels=tuple(record["labels"]),
        own_loc=np.zeros(n), pixel_inside=np.zeros(n), pixel_ring=np.zeros(n),
        detector_score=np.zeros(n),
        cross_iou=np.array(record["cross_iou"], np.float64).reshape(n),
        detector_iou=np.ones(n))
    return Evidence(candidates, np.array(record["features"], np.float64).reshape(n, len(FEATURES)),
                    float(record["absolute_max"]))


#: The per-candidate entries of an evidence record.
PER_CANDIDATE = ("boxes", "place", "own_working", "cross_iou", "image", "origin", "labels",
                 "features")


def kept_candidates(record: dict[str, Any], keep: list[int]) -> dict[str, Any]:
    """``record`` with only the candidates ``keep`` (indices, in order)."""
    return {**record, **{key: [record[key][k] for k in keep] for key in PER_CANDIDATE}}


def without_origins(record: dict[str, Any], origins: list[int]) -> dict[str, Any]:
    """``record`` without the candidates of the given origins (an ablation)."""
    keep = [k for k, o in enumerate(record["origin"]) if o not in origins]
    return kept_candidates(record, keep)


def completed(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` with the features an older collection lacks: ``native_relative_inside``,
    computed from its columns as :func:`candidate_features` does, and the difference regions'
    terms, 0 (such a collection has no difference regions)."""
    n = len(record["origin"])
    if n == 0 or len(record["features"][0]) == len(FEATURES):
        return record
    features = np.array(record["features"], np.float64).reshape(n, -1)
    native_at = FEATURES.index("native_relative_inside")
    if features.shape[1] == native_at:
        native = np.array(record["origin"], np.intp).reshape(n) == ORIGINS.index("native")
        extra = native * features[:, FEATURES.index("relative_inside")]
        features = np.column_stack([features, extra])
    padded = np.zeros((n, len(FEATURES)))
    padded[:, :features.shape[1]] = features
    return {**record, "features": padded.tolist()}


def without_features(record: dict[str, Any], names: list[str]) -> dict[str, Any]:
    """``record`` with the features ``names`` set to 0 (left out of the fit: an ablation)."""
    if not names:
        return record
    n = len(record["origin"])
    features = np.array(record["features"], np.float64).reshape(n, len(FEATURES))
    features[:, [FEATURES.index(name) for name in names]] = 0.0
    return {**record, "features": features.tolist()}


def without_faint(record: dict[str, Any], min_score: float) -> dict[str, Any]:
    """``record`` without the detector candidates (query, native, reference) whose detector
    score is below ``min_score`` (an ablation of the candidate score)."""
    score = FEATURES.index("detector_score")
    regions = (ORIGINS.index("region"), ORIGINS.index("difference"))
    drop = {k for k, (o, f) in enumerate(zip(record["origin"], record["features"], strict=True))
            if o not in regions and f[score] < min_score}
    keep = [k for k in range(len(record["origin"])) if k not in drop]
    return kept_candidates(record, keep)


def candidate_recall(records: list[dict[str, Any]]) -> str:
    """The counted ground-truth boxes some candidate boxes at IoU >= 0.5, by origin and any."""
    found: dict[str, int] = defaultdict(int)
    total = 0
    for r in records:
        boxes = np.array(r["boxes"], np.float64).reshape(-1, 4)
        origin = np.array(r["origin"], np.intp).reshape(-1)
        for image, key in (("query", "changes"), ("reference", "disappeared")):
            truth, _ = split_truth(r[key], sizes(r, image)[1])
            side = np.array([i == image for i in r["image"]], bool).reshape(-1)
            total += len(truth)
            if not len(truth) or not side.any():
                continue
            hit = iou_matrix(truth, boxes[side]) >= 0.5
            found["any"] += int(hit.any(axis=1).sum())
            for o in sorted(set(origin[side].tolist())):
                found[ORIGINS[o]] += int(hit[:, origin[side] == o].any(axis=1).sum())
    return f"{total} boxes: " + ", ".join(f"{k} {v}" for k, v in sorted(found.items()))


def labels_of(record: dict[str, Any]) -> NDArray[np.float64]:
    boxes = np.array(record["boxes"], np.float64).reshape(-1, 4)
    out = np.zeros(len(boxes))
    for image, key in (("query", "changes"), ("reference", "disappeared")):
        side = np.array([i == image for i in record["image"]], bool)
        truth = np.array(record[key], np.float64).reshape(-1, 4)
        if side.any() and len(truth):
            out[side] = (iou_matrix(boxes[side], truth).max(axis=1) >= 0.5).astype(float)
    return out


def fit(records: list[dict[str, Any]]) -> Calibration:
    x = np.concatenate([np.array(r["features"], np.float64).reshape(-1, len(FEATURES))
                        for r in records])
    y = np.concatenate([labels_of(r) for r in records])
    w = logistic_fit(x, y)
    difference = ORIGINS.index("difference")

    def best(record: dict[str, Any]) -> list[float]:
        logits = np.array(record["features"], np.float64).reshape(-1, len(FEATURES)) @ w
        regions = np.array(record["origin"], np.intp).reshape(-1) == difference
        return [float(logits[mask].max()) if mask.any() else NO_OBJECT_LOGIT
                for mask in (~regions, regions)]

    px = np.array([[1.0, *best(r), r["absolute_max"]] for r in records])
    py = np.array([float(r["has_change"]) for r in records])
    v = logistic_fit(px, py, balanced=True)
    return Calibration(tuple(float(a) for a in w), tuple(float(a) for a in v))


def sizes(record: dict[str, Any], image: str) -> tuple[tuple[int, int], tuple[int, int]]:
    working, original = record["sizes"][image]
    return (int(working[0]), int(working[1])), (int(original[0]), int(original[1]))


def score(records: list[dict[str, Any]], calibration: Calibration | None) -> dict[str, Any]:
    """Object and verdict metrics of the product's path (``calibration``) or, with None, of
    the baseline."""
    scores = ObjectScores()
    for r in records:
        if calibration is None:
            ev = np.array(r["baseline"]["evidence"], np.float64)
            conf = ev / (1.0 + np.abs(ev))
            objects = tuple(ChangeObject(tuple(b), "appeared", "query", None,  # type: ignore
                                         float(np.clip(c, 0, 1)))
                            for b, c in zip(r["baseline"]["boxes"], conf, strict=True))
            changes = Changes(objects, float(np.clip(conf.max(initial=0.0), 0, 1)), 0.5)
        else:
            changes = changes_of(evidence_of(r), calibration,
                                 query_sizes=sizes(r, "query"),
                                 reference_sizes=sizes(r, "reference"))
        scores.update(r["id"], changes, query_truth=r["changes"],
                      reference_truth=r["disappeared"], has_change=r["has_change"],
                      query_size=sizes(r, "query")[1], reference_size=sizes(r, "reference")[1])
    o, v = scores.objects(), scores.verdict()
    return {**o.to_json(), "AUROC": v.AUROC, "accuracy": v.accuracy}


def fmt(metrics: dict[str, Any]) -> str:
    return "  ".join(f"{k} {'-' if v is None else f'{v:.3f}'}" for k, v in metrics.items())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--evidence", type=Path, default=Path("/tmp/changes-ev"))
    parser.add_argument("--write", action="store_true")
    parser.add_argument("--leave-out", action="store_true")
    parser.add_argument("--score-only", default="",
                        help="sets (comma-separated) scored but left out of the fit")
    parser.add_argument("--drop-origins", default="",
                        help=f"candidates of these origins left out (of {', '.join(ORIGINS)})")
    parser.add_argument("--min-detector-score", type=float, default=0.0,
                        help="detector candidates scoring below this left out")
    parser.add_argument("--drop-features", default="",
                        help="features (comma-separated) set to 0, so left out of the fit")
    parser.add_argument("--recall", action="store_true",
                        help="print the candidates' recall of the ground truth per set")
    args = parser.parse_args(argv)
    data: dict[str, dict[str, list[dict[str, Any]]]] = defaultdict(dict)
    dropped = [ORIGINS.index(o) for o in args.drop_origins.split(",") if o]
    for path in sorted(args.evidence.glob("*.*.json")):
        name, method = path.name[:-len(".json")].rsplit(".", 1)
        data[method][name] = [without_features(
            without_faint(without_origins(completed(r), dropped), args.min_detector_score),
            [f for f in args.drop_features.split(",") if f])
            for r in json.loads(path.read_text())["pairs"]]
        if args.recall:
            print(f"{method:10s} {name:14s} recall    {candidate_recall(data[method][name])}")
    scored_only = set(args.score_only.split(",")) - {""}
    fitted = {m: fit([r for n, rs in sets.items() if n not in scored_only for r in rs])
              for m, sets in data.items()}
    fitted["default"] = fit([r for sets in data.values() for n, rs in sets.items()
                             if n not in scored_only for r in rs])
    for method, sets in data.items():
        for name, records in sets.items():
            print(f"{method:10s} {name:14s} baseline  {fmt(score(records, None))}")
            print(f"{method:10s} {name:14s} objects   {fmt(score(records, fitted[method]))}")
            if args.leave_out and len(sets) > 1:
                held = fit([r for n, rs in sets.items() if n != name and n not in scored_only
                            for r in rs])
                print(f"{method:10s} {name:14s} held-out  {fmt(score(records, held))}")
        pooled = [r for rs in sets.values() for r in rs]
        print(f"{method:10s} {'all':14s} objects   {fmt(score(pooled, fitted[method]))}")
    if args.write:
        TARGET.write_text(json.dumps({
            "fitted_by": "benchmarks/fit_calibration.py",
            "sets": sorted({n for sets in data.values() for n in sets} - scored_only),
            "features": list(FEATURES), "pair_features": list(PAIR_FEATURES),
            "methods": {m: c.to_json() for m, c in fitted.items()}}, indent=1) + "\n")
        print(f"wrote {TARGET}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
