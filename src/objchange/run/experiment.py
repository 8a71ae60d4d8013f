"""The paper's experiment: every pair of a manifest through every method, scored and reported.

Work is split into tasks that run the same way serially, in local worker processes or on a Dask
distributed cluster:

1. one *image task* per distinct image: its components (LCF map, proposals, keypoints) for all
   requested methods, computed once into the store (skipped when already there);
2. one *pair task* per pair: every method's LOC grid from the stored components, written to
   ``OUT/predictions/<method>/<pair id>.npy``, and the pair's pictures for the report.

Every output is written atomically and a pair task whose outputs exist is skipped, so an
interrupted run resumes where it stopped and recomputes nothing. Metrics are computed from the
written grids (:mod:`objchange.eval.scoring`), so serial, worker and Dask runs score identically.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from objchange.analysis import AnalysisConfig, Analyzer, Component, prepare_image
from objchange.detector import METHOD_COMPONENTS, ChangeDetector, Method
from objchange.io import atomic
from objchange.io.manifest import Manifest, Pair
from objchange.run.progress import Progress

PAIR_PICTURES = ("query.jpg", "reference.jpg", "truth.png")
THUMBNAIL_WIDTH = 480


@dataclass(frozen=True)
class ExperimentSpec:
    """What to run: the methods, the models and LOC options, the store, the output folder."""

    methods: tuple[Method, ...]
    config: AnalysisConfig
    detector_options: dict[str, Any] = field(default_factory=dict)
    store: Path = Path("store.sqlite")
    out: Path = Path("out")
    min_fraction: float = 0.0

    @property
    def components(self) -> tuple[Component, ...]:
        return tuple(dict.fromkeys(c for m in self.methods for c in METHOD_COMPONENTS[m]))

    def prediction_path(self, method: str, pair_id: str) -> Path:
        return self.out / "predictions" / method / f"{pair_id}.npy"

    def picture_path(self, pair_id: str, name: str) -> Path:
        return self.out / "pairs" / pair_id / name

    def pair_outputs(self, pair_id: str) -> list[Path]:
        paths = [self.prediction_path(m, pair_id) for m in self.methods]
        paths += [self.picture_path(pair_id, f"{m}.jpg") for m in self.methods]
        paths += [self.picture_path(pair_id, n) for n in PAIR_PICTURES]
        return paths


# Per-process state: the analyzer (models, store connection) of a spec, reused across tasks.
_ANALYZERS: dict[tuple[AnalysisConfig, str], Analyzer] = {}


def _analyzer(spec: ExperimentSpec) -> Analyzer:
    from objchange.io.store import ReferenceStore

    key = (spec.config, str(spec.store))
    if key not in _ANALYZERS:
        _ANALYZERS[key] = Analyzer(spec.config, ReferenceStore(spec.store))
    return _ANALYZERS[key]


def image_task(spec: ExperimentSpec, path: str) -> str:
    """Compute (or find) every component of one image in the store; returns its path."""
    analyzer = _analyzer(spec)
    image = prepare_image(path, long_side=spec.config.long_side, name=f"image {path}")
    analyzer.analyse(image, spec.components)
    analyzer.forget(image)
    return path


def pair_task(spec: ExperimentSpec, pair: Pair) -> str:
    """Every method's LOC grid and overlay for one pair, written atomically; returns its id."""
    from objchange.eval.ground_truth import truth_grid
    from objchange.render.outputs import overlay_picture
    from objchange.render.pictures import encode_png, mask_image

    analyzer = _analyzer(spec)
    long_side = spec.config.long_side
    reference = prepare_image(pair.reference, long_side=long_side,
                              name=f"pair {pair.id!r} reference")
    query = prepare_image(pair.query, long_side=long_side, name=f"pair {pair.id!r} query")
    results = {}
    for method in spec.methods:
        detector = ChangeDetector(method, analyzer=analyzer, **spec.detector_options)
        results[method] = detector.detect(reference, query)
    for method, result in results.items():
        atomic.write_bytes(spec.picture_path(pair.id, f"{method}.jpg"),
                           _jpeg(overlay_picture(result, query.rgb)))
    truth = truth_grid(pair, results[spec.methods[0]].loc.shape, min_fraction=spec.min_fraction)
    width, height = query.image_size
    atomic.write_bytes(spec.picture_path(pair.id, "truth.png"),
                       encode_png(mask_image(truth, width, height)))
    atomic.write_bytes(spec.picture_path(pair.id, "query.jpg"), _jpeg(query.rgb))
    atomic.write_bytes(spec.picture_path(pair.id, "reference.jpg"), _jpeg(reference.rgb))
    # The grids last: a pair counts as done only when all its outputs exist.
    for method, result in results.items():
        atomic.write_npy(spec.prediction_path(method, pair.id), result.loc)
    analyzer.forget(reference)
    analyzer.forget(query)
    return pair.id


def _jpeg(image: np.ndarray) -> bytes:
    """JPEG bytes of an RGB image scaled to the report's thumbnail width."""
    import io

    from PIL import Image

    im = Image.fromarray(image)
    if im.width > THUMBNAIL_WIDTH:
        im = im.resize((THUMBNAIL_WIDTH, round(im.height * THUMBNAIL_WIDTH / im.width)),
                       Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    im.save(buf, format="JPEG", quality=85)
    return buf.getvalue()


def pending_pairs(spec: ExperimentSpec, manifest: Manifest) -> list[Pair]:
    """The pairs whose outputs are not all written yet."""
    return [p for p in manifest.pairs if not all(o.is_file() for o in spec.pair_outputs(p.id))]


def distinct_images(pairs: Sequence[Pair]) -> list[str]:
    """Distinct image paths of ``pairs``, references first, in manifest order."""
    seen = dict.fromkeys([str(p.reference) for p in pairs] + [str(p.query) for p in pairs])
    return list(seen)


def run_serial(fn: Callable[..., str], spec: ExperimentSpec, items: Sequence[Any],
               label: str, *, progress: bool = True) -> None:
    """Run tasks one after another in this process."""
    for item in Progress(items, total=len(items), label=label, enabled=progress):
        fn(spec, item)


def run_executor(executor: Executor, fn: Callable[..., str], spec: ExperimentSpec,
                 items: Sequence[Any], label: str, *, progress: bool = True) -> None:
    """Run tasks on a concurrent.futures executor; the first failure is raised."""
    from concurrent.futures import as_completed

    futures = [executor.submit(fn, spec, item) for item in items]
    for future in Progress(as_completed(futures), total=len(futures), label=label,
                           enabled=progress):
        future.result()


def run_dask(client: Any, fn: Callable[..., str], spec: ExperimentSpec, items: Sequence[Any],
             label: str, *, progress: bool = True) -> None:
    """Run tasks on a Dask distributed client; the first failure is raised."""
    from distributed import as_completed

    futures = client.map(fn, [spec] * len(items), list(items), pure=False)
    for future in Progress(as_completed(futures), total=len(futures), label=label,
                           enabled=progress):
        future.result()


def run_tasks(spec: ExperimentSpec, manifest: Manifest, *, workers: int = 0,
              dask_address: str | None = None, progress: bool = True) -> int:
    """Run every pending image and pair task; returns the number of pairs computed."""
    pairs = pending_pairs(spec, manifest)
    if not pairs:
        return 0
    images = distinct_images(pairs)
    if dask_address is not None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ValueError(
                "--dask: needs the 'distributed' package: .venv/bin/pip install "
                "'objchange[dask]'") from exc
        with Client(dask_address) as client:
            run_dask(client, image_task, spec, images, "images", progress=progress)
            run_dask(client, pair_task, spec, pairs, "pairs", progress=progress)
    elif workers > 1:
        import multiprocessing as mp

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            run_executor(ex, image_task, spec, images, "images", progress=progress)
            run_executor(ex, pair_task, spec, pairs, "pairs", progress=progress)
    else:
        run_serial(image_task, spec, images, "images", progress=progress)
        run_serial(pair_task, spec, pairs, "pairs", progress=progress)
    return len(pairs)


def method_metrics(spec: ExperimentSpec, manifest: Manifest) -> dict[str, dict[str, object]]:
    """Metrics of every method from the written grids."""
    from objchange.eval.scoring import score_predictions

    return {m: score_predictions(manifest, spec.out / "predictions" / m,
                                 min_fraction=spec.min_fraction)
            for m in spec.methods}


def close_analyzers() -> None:
    """Close this process's store connections (tests and long-lived callers)."""
    for analyzer in _ANALYZERS.values():
        if analyzer.store is not None:
            analyzer.store.close()
    _ANALYZERS.clear()

