"""Normalisations of a pair's LCF maps and of its LOC, on the union of the dev sets (issue 21).

Each variant re-runs ``--methods`` (``objchange evaluate``'s own code, in this process, the
components read from ``--db``; nothing is recomputed) with the LCF maps that every method reads
transformed, or with ``aligned``'s local window changed, writes ``OUT/VARIANT/SET`` and prints
each set's cell mAP and pixel F1 of the pixel-level maps per method, and the mean over the sets:

- ``base``: main's maps (a check: the figures of ``/work/devdata/before-SET``);
- ``center``: each map minus its own mean cell (per channel, over its cells), each cell
  L2-normalised again: what the whole image shares (light, season, camera) is removed;
- ``zscore``: each channel of each map minus its mean and divided by its standard deviation over
  the map's cells, each cell L2-normalised again;
- ``pair-center``: both maps minus the mean cell of the *pair* (the two maps' cells together),
  L2-normalised again: symmetric in the two images;
- ``radiusN``: ``aligned``'s local window (cells and boxes) of N cells (1 on main);
- ``shiftF``: ``aligned`` given one more map, the size scaling then the reference translation
  (up to 1 cell vertically, F of the width horizontally) with the smallest median cell distance;
- ``w=H/Y/O/C``: ``aligned``'s fusion weights (hybrid, local YOLO, local boxes, local cells;
  0.1/0.2/0.2/0.5 on main);
- ``cellsN``: ``aligned``'s local cells with a window of N cells, its boxes with 1;
- ``mixN[@W]``: ``aligned``'s local cells the max-normalised 1-cell and N-cell grids weighted
  W (default 0.5) and 1 - W;
- ``A+B``: the variants A and B together;
- ``adaptiveN``: that window 1 cell where ``aligned`` finds a homography, else N cells.

The patches of ``aligned``'s local cells (its ``aligned_cell_distance``) apply to its code before
issue 21's third session: run them on that ``src`` (``git archive 675c23c src | tar -x -C DIR``,
``PYTHONPATH=DIR/src:benchmarks``).

``--calibrate`` instead scores the per-pair calibrations of written results (no method runs):
each pair's grid and pixel map replaced by its z-score or by its rank within the pair (the
pixel threshold is one for the set, so this moves the pixel F1; the per-pair cell AP of a
monotone transform cannot change).

    PYTHONPATH=src python benchmarks/pair_normalisation.py OUT --db STORE \\
        --sets pedestrians=/work/devdata/pedestrians.json,... --variants base,center
    PYTHONPATH=src python benchmarks/pair_normalisation.py OUT --calibrate \\
        --sets pedestrians=/work/devdata/pedestrians.json:/work/devdata/before-pedestrians,...
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

import objchange.methods.aligned as aligned
from machine import describe
from objchange.components.config import ComponentConfig
from objchange.core.integral import FeatureMap
from objchange.core.local_loc import fuse_normalised
from objchange.eval.scoring import score_prediction_sets
from objchange.io.manifest import load_manifest
from objchange.methods.options import LocOptions
from objchange.methods.registry import MethodInputs
from objchange.run.evaluation import evaluate_methods
from objchange.run.spec import ExperimentSpec

Transform = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _unit(x: np.ndarray) -> np.ndarray:
    """(C, H, W) with each cell L2-normalised (zero cells stay zero)."""
    n = np.linalg.norm(x, axis=0, keepdims=True)
    return (x / np.maximum(n, 1e-12)).astype(np.float32)


def _center(q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (_unit(q - q.mean(axis=(1, 2), keepdims=True)),
            _unit(r - r.mean(axis=(1, 2), keepdims=True)))


def _zscore_one(x: np.ndarray) -> np.ndarray:
    sd = x.std(axis=(1, 2), keepdims=True)
    return _unit((x - x.mean(axis=(1, 2), keepdims=True)) / np.maximum(sd, 1e-6))


def _zscore(q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _zscore_one(q), _zscore_one(r)


def _pair_center(q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cells = np.concatenate([q.reshape(q.shape[0], -1), r.reshape(r.shape[0], -1)], axis=1)
    mean = cells.mean(axis=1)[:, None, None]
    return _unit(q - mean), _unit(r - mean)


TRANSFORMS: dict[str, Transform] = {"center": _center, "zscore": _zscore,
                                    "pair-center": _pair_center}


def patch_lcf(transform: Transform) -> None:
    """Make every method's ``lcf`` of both images the transformed pair (made once per pair)."""
    original = MethodInputs._get
    made: dict[tuple[int, int], tuple[Any, Any, FeatureMap, FeatureMap]] = {}

    def get(self: MethodInputs, image: Any, name: str, *, persist: bool) -> Any:
        if name != "lcf":
            return original(self, image, name, persist=persist)
        q = original(self, self.query_image, name, persist=False)
        r = original(self, self.reference_image, name, persist=True)
        key = (id(q), id(r))
        if key not in made:
            if len(made) > 8:
                made.clear()
            tq, tr = transform(q.data, r.data)
            made[key] = (q, r, FeatureMap(tq, q.stride), FeatureMap(tr, r.stride))
        return made[key][2] if image is self.query_image else made[key][3]

    MethodInputs._get = get  # type: ignore[method-assign]


def f1(metrics: Any) -> float | None:
    best = metrics.pixel.best if metrics.pixel is not None else None
    return None if best is None else float(best.F1)


def patch_window(radius: int) -> None:
    """Make ``aligned``'s window 1 cell where a homography is found, else ``radius`` cells."""
    fit = aligned.fit_alignment

    def fit_and_choose(matches: Any) -> Any:
        alignment = fit(matches)
        aligned.WINDOW_RADIUS = 1 if alignment.found else radius
        return alignment

    aligned.fit_alignment = fit_and_choose  # type: ignore[assignment]


def feature_shift(query: FeatureMap, reference: FeatureMap, fraction: float
                  ) -> tuple[int, int]:
    """The cell translation ``(di, dj)`` of the reference (|di| <= 1, |dj| <= ``fraction`` of
    the width) that minimises the median distance between each query cell and the reference
    cell it lands on (over the cells that land inside; (0, 0) when the grids differ)."""
    if query.grid_shape != reference.grid_shape:
        return 0, 0
    q, r = query.data, reference.data
    _, h, w = q.shape
    best, shift = np.inf, (0, 0)
    for di in range(-min(1, h - 1), min(1, h - 1) + 1):
        for dj in range(-int(fraction * w), int(fraction * w) + 1):
            qs = q[:, max(0, -di):h - max(0, di), max(0, -dj):w - max(0, dj)]
            rs = r[:, max(0, di):h - max(0, -di), max(0, dj):w - max(0, -dj)]
            if qs.shape[1] * qs.shape[2] < 0.5 * h * w:
                continue
            d = float(np.median(np.sqrt(((qs - rs) ** 2).sum(axis=0))))
            if d < best:
                best, shift = d, (di, dj)
    return shift


def patch_shift(fraction: float) -> None:
    """Give ``aligned`` one more query-to-reference map: the size scaling followed by the
    reference translation of :func:`feature_shift` (cells and boxes)."""
    cells, boxes = aligned.aligned_cell_distance, aligned.compare_objects_locally

    def shifted(maps: list[Any], q: FeatureMap, r: FeatureMap) -> list[Any]:
        di, dj = feature_shift(q, r, fraction)
        if (di, dj) == (0, 0):
            return list(maps)
        move = np.array([[1, 0, dj * r.stride], [0, 1, di * r.stride], [0, 0, 1]])
        return [*maps, move @ np.asarray(maps[0], dtype=np.float64)]

    def cell_distance(q: FeatureMap, r: FeatureMap, maps: Any, *, radius: int = 1) -> Any:
        return cells(q, r, shifted(maps, q, r), radius=radius)

    def objects_locally(inputs: MethodInputs, options: Any, maps: Any, *, radius: int) -> Any:
        more = shifted(maps, inputs.query("lcf"), inputs.reference("lcf"))
        return boxes(inputs, options, more, radius=radius)

    aligned.aligned_cell_distance = cell_distance  # type: ignore[assignment]
    aligned.compare_objects_locally = objects_locally  # type: ignore[assignment]


def patch_cell_radius(window: int) -> None:
    """Make ``aligned``'s local cells use a window of ``window`` cells (its boxes keep theirs)."""
    cells = aligned.aligned_cell_distance

    def cell_distance(q: FeatureMap, r: FeatureMap, maps: Any, *, radius: int = 1) -> Any:
        return cells(q, r, maps, radius=window)

    aligned.aligned_cell_distance = cell_distance  # type: ignore[assignment]


def patch_cell_mix(window: int, weight: float = 0.5) -> None:
    """Make ``aligned``'s local cells its 1-cell and ``window``-cell grids, each divided by its
    maximum, weighted ``weight`` and ``1 - weight``."""
    cells = aligned.aligned_cell_distance

    def cell_distance(q: FeatureMap, r: FeatureMap, maps: Any, *, radius: int = 1) -> Any:
        return fuse_normalised([cells(q, r, maps, radius=radius),
                                cells(q, r, maps, radius=window)], [weight, 1 - weight])

    aligned.aligned_cell_distance = cell_distance  # type: ignore[assignment]


def apply_variant(part: str) -> None:
    """Install one variant's patch (``--variants`` joins several with ``+``)."""
    if part in TRANSFORMS:
        patch_lcf(TRANSFORMS[part])
    elif part.startswith("radius"):
        aligned.WINDOW_RADIUS = int(part.removeprefix("radius"))
    elif part.startswith("w="):
        values = [float(x) for x in part.removeprefix("w=").split("/")]
        aligned.FUSION_WEIGHTS = MappingProxyType(dict(zip(aligned.FUSION_WEIGHTS, values,
                                                           strict=True)))
    elif part.startswith("mix"):
        window, _, weight = part.removeprefix("mix").partition("@")
        patch_cell_mix(int(window), float(weight or 0.5))
    elif part.startswith("cells"):
        patch_cell_radius(int(part.removeprefix("cells")))
    elif part.startswith("shift"):
        patch_shift(float(part.removeprefix("shift")))
    elif part.startswith("adaptive"):
        patch_window(int(part.removeprefix("adaptive")))
    elif part != "base":
        raise SystemExit(f"--variants: unknown variant {part!r}")


def run_variant(variant: str, sets: dict[str, Path], out: Path, db: Path,
                methods: tuple[str, ...]) -> dict[str, dict[str, dict[str, float | None]]]:
    for part in variant.split("+"):
        apply_variant(part)
    table: dict[str, dict[str, dict[str, float | None]]] = {}
    for name, manifest_path in sets.items():
        manifest = load_manifest(manifest_path)
        spec = ExperimentSpec(methods=methods, config=ComponentConfig(), options=LocOptions(),
                              store=db.resolve(), out=(out / variant / name).resolve(),
                              pictures=False)
        t0 = time.monotonic()
        done = evaluate_methods(spec, manifest, progress=False)
        table[name] = {m: {"mAP": v.mean_ap, "F1": f1(v)}
                       for m, v in done.metrics.items()}
        print(f"{variant} {name}: {time.monotonic() - t0:.0f} s "
              + json.dumps(table[name]), flush=True)
    return table


def _calibrated(src: Path, dst: Path, how: str) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for f in src.glob("*.npy"):
        x = np.load(f).astype(np.float64)
        if how == "zscore":
            y = (x - x.mean()) / max(float(x.std()), 1e-9)
        else:
            y = np.argsort(np.argsort(x, axis=None)).reshape(x.shape) / max(x.size - 1, 1)
        np.save(dst / f.name, y.astype(np.float32))


def calibrate(specs: dict[str, tuple[Path, Path]], out: Path, methods: tuple[str, ...]
              ) -> dict[str, dict[str, dict[str, float | None]]]:
    table: dict[str, dict[str, dict[str, float | None]]] = {}
    for name, (manifest_path, folder) in specs.items():
        manifest = load_manifest(manifest_path)
        grids, pixels = {}, {}
        for m in methods:
            grids[m] = folder / "predictions" / m
            pixels[m] = folder / "pixels" / m
            for how in ("zscore", "rank"):
                for kind, target in (("predictions", grids), ("pixels", pixels)):
                    dst = out / "calibrate" / name / kind / f"{m}-{how}"
                    _calibrated(folder / kind / m, dst, how)
                    target[f"{m} {how}"] = dst
        scores = score_prediction_sets(manifest, grids, pixel_folders=pixels)
        table[name] = {k: {"mAP": v.mean_ap, "F1": f1(v)}
                       for k, v in scores.items()}
        print(f"calibrate {name}: " + json.dumps(table[name]), flush=True)
    return table


def print_table(variant: str, table: dict[str, dict[str, dict[str, float | None]]]) -> None:
    names = list(table)
    rows = list(dict.fromkeys(r for t in table.values() for r in t))
    print(f"\n{variant}: cell mAP % / pixel F1")
    print("| method | " + " | ".join(names) + " | mean |")
    print("|---|" + "---:|" * (len(names) + 1))
    for row in rows:
        cells, maps, f1s = [], [], []
        for n in names:
            v = table[n].get(row, {})
            mp, fv = v.get("mAP"), v.get("F1")
            cells.append(f"{100 * mp:.1f} / {fv:.3f}" if mp is not None and fv is not None
                         else "-")
            maps.append(mp)
            f1s.append(fv)
        mean = (f"{100 * np.mean(maps):.1f} / {np.mean(f1s):.3f}"
                if None not in maps and None not in f1s else "-")
        print(f"| {variant} {row} | " + " | ".join(cells) + f" | {mean} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--db", type=Path, default=Path("/work/devdata/store.sqlite"))
    parser.add_argument("--sets", required=True,
                        help="NAME=MANIFEST[,...]; with --calibrate NAME=MANIFEST:EVALUATED")
    parser.add_argument("--variants", default="base")
    parser.add_argument("--methods", default="aligned,pointwise")
    parser.add_argument("--calibrate", action="store_true")
    args = parser.parse_args()
    print(describe())
    methods = tuple(args.methods.split(","))
    pairs = [s.split("=", 1) for s in args.sets.split(",")]
    if args.calibrate:
        specs = {n: (Path(v.rsplit(":", 1)[0]), Path(v.rsplit(":", 1)[1])) for n, v in pairs}
        print_table("calibrate", calibrate(specs, args.out, methods))
        return
    sets = {n: Path(v) for n, v in pairs}
    for variant in args.variants.split(","):
        print_table(variant, run_variant(variant, sets, args.out, args.db, methods))


if __name__ == "__main__":
    main()
