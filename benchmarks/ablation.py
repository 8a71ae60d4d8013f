"""Ablation of the ideas beyond the paper (issue 11) on every development set.

Each development set is a pair manifest: the three CDnet sequences (``objchange dataset cdnet``,
see benchmarks/README.md for the commands) and the KITTI development benchmark
(make_dev_benchmark.py). Every image's components (LCF map, YOLO, BING) come from one shared
store (``--db``), computed once; the LOC stage of every variant then runs on them here. Printed:
one table per metric (mAP, mAP@10/20/50), a row per variant, a column per development set, and
the mean LOC-stage time per query (alignment included) beside the mean time of the query's
components (LCF + YOLO + BING, measured without the store on the first queries of each set).

Variants (``name``: what is on):
- paper ``hybrid``, ``supervised``, ``unsupervised``, ``pointwise`` and the registered ``aligned``
  (:class:`ChangeDetector`; ``aligned`` is the variant ``hybrid+cells-r1-both-0.5``);
- ``cells-rR[-align]``: every query cell against the reference cells within R cells of its place
  (aligned by the ORB + RANSAC homography with ``-align``, else the identity);
- ``objects-rR[-align]``: the hybrid's boxes (YOLO weight 1, BING 1/20), each compared with the
  reference's mean feature over the same box at its aligned place, shifted up to R cells;
- ``-both``: the minimum over the identity and the homography; ``cells16`` / ``objects16``
  (``--fine``): the same on conv5_3 (stride 16) maps;
- ``OBJECTS+CELLS-A``: A x OBJECTS / max + (1 - A) x CELLS / max per image
  (:func:`objchange.core.local_loc.fuse_normalised`); OBJECTS ``hybrid`` is the paper's grid.

Run: .venv/bin/python benchmarks/ablation.py --db /tmp/research/store.sqlite
     --set pedestrians=/tmp/research/pedestrians.json ... [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from machine import describe
from objchange.components.base import ComponentConfig, ComponentSet
from objchange.components.bing.selection import select_indices, select_proposals
from objchange.components.cache import ComponentCache
from objchange.core.align import Alignment, estimate_alignment, size_scaling, transform_boxes
from objchange.core.boxes import Boxes, concatenate
from objchange.core.grid import CELL_SIZE, Grid, grid_shape_for
from objchange.core.loc import SourceWeights, loc_grid, nearest_neighbour_distance
from objchange.core.local_loc import aligned_cell_distance, fuse_normalised, local_box_distance
from objchange.core.prepare import PreparedImage, prepare_image
from objchange.detector import ChangeDetector
from objchange.eval.ground_truth import cell_truth, pixel_truth
from objchange.eval.metrics import METRIC_NAMES, Metrics, summarize
from objchange.eval.protocol import PairScores, pair_scores
from objchange.io.manifest import load_manifest
from objchange.io.store import ReferenceStore

PAPER = ("hybrid", "supervised", "unsupervised", "pointwise")
REGISTERED = (*PAPER, "aligned")
FUSE_WEIGHTS = (0.5, 0.65, 0.8)
Grids = dict[str, NDArray[np.float32]]


class Models:
    """The components (pool5 and, with ``fine``, conv5_3 LCFs; YOLO; BING) and their cache."""

    def __init__(self, store: ReferenceStore, *, fine: bool) -> None:
        self.components = ComponentSet(ComponentConfig())
        self.cache = ComponentCache(store, long_side=self.components.config.long_side)
        self.fine = ComponentSet(ComponentConfig(layer="conv5_3")) if fine else None

    def get(self, image: PreparedImage, name: str, *, fine: bool = False) -> Any:
        components = self.fine if fine else self.components
        if components is None:
            raise ValueError("the conv5_3 variants need --fine")
        return self.cache.get(image, components[name])


class Pair:
    """Components of one prepared pair, loaded once."""

    def __init__(self, models: Models, ref: PreparedImage, qry: PreparedImage) -> None:
        self.ref, self.qry = ref, qry
        self.q_map, self.r_map = models.get(qry, "lcf"), models.get(ref, "lcf")
        self.q_int, self.r_int = self.q_map.integral(), self.r_map.integral()
        self.q_yolo, self.r_yolo = models.get(qry, "yolo"), models.get(ref, "yolo")
        self.q_bing, self.r_bing = models.get(qry, "bing"), models.get(ref, "bing")
        self.has_fine = models.fine is not None
        if self.has_fine:
            self.q_fine = models.get(qry, "lcf", fine=True)
            self.r_fine = models.get(ref, "lcf", fine=True)
            self.q_fine_int, self.r_fine_int = self.q_fine.integral(), self.r_fine.integral()
        w, h = qry.working_size
        self.grid = Grid((float(w), float(h)), grid_shape_for(w, h, cell_size=CELL_SIZE))


def identity(p: Pair) -> Alignment:
    return Alignment(size_scaling(p.qry.working_size, p.ref.working_size), False, 0, 0, np.nan)


def cells_grid(p: Pair, als: list[Alignment], radius: int, *, fine: bool = False
               ) -> NDArray[np.float32]:
    """Per query cell: windowed local distance at its aligned places (the minimum over ``als``;
    :func:`aligned_cell_distance`); ``fine``: on the stride-16 conv5_3 maps, each LOC cell the
    maximum of its 2 x 2 sub-cells."""
    q_map, r_map = (p.q_fine, p.r_fine) if fine else (p.q_map, p.r_map)
    out = aligned_cell_distance(q_map, r_map, [a.query_to_reference for a in als], radius=radius)
    if fine:
        h, w = out.shape
        out = out[: h // 2 * 2, : w // 2 * 2].reshape(h // 2, 2, w // 2, 2).max(axis=(1, 3))
    if out.shape != p.grid.shape:
        raise ValueError(f"LCF grid {out.shape} differs from the LOC grid {p.grid.shape}")
    return out


def objects_grid(p: Pair, als: list[Alignment], radius: int, *, fine: bool = False
                 ) -> NDArray[np.float32]:
    """The hybrid's boxes with local box distances (global NN for boxes mapped outside)."""
    parts: list[tuple[Boxes, NDArray[np.float32]]] = []
    q_bing = p.q_bing.filter_area(min_area=5000, max_area=20000)
    r_bing = select_proposals(p.r_bing)
    for boxes, ref_boxes, is_bing in ((p.q_yolo, p.r_yolo, False), (q_bing, r_bing, True)):
        if len(boxes) == 0:
            continue
        q_int, r_int = (p.q_fine_int, p.r_fine_int) if fine else (p.q_int, p.r_int)
        feats = q_int.box_means(boxes.xyxy)
        dist = np.full(len(boxes), np.inf, np.float32)
        for al in als:
            mapped = transform_boxes(al.query_to_reference, boxes.xyxy)
            d, valid = local_box_distance(feats, r_int, mapped, radius=radius * (2 if fine else 1),
                                          step=16.0 if fine else 32.0)
            if not valid.all():
                ref_feats = (r_int.box_means(ref_boxes.xyxy) if len(ref_boxes)
                             else np.zeros((0, feats.shape[1]), np.float32))
                d[~valid] = nearest_neighbour_distance(feats[~valid], ref_feats)[0]
            dist = np.minimum(dist, d)
        if is_bing:
            by_loc = np.lexsort((np.arange(dist.size), -dist))
            boxes, dist = boxes[by_loc], dist[by_loc]
            keep = select_indices(boxes)
            boxes, dist = boxes[keep], dist[keep]
        parts.append((boxes, dist))
    if not parts:
        return np.zeros(p.grid.shape, np.float32)
    objects = concatenate([b for b, _ in parts])
    loc = np.concatenate([d for _, d in parts])
    return loc_grid(objects.xyxy, loc, SourceWeights().of(objects), p.grid)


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
    al = estimate_alignment(p.qry.working, p.ref.working)
    t_align = time.perf_counter() - t0
    times["align"] = times.get("align", 0.0) + t_align
    ident = identity(p)
    for r in (0, 1, 2):
        timed(f"cells-r{r}", lambda r=r: cells_grid(p, [ident], r))  # type: ignore[misc]
        timed(f"cells-r{r}-align", lambda r=r: cells_grid(p, [al], r))  # type: ignore[misc]
    timed("cells-r1-both", lambda: cells_grid(p, [ident, al], 1))
    if p.has_fine:
        timed("cells16-r1", lambda: cells_grid(p, [ident], 1, fine=True))
        timed("cells16-r2", lambda: cells_grid(p, [ident], 2, fine=True))
    for r in (0, 1, 2):
        timed(f"objects-r{r}", lambda r=r: objects_grid(p, [ident], r))  # type: ignore[misc]
        timed(f"objects-r{r}-align", lambda r=r: objects_grid(p, [al], r))  # type: ignore[misc]
    timed("objects-r1-both", lambda: objects_grid(p, [ident, al], 1))
    if p.has_fine:
        timed("objects16-r1", lambda: objects_grid(p, [ident], 1, fine=True))
    for objects_name in ("objects-r1", "objects-r1-both", "objects16-r1", "hybrid"):
        for cells_name in ("cells-r1", "cells-r1-both", "cells16-r1", "cells16-r2"):
            for wgt in FUSE_WEIGHTS:
                if objects_name in out and cells_name in out:
                    out[f"{objects_name}+{cells_name}-{wgt}"] = fuse_normalised(
                        [out[objects_name], out[cells_name]], [wgt, 1 - wgt])
    out["_aligned"] = np.array(al.found)  # bookkeeping, not a variant
    return out


def component_seconds(models: Models, images: list[PreparedImage]) -> float:
    """Mean seconds of a query's LCF + YOLO + BING without the store (models loaded first)."""
    cache = ComponentCache(None, long_side=models.components.config.long_side)
    needed = [models.components[c] for c in ("lcf", "yolo", "bing")]
    cache.ensure(images[0], needed)  # loads the models
    cache.forget(images[0])
    t0 = time.perf_counter()
    for im in images:
        cache.ensure(im, needed)
        cache.forget(im)
    return (time.perf_counter() - t0) / len(images)


def run_set(name: str, manifest_path: Path, models: Models, timing_queries: int
            ) -> tuple[dict[str, Metrics], dict[str, float], dict[str, float]]:
    manifest = load_manifest(manifest_path)
    detectors = {m: ChangeDetector(m, components=models.components, cache=models.cache)
                 for m in REGISTERED}
    per_variant: dict[str, dict[str, PairScores]] = {}
    times: dict[str, float] = {}
    aligned = 0
    queries: list[PreparedImage] = []
    for pair in manifest.pairs:
        ls = models.components.config.long_side
        ref = prepare_image(pair.reference, long_side=ls)
        qry = prepare_image(pair.query, long_side=ls)
        if len(queries) < timing_queries:
            queries.append(qry)
        grids = variants(Pair(models, ref, qry), detectors, times)
        aligned += int(grids.pop("_aligned"))
        truth, valid = cell_truth(pair, pixel_truth(pair), grids["hybrid"].shape)
        for v, g in grids.items():
            per_variant.setdefault(v, {})[pair.id] = pair_scores(g, truth, valid)
        models.cache.forget(ref)
        models.cache.forget(qry)
    n = len(manifest)
    mean_times = {k: v / n for k, v in times.items()}
    extra = {"pairs": float(n), "aligned": aligned / n,
             "components_s": component_seconds(models, queries) if queries else 0.0}
    print(f"[{name}] {n} pairs, alignment found in {aligned}", file=sys.stderr)
    return {v: summarize(s) for v, s in per_variant.items()}, mean_times, extra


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
    parser.add_argument("--fine", action="store_true",
                        help="also the conv5_3 (stride 16) variants (one more VGG pass per image)")
    args = parser.parse_args()
    sets = dict(s.split("=", 1) for s in args.set)
    models = Models(ReferenceStore(args.db), fine=args.fine)
    results, timings, extras = {}, {}, {}
    for name, path in sets.items():
        results[name], timings[name], extras[name] = run_set(name, Path(path), models,
                                                             args.timing_queries)
    print(describe())
    for metric in METRIC_NAMES[:4]:
        print(table(metric, results))
        print()
    print("LOC stage, ms per query (components from memory), and components s per query")
    for name in sets:
        t = timings[name]
        print(f"{name}: components {extras[name]['components_s']:.2f} s; alignment found "
              f"{100 * extras[name]['aligned']:.0f} %; " + ", ".join(
                  f"{k} {1000 * v:.0f}" for k, v in t.items()))
    if args.json is not None:
        metrics = {s: {v: m.to_json() for v, m in r.items()} for s, r in results.items()}
        args.json.write_text(json.dumps({"metrics": metrics, "loc_s": timings, "extra": extras},
                                        indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
