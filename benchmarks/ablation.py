"""Ablation of the ideas beyond the paper (issue 11) on every development set.

Each development set is a pair manifest: the three CDnet sequences (``objchange dataset cdnet``,
with their don't-care pixels; see benchmarks/README.md for the commands) and the KITTI
development benchmark (make_dev_benchmark.py). Every image's components (LCF map, YOLO, BING)
come from one shared store (``--db``), computed once; the LOC stage of every variant then runs on
them here. Printed: one table per metric (mAP, mAP@10/20/50), a row per variant, a column per
development set, and the mean LOC-stage time per query (alignment included) beside the mean time
of the query's components (LCF + YOLO + BING, measured without the store on the first queries of
each set); with ``--search K`` also the K best fusion weight vectors (:func:`weight_search`).

Variants (``name``: what is on):
- paper ``hybrid``, ``supervised``, ``unsupervised``, ``pointwise`` and the registered ``aligned``
  (:class:`ChangeDetector`; ``aligned`` is the variant
  ``hybrid*0.1+yolo-r1-both*0.2+objects-r1-both*0.2+cells-r1-both*0.5``);
- ``cells-rR[-align]``: every query cell against the reference cells within R cells of its place
  (aligned by the ORB + RANSAC homography with ``-align``, else the identity);
- ``objects-rR[-align]``: the hybrid's boxes (YOLO weight 1, BING 1/20), each compared with the
  reference's mean feature over the same box at its aligned place, shifted up to R cells
  (:func:`objchange.methods._objects.compare_objects_locally`); ``yolo-rR``: its YOLO boxes alone;
- ``-both``: the minimum over the identity and the homography; ``-sim``: over the identity and a
  similarity (``cv2.estimateAffinePartial2D``, RANSAC); ``-all``: over all three;
- ``OBJECTS+CELLS-A``: A x OBJECTS / max + (1 - A) x CELLS / max per image
  (:func:`objchange.core.local_loc.fuse_normalised`); OBJECTS ``hybrid`` is the paper's grid;
  ``G1*W1+G2*W2+...``: the same with more grids; ``max(...)``, ``G1^A*G2^B`` (a weighted
  geometric mean), ``rank:`` / ``z:`` (each grid scaled to ranks or z-scores, not by its max):
  alternative fusions of the hybrid and the local cells.

Run: .venv/bin/python benchmarks/ablation.py --db /tmp/research2/store.sqlite
     --set pedestrians=/tmp/research2/pedestrians.json ... [--json out.json] [--search 20]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from machine import describe
from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.components.config import ComponentConfig
from objchange.core.align import Alignment, fit_alignment, match_keypoints, size_scaling
from objchange.core.boxes import source_code
from objchange.core.loc import loc_grid
from objchange.core.local_loc import aligned_cell_distance, fuse_normalised
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.detector import ChangeDetector
from objchange.eval.ground_truth import cell_truth, pixel_truth
from objchange.eval.metrics import METRIC_NAMES, Metrics, summarize
from objchange.eval.protocol import PairScores, pair_scores
from objchange.io.manifest import load_manifest
from objchange.io.store import ReferenceStore
from objchange.methods._objects import compare_objects_locally, objects_grid
from objchange.methods.options import LocOptions
from objchange.methods.registry import MethodInputs, get_method

PAPER = ("hybrid", "supervised", "unsupervised", "pointwise")
REGISTERED = (*PAPER, "aligned")
FUSE_WEIGHTS = (0.5, 0.65, 0.8)
#: The grids of the weight search (``--search``) and their names in the variant tables.
SEARCH_GRIDS = {"H": "hybrid", "S": "supervised", "Y": "yolo-r1-both", "O": "objects-r1-both",
                "C": "cells-r1-both"}
#: Fusions of three or four grids, ``(grid, weight)``: the registered ``aligned`` is the last.
MULTI_FUSIONS = (
    (("hybrid", 0.3), ("supervised", 0.2), ("cells-r1-both", 0.5)),
    (("hybrid", 0.3), ("yolo-r1-both", 0.2), ("cells-r1-both", 0.5)),
    (("hybrid", 0.2), ("supervised", 0.2), ("objects-r1-both", 0.2), ("cells-r1-both", 0.4)),
    (("yolo-r1-both", 0.3), ("objects-r1-both", 0.3), ("cells-r1-both", 0.4)),
    (("hybrid", 0.1), ("yolo-r1-both", 0.2), ("objects-r1-both", 0.2), ("cells-r1-both", 0.5)),
    (("hybrid", 0.1), ("yolo-r1-sim", 0.2), ("objects-r1-sim", 0.2), ("cells-r1-sim", 0.5)),
    (("hybrid", 0.1), ("yolo-r1-all", 0.2), ("objects-r1-all", 0.2), ("cells-r1-all", 0.5)),
)
Grids = dict[str, NDArray[np.float32]]
OPTIONS = LocOptions()


class Models:
    """The components (pool5 LCF, YOLO, BING) and their cache over the store."""

    def __init__(self, store: ReferenceStore) -> None:
        self.components = ComponentSet(ComponentConfig())
        self.cache = ComponentCache(self.components, store)


class Pair:
    """Components of one prepared pair, loaded once, and the method inputs over them."""

    def __init__(self, models: Models, ref: PreparedImage, qry: PreparedImage) -> None:
        self.ref, self.qry = ref, qry
        self.inputs = MethodInputs(get_method("aligned"), models.components, models.cache,
                                   ref, qry)
        self.q_map, self.r_map = self.inputs.query("lcf"), self.inputs.reference("lcf")
        self.grid = self.inputs.grid


def identity(p: Pair) -> Alignment:
    return Alignment(size_scaling(p.qry.working_size, p.ref.working_size), False, 0, 0, np.nan)


def cells_grid(p: Pair, als: list[Alignment], radius: int) -> NDArray[np.float32]:
    """Per query cell: windowed local distance at its aligned places (the minimum over ``als``;
    :func:`aligned_cell_distance`)."""
    return aligned_cell_distance(p.q_map, p.r_map, [a.query_to_reference for a in als],
                                 radius=radius)


def objects_grids(p: Pair, als: list[Alignment], radius: int
                  ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The hybrid's boxes with local box distances (:func:`compare_objects_locally`): the grid of
    all of them (the hybrid's weights) and of the YOLO boxes alone."""
    local = compare_objects_locally(p.inputs, OPTIONS, [a.query_to_reference for a in als],
                                    radius=radius)
    yolo = local[local.sources == source_code("supervised")]
    return (objects_grid(local, OPTIONS, p.grid),
            loc_grid(yolo.xyxy, yolo.data["loc"], np.ones(len(yolo)), p.grid))


def scaled(g: NDArray[np.float32], how: str) -> NDArray[np.float64]:
    """``g`` scaled per image for the alternative fusions: ``rank`` (each cell's rank / (n - 1),
    ties in order), ``z`` (zero mean, unit deviation)."""
    a = g.astype(np.float64)
    if how == "rank":
        r = np.argsort(np.argsort(a.ravel(), kind="stable"), kind="stable")
        return (r / max(a.size - 1, 1)).reshape(a.shape)
    sd = float(a.std())
    out: NDArray[np.float64] = (a - a.mean()) / (sd if sd > 0 else 1.0)
    return out


def fusion_name(parts: tuple[tuple[str, float], ...]) -> str:
    return "+".join(f"{g}*{w:g}" for g, w in parts)


def variants(p: Pair, detectors: dict[str, ChangeDetector], times: dict[str, float]) -> Grids:
    """Every variant's LOC grid for one pair; adds each one's LOC-stage seconds to ``times``."""
    out: Grids = {}

    def timed(name: str, fn: Callable[[], NDArray[np.float32]]) -> NDArray[np.float32]:
        t0 = time.perf_counter()
        out[name] = fn()
        times[name] = times.get(name, 0.0) + time.perf_counter() - t0
        return out[name]

    for m in REGISTERED:
        timed(m, lambda m=m: detectors[m].detect(p.ref, p.qry).loc)  # type: ignore[misc]
    t0 = time.perf_counter()
    matches = match_keypoints(p.qry.working, p.ref.working)
    al = fit_alignment(matches)
    times["align"] = times.get("align", 0.0) + time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = fit_alignment(matches, model="similarity")
    times["fit-similarity"] = times.get("fit-similarity", 0.0) + time.perf_counter() - t0
    ident = identity(p)
    places = {"": [ident], "-align": [al], "-both": [ident, al], "-sim": [ident, sim],
              "-all": [ident, al, sim]}
    for r in (0, 1, 2):
        for suffix in ("", "-align"):
            timed(f"cells-r{r}{suffix}",
                  lambda r=r, s=suffix: cells_grid(p, places[s], r))  # type: ignore[misc]
    for suffix in ("-both", "-sim", "-all"):
        timed(f"cells-r1{suffix}", lambda s=suffix: cells_grid(p, places[s], 1))  # type: ignore[misc]
    for r, suffixes in ((0, ("", "-align")), (1, ("", "-align", "-both", "-sim", "-all")),
                        (2, ("", "-align"))):
        for suffix in suffixes:
            t0 = time.perf_counter()
            out[f"objects-r{r}{suffix}"], out[f"yolo-r{r}{suffix}"] = objects_grids(
                p, places[suffix], r)
            times[f"objects-r{r}{suffix}"] = (times.get(f"objects-r{r}{suffix}", 0.0)
                                             + time.perf_counter() - t0)
    for objects_name in ("objects-r1", "objects-r1-both", "hybrid"):
        for cells_name in ("cells-r1", "cells-r1-both"):
            for wgt in FUSE_WEIGHTS:
                out[f"{objects_name}+{cells_name}-{wgt}"] = fuse_normalised(
                    [out[objects_name], out[cells_name]], [wgt, 1 - wgt])
    for parts in MULTI_FUSIONS:
        out[fusion_name(parts)] = fuse_normalised([out[g] for g, _ in parts],
                                                  [w for _, w in parts])
    h, c = out["hybrid"], out["cells-r1-both"]
    hn, cn = h / max(float(h.max()), 1e-12), c / max(float(c.max()), 1e-12)
    out["max(hybrid*0.65,cells-r1-both*0.35)"] = np.maximum(0.65 * hn, 0.35 * cn)
    out["hybrid^0.65*cells-r1-both^0.35"] = np.exp(0.65 * np.log(hn + 1e-3)
                                                  + 0.35 * np.log(cn + 1e-3))
    for how in ("rank", "z"):
        for wgt in (0.5, 0.8):
            out[f"{how}:hybrid+cells-r1-both-{wgt}"] = (
                wgt * scaled(h, how) + (1 - wgt) * scaled(c, how)).astype(np.float32)
    out["_aligned"] = np.array(al.found)  # bookkeeping, not a variant
    out["_similarity"] = np.array(sim.found)
    return out


def weight_search(per_pair: dict[str, list[tuple[Grids, NDArray[np.bool_],
                                                 NDArray[np.bool_] | None]]],
                  *, step: float = 0.1, min_cells: float = 0.3
                  ) -> list[tuple[float, dict[str, float], dict[str, float]]]:
    """Every weight vector over :data:`SEARCH_GRIDS` (multiples of ``step`` summing to 1, the
    cells' weight at least ``min_cells``), each grid max-normalised per image: (mean mAP over the
    sets, weights, mAP per set), best first."""
    keys = list(SEARCH_GRIDS)
    n = round(1 / step)
    normed = {s: [({k: g[v] / max(float(g[v].max()), 1e-12) for k, v in SEARCH_GRIDS.items()},
                   t, valid) for g, t, valid in pairs] for s, pairs in per_pair.items()}
    found = []
    for head in itertools.product(range(n + 1), repeat=len(keys) - 1):
        last = n - sum(head)
        if last < round(min_cells * n):
            continue
        w = dict(zip(keys, [x / n for x in (*head, last)], strict=True))
        res = {}
        for s, pairs in normed.items():
            aps = [pair_scores(sum(w[k] * g[k] for k in keys if w[k] > 0), t, valid).ap
                   for g, t, valid in pairs]
            kept = [a for a in aps if a is not None]
            res[s] = 100 * float(np.mean(kept)) if kept else 0.0
        found.append((float(np.mean(list(res.values()))), w, res))
    return sorted(found, key=lambda t: -t[0])


def component_seconds(models: Models, images: list[PreparedImage]) -> float:
    """Mean seconds of a query's LCF + YOLO + BING without the store (models loaded first)."""
    cache = ComponentCache(models.components)
    needed = [models.components[c] for c in ("lcf", "yolo", "bing")]
    cache.ensure(images[0], needed)  # loads the models
    cache.forget(images[0])
    t0 = time.perf_counter()
    for im in images:
        cache.ensure(im, needed)
        cache.forget(im)
    return (time.perf_counter() - t0) / len(images)


SearchPairs = list[tuple[Grids, NDArray[np.bool_], NDArray[np.bool_] | None]]


def run_set(name: str, manifest_path: Path, models: Models, timing_queries: int
            ) -> tuple[dict[str, Metrics], dict[str, float], dict[str, float], SearchPairs]:
    """Every variant's metrics on one set, mean LOC-stage seconds per variant, counts and
    component time, and each pair's :data:`SEARCH_GRIDS` with its truth and valid cells."""
    manifest = load_manifest(manifest_path)
    detectors = {m: ChangeDetector(m, cache=models.cache)
                 for m in REGISTERED}
    per_variant: dict[str, dict[str, PairScores]] = {}
    times: dict[str, float] = {}
    found = {"aligned": 0, "similarity": 0}
    queries: list[PreparedImage] = []
    search: SearchPairs = []
    for pair in manifest.pairs:
        ls = models.components.config.long_side
        ref = prepare_image(pair.reference, long_side=ls)
        qry = prepare_image(pair.query, long_side=ls)
        if len(queries) < timing_queries:
            queries.append(qry)
        grids = variants(Pair(models, ref, qry), detectors, times)
        for k in found:
            found[k] += int(grids.pop(f"_{k}"))
        truth, valid = cell_truth(pair, pixel_truth(pair), grids["hybrid"].shape)
        for v, g in grids.items():
            per_variant.setdefault(v, {})[pair.id] = pair_scores(g, truth, valid)
        search.append(({g: grids[g] for g in SEARCH_GRIDS.values()}, truth, valid))
        models.cache.forget(ref)
        models.cache.forget(qry)
    n = len(manifest)
    mean_times = {k: v / n for k, v in times.items()}
    extra = {"pairs": float(n), "aligned": found["aligned"] / n,
             "similarity": found["similarity"] / n,
             "components_s": component_seconds(models, queries) if queries else 0.0}
    print(f"[{name}] {n} pairs, homography found in {found['aligned']}, similarity in "
          f"{found['similarity']}", file=sys.stderr)
    return {v: summarize(s) for v, s in per_variant.items()}, mean_times, extra, search


def table(metric: str, results: dict[str, dict[str, Metrics]]) -> str:
    sets = list(results)
    names = list(next(iter(results.values())))
    width = max(len(n) for n in names)
    head = f"{metric:<{width}}  " + "  ".join(f"{s:>11}" for s in sets) + "     mean"
    rows = [head, "-" * len(head)]
    for v in names:
        vals = [100 * float(results[s][v].columns()[metric] or 0.0) for s in sets]
        rows.append(f"{v:<{width}}  " + "  ".join(f"{x:>11.1f}" for x in vals)
                    + f"  {np.mean(vals):>7.1f}")
    return "\n".join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--set", action="append", required=True, metavar="NAME=MANIFEST")
    parser.add_argument("--db", type=Path, required=True)
    parser.add_argument("--timing-queries", type=int, default=3)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--search", type=int, default=0, metavar="K",
                        help="also search fusion weights over SEARCH_GRIDS; print the K best")
    args = parser.parse_args()
    sets = dict(s.split("=", 1) for s in args.set)
    models = Models(ReferenceStore(args.db))
    results, timings, extras, search = {}, {}, {}, {}
    for name, path in sets.items():
        results[name], timings[name], extras[name], search[name] = run_set(
            name, Path(path), models, args.timing_queries)
    print(describe())
    for metric in METRIC_NAMES[:4]:
        print(table(metric, results))
        print()
    print("LOC stage, ms per query (components from memory), and components s per query")
    for name in sets:
        t = timings[name]
        print(f"{name}: components {extras[name]['components_s']:.2f} s; homography found "
              f"{100 * extras[name]['aligned']:.0f} %, similarity "
              f"{100 * extras[name]['similarity']:.0f} %; " + ", ".join(
                  f"{k} {1000 * v:.0f}" for k, v in t.items()))
    searched = weight_search(search) if args.search else []
    if searched:
        print(f"\nweight search over {SEARCH_GRIDS}: the {args.search} best of {len(searched)}")
        for mean, w, res in searched[: args.search]:
            print(" ".join(f"{k} {v:.1f}" for k, v in w.items()) + ": "
                  + " ".join(f"{s} {v:.1f}" for s, v in res.items()) + f"; mean {mean:.2f}")
    if args.json is not None:
        metrics = {s: {v: m.to_json() for v, m in r.items()} for s, r in results.items()}
        args.json.write_text(json.dumps({"metrics": metrics, "loc_s": timings, "extra": extras,
                                         "search": searched}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
