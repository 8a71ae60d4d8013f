"""Pixel F1 of the pixel-level refinements of written LOC grids, and their time (issue 21).

For each method's grids of an evaluated manifest (``OUT/predictions/<method>/<pair>.npy``, from
``objchange evaluate``), every variant below makes a pixel-level map from the grid and the query
image as given; the set-level pixel F1 and the mean per-image F1 are those of
:mod:`objchange.eval.pixel` (don't-care pixels excluded). ``cells`` is the staircase (each pixel
its cell's LOC), the metric without refinement.

    PYTHONPATH=src python benchmarks/refine_pixels.py MANIFEST OUT --methods aligned,pointwise \\
        [--variants cells,bilinear,guided] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import read_image
from objchange.core.refine import RefineOptions, refine_loc, upsample_cells
from objchange.eval.ground_truth import pixel_truth
from objchange.eval.pixel import PixelF1, map_counts
from objchange.eval.scoring import load_prediction
from objchange.io.manifest import load_manifest

Refiner = Callable[[NDArray[np.float32], NDArray[np.uint8]], NDArray[np.float32]]


def superpixel_mean(labels: NDArray[np.integer], values: NDArray[np.float32]
                    ) -> NDArray[np.float32]:
    """Each pixel: the mean of ``values`` over its superpixel."""
    flat = labels.ravel()
    sums = np.bincount(flat, weights=values.ravel())
    counts = np.bincount(flat)
    return (sums / np.maximum(counts, 1))[flat].reshape(values.shape).astype(np.float32)


def slic(loc: NDArray[np.float32], image: NDArray[np.uint8], size: int = 16
         ) -> NDArray[np.float32]:
    import cv2

    seg = cv2.ximgproc.createSuperpixelSLIC(cv2.cvtColor(image, cv2.COLOR_RGB2LAB),
                                            cv2.ximgproc.SLICO, size)
    seg.iterate(5)
    smooth = upsample_cells(loc, (image.shape[1], image.shape[0]))
    return superpixel_mean(seg.getLabels(), smooth)


def felzenszwalb(loc: NDArray[np.float32], image: NDArray[np.uint8]) -> NDArray[np.float32]:
    from skimage.segmentation import felzenszwalb as fz

    labels = fz(image, scale=100, sigma=0.8, min_size=50)
    return superpixel_mean(labels, upsample_cells(loc, (image.shape[1], image.shape[0])))


def staircase(loc: NDArray[np.float32], image: NDArray[np.uint8]) -> NDArray[np.float32]:
    from objchange.render.pictures import upsample

    return np.asarray(upsample(loc, image.shape[1], image.shape[0]), dtype=np.float32)


def guided(**kw: object) -> Refiner:
    options = RefineOptions(**kw)  # type: ignore[arg-type]
    return lambda loc, image: refine_loc(loc, image, options)


VARIANTS: dict[str, Refiner] = {
    "cells": staircase,
    "bilinear": lambda loc, image: upsample_cells(loc, (image.shape[1], image.shape[0])),
    "guided": guided(),
    "guided-gray": guided(color=False),
    "guided-r1": guided(radius=1.0),
    "guided-r0.25": guided(radius=0.25),
    "guided-r0.5": guided(radius=0.5),
    "guided-r0.75": guided(radius=0.75),
    "guided-r1.5": guided(radius=1.5),
    "guided-r2": guided(radius=2.0),
    "guided-r3": guided(radius=3.0),
    "guided-r1-gray": guided(radius=1.0, color=False),
    "guided-r2-gray": guided(radius=2.0, color=False),
    "guided-r2-eps1e-2": guided(radius=2.0, eps=1e-2),
    "guided-r2-eps1e-4": guided(radius=2.0, eps=1e-4),
    "guided-r2-detail4": guided(radius=2.0, detail=4),
    "guided-r2-eps1e-4-detail4": guided(radius=2.0, eps=1e-4, detail=4),
    "guided-r2-eps1e-4-detail2": guided(radius=2.0, eps=1e-4, detail=2),
    "guided-r1-eps1e-4-detail4": guided(radius=1.0, eps=1e-4, detail=4),
    "guided-eps1e-2": guided(eps=1e-2),
    "guided-eps1e-4": guided(eps=1e-4),
    "guided-detail16": guided(detail=16),
    "guided-exact": guided(detail=0),
    "slic16": slic,
    "felzenszwalb": felzenszwalb,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path)
    parser.add_argument("out", type=Path, help="an evaluate output folder")
    parser.add_argument("--methods", default="aligned,pointwise")
    parser.add_argument("--variants", default="cells,bilinear,guided")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    manifest = load_manifest(args.manifest)
    methods, variants = args.methods.split(","), args.variants.split(",")
    acc = {(m, v): PixelF1() for m in methods for v in variants}
    seconds = dict.fromkeys(variants, 0.0)
    for pair in manifest.pairs:
        truth = pixel_truth(pair)
        image = read_image(pair.query)
        for m in methods:
            loc = load_prediction(args.out / "predictions" / m / f"{pair.file_name}.npy",
                                  pair.id).astype(np.float32)
            for v in variants:
                start = time.perf_counter()
                values = VARIANTS[v](loc, image)
                seconds[v] += time.perf_counter() - start
                acc[m, v].update_counts(pair.id, map_counts(values, truth.change, truth.valid))
    rows = []
    for (m, v), a in acc.items():
        metrics = a.compute()
        f1 = None if metrics.best is None else metrics.best.F1
        rows.append({"method": m, "variant": v, "F1": f1, "F1_per_image": metrics.f1_per_image,
                     "ms_per_map": 1000 * seconds[v] / (len(manifest.pairs) * len(methods))})
        print(f"{m:14s} {v:16s} F1 {f1:.3f}  F1/img {metrics.f1_per_image:.3f}  "
              f"{rows[-1]['ms_per_map']:.1f} ms")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
