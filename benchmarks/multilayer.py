"""Finer / multi-layer features, a photometric normalisation of the pair before the CNN, an
alignment-quality gate and a symmetric local comparison, on the dev sets (issue 21, third round).

Like ``pair_normalisation.py``: each variant re-runs ``--methods`` with ``objchange evaluate``'s
own code in this process, every component read from ``--db``, some of them patched. The extra
convolutional maps (pool4 and conv5_3, stride 16, and pool5 of transformed images) come from one
OpenCV DNN pass of VGG-16 (the product's weights and graph, :mod:`objchange.components.vgg_opencv`,
several outputs read from it) and are kept in ``--features`` (raw maps, one ``.npz`` per working
image, keyed by its pixels), so a second variant costs no CNN. Variants (``+`` joins several):

- ``base``: nothing patched;
- ``hyper4`` / ``hyper53``: every method's LCF the hypercolumn of pool5 and pool4 (or conv5_3)
  average-pooled to stride 32, each L2-normalised, concatenated, L2-normalised again;
- ``fineL[@A]``: ``aligned``'s local cells (both windows) compared on layer L (``pool4`` or
  ``conv5_3``, stride 16) with the window doubled in cells (the same extent in pixels), the
  (2h, 2w) distance grid reduced to the (h, w) LOC grid by A = ``mean`` (default) or ``max``;
  ``fineL@A:R`` only the window of radius R so (the other on pool5); ``fineHL`` ``fineL`` in
  the pairs where ``aligned`` finds no homography, pool5 in the others;
- ``mixfineL@W``: ``aligned``'s local cells the max-normalised pool5 grid (weight W) plus the
  ``fineL`` one (1 - W);
- ``photoN``: both images transformed before the CNN, then every method's pool5 from the
  transformed images: ``photomatch`` the query's Lab channels given the reference's mean and
  standard deviation; ``photopair`` both images' Lab channels given the pair's mean statistics;
  ``photohist`` the query's Lab channels histogram-matched to the reference's;
- ``gateH@W``: ``aligned``'s local cells mixed with the global nearest-neighbour grid of the
  cells (point-wise's) with weight W where no homography is found, 0 where one is;
- ``gateQ@W``: the same, weight W * (1 - 1 / m) with m the pair's median over cells of the
  1-cell local distance over the global nearest-neighbour distance (m >= 1; 1 when the pair
  is registered cell for cell);
- ``gateS@W[:S]``: the same, weight W * clip((m - 1) / S, 0, 1) (S 0.1 by default);
- ``gateF...``: a gate above applied to ``aligned``'s whole LOC grid instead of its local
  cells (the max-normalised grid and the global one mixed);
- ``symmetric``: ``aligned``'s local cells the mean of the query->reference distance and the
  reference->query one at the same place (the reference cell's windowed distance among the
  query cells, through the inverse maps).

The patches of ``aligned``'s local cells (its ``aligned_cell_distance``) apply to its code before
issue 21's third session: run them on that ``src`` (``git archive 675c23c src | tar -x -C DIR``,
``PYTHONPATH=DIR/src:benchmarks``). ``photoN`` and ``hyperL`` also run on main's code: there
``photoN`` replaces the ``lcf_fine`` map (conv5_3, where ``aligned`` finds no homography) by the
transformed image's too.

``--log-ratio FILE`` writes each pair's m and whether a homography was found (JSON lines).

    PYTHONPATH=src:benchmarks python benchmarks/multilayer.py OUT \\
        --sets tsunami=/work/devdata/tsunami.json --variant fine4 --methods aligned,pointwise
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

import objchange.methods.aligned as aligned
from machine import describe
from objchange.core.integral import FeatureMap
from objchange.core.loc import nearest_neighbour_distance
from objchange.core.local_loc import fuse_normalised
from objchange.core.prepare import PreparedImage, array_hash
from objchange.methods.registry import MethodInputs, MethodOutput
from pair_normalisation import print_table, run_variant

#: OpenCV's names of the outputs of :func:`objchange.components.vgg_opencv.vgg16_onnx`'s graph.
OUTPUTS = {"pool4": "onnx_node_output_0!p9", "conv5_3": "onnx_node_output_0!r12",
           "pool5": "onnx_node_output_0!p12"}


class Layers:
    """Raw VGG-16 maps of working images (pool4, conv5_3, pool5), cached on disk by pixels."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._net: Any = None
        self._preprocessing = ""
        self._memo: dict[str, dict[str, np.ndarray]] = {}

    def _load(self) -> None:
        import cv2

        from objchange.components.lcf import LCFExtractor
        from objchange.components.vgg_opencv import vgg16_onnx
        from objchange.components.weights_cache import cached_vgg16_weights

        w = cached_vgg16_weights(LCFExtractor().weights.path)
        self._net = cv2.dnn.readNetFromONNX(
            np.frombuffer(vgg16_onnx(w.kernels, w.biases, "pool5"), np.uint8))
        self._preprocessing = w.preprocessing

    def of(self, working: np.ndarray) -> dict[str, np.ndarray]:
        from objchange.components.vgg_opencv import preprocess_numpy

        key = array_hash(working)
        if key in self._memo:
            return self._memo[key]
        path = self.folder / f"{key}.npz"
        if path.is_file():
            with np.load(path) as z:
                maps = {k: z[k] for k in OUTPUTS}
        else:
            if self._net is None:
                self._load()
            self._net.setInput(preprocess_numpy(working[None], self._preprocessing))
            outs = self._net.forward(list(OUTPUTS.values()))
            maps = {k: np.asarray(o[0], np.float32) for k, o in zip(OUTPUTS, outs, strict=True)}
            self.folder.mkdir(parents=True, exist_ok=True)
            np.savez(path, **maps)
        if len(self._memo) > 16:
            self._memo.clear()
        self._memo[key] = maps
        return maps


LAYERS: Layers
#: The components whose maps :func:`track` hands to ``replace``, and the layer each reads.
FINE_OF = {"lcf": "pool5", "lcf_fine": "conv5_3"}
#: id(lcf map) -> (the map, its image, the other image of its pair), set by :func:`track`.
KNOWN: dict[int, tuple[FeatureMap, PreparedImage, PreparedImage]] = {}


def unit(x: np.ndarray) -> np.ndarray:
    """(C, H, W) with each cell L2-normalised (zero cells stay zero)."""
    n = np.linalg.norm(x, axis=0, keepdims=True)
    return (x / np.maximum(n, 1e-12)).astype(np.float32)


def avg2(x: np.ndarray) -> np.ndarray:
    """(C, 2h, 2w) -> (C, h, w) by 2 x 2 means."""
    c, h, w = x.shape
    return x.reshape(c, h // 2, 2, w // 2, 2).mean(axis=(2, 4))


def track(replace: Any = None) -> None:
    """Patch :meth:`MethodInputs._get`: every lcf map handed out is remembered with its image
    (:data:`KNOWN`); ``replace(map, image, other, is_query, name)`` may return another map of
    component ``name`` (``lcf`` or main's ``lcf_fine``)."""
    original = MethodInputs._get
    made: dict[tuple[str, str], FeatureMap] = {}

    def get(self: MethodInputs, image: PreparedImage, name: str, *, persist: bool) -> Any:
        value = original(self, image, name, persist=persist)
        if name not in FINE_OF:
            return value
        is_query = image is self.query_image
        other = self.reference_image if is_query else self.query_image
        if replace is not None:
            key = (name, image.key, other.key)
            if key not in made:
                if len(made) > 16:
                    made.clear()
                made[key] = replace(value, image, other, is_query, name)
            value = made[key]
        if name != "lcf":
            return value
        if len(KNOWN) > 64:
            KNOWN.clear()
        KNOWN[id(value)] = (value, image, other)
        return value

    MethodInputs._get = get  # type: ignore[method-assign]


def hyper(layer: str) -> Any:
    def replace(fmap: FeatureMap, image: PreparedImage, other: PreparedImage, q: bool,
                name: str) -> Any:
        if name != "lcf":
            return fmap
        extra = unit(avg2(LAYERS.of(image.working)[layer]))
        return FeatureMap(unit(np.concatenate([fmap.data, extra])), fmap.stride)
    return replace


def _lab_stats(lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    flat = lab.reshape(-1, 3)
    return flat.mean(axis=0), np.maximum(flat.std(axis=0), 1e-3)


def _to_lab(rgb: np.ndarray) -> np.ndarray:
    import cv2
    return np.asarray(cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab))


def _from_lab(lab: np.ndarray) -> np.ndarray:
    import cv2
    lab = np.stack([np.clip(lab[..., 0], 0, 100), np.clip(lab[..., 1], -127, 127),
                    np.clip(lab[..., 2], -127, 127)], axis=-1).astype(np.float32)
    rgb = cv2.cvtColor(lab, cv2.COLOR_Lab2RGB)
    return np.ascontiguousarray(np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8))


def photometric(how: str, query: np.ndarray, reference: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The pair's working images after the ``photo`` transform ``how``."""
    lq, lr = _to_lab(query), _to_lab(reference)
    if how == "match":
        mq, sq = _lab_stats(lq)
        mr, sr = _lab_stats(lr)
        return _from_lab((lq - mq) / sq * sr + mr), reference
    if how == "pair":
        mq, sq = _lab_stats(lq)
        mr, sr = _lab_stats(lr)
        m, s = (mq + mr) / 2, (sq + sr) / 2
        return _from_lab((lq - mq) / sq * s + m), _from_lab((lr - mr) / sr * s + m)
    if how == "hist":
        from skimage.exposure import match_histograms
        return _from_lab(match_histograms(lq, lr, channel_axis=-1)), reference
    raise SystemExit(f"--variants: unknown photometric transform {how!r}")


def photo(how: str) -> Any:
    """``replace`` for :func:`track`: the map of the transformed image (pool5 for ``lcf``,
    conv5_3 for main's ``lcf_fine``, from the same OpenCV DNN pass)."""
    done: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}

    def replace(fmap: FeatureMap, image: PreparedImage, other: PreparedImage, q: bool,
                name: str) -> Any:
        pair = (image, other) if q else (other, image)
        key = (pair[0].key, pair[1].key)
        if key not in done:
            done.clear()
            done[key] = photometric(how, pair[0].working, pair[1].working)
        tq, tr = done[key]
        mine = tq if q else tr
        if mine is image.working:
            return fmap
        return FeatureMap(unit(LAYERS.of(mine)[FINE_OF[name]]), fmap.stride)
    return replace


def _fine_map(fmap: FeatureMap, layer: str) -> FeatureMap:
    _, image, _ = KNOWN[id(fmap)]
    return FeatureMap(unit(LAYERS.of(image.working)[layer]), fmap.stride / 2)


def patch_fine(layer: str, how: str = "mean", weight: float | None = None,
               only: int | None = None, unaligned: bool = False) -> None:
    """``aligned``'s local cells on the stride-16 ``layer`` (see the module docstring); with
    ``only`` the window of that radius only (the other on pool5); ``unaligned`` only in pairs
    without a homography."""
    cells = aligned.aligned_cell_distance

    def cell_distance(q: FeatureMap, r: FeatureMap, maps: Any, *, radius: int = 1) -> Any:
        if (only is not None and radius != only) or (unaligned and len(maps) > 1):
            return cells(q, r, maps, radius=radius)
        fine = cells(_fine_map(q, layer), _fine_map(r, layer), maps, radius=2 * radius)
        h, w = q.grid_shape
        blocks = fine.reshape(h, 2, w, 2)
        grid = blocks.max(axis=(1, 3)) if how == "max" else blocks.mean(axis=(1, 3))
        if weight is None:
            return grid.astype(np.float32)
        return fuse_normalised([cells(q, r, maps, radius=radius), grid], [weight, 1 - weight])

    aligned.aligned_cell_distance = cell_distance  # type: ignore[assignment]


LOG: list[dict[str, Any]] = []


def _gate(kind: str, m: float, found: bool, scale: float) -> float:
    if kind == "H":
        return 0.0 if found else 1.0
    if kind == "Q":
        return 1.0 - 1.0 / max(m, 1.0)
    return min(max((m - 1.0) / scale, 0.0), 1.0)


def patch_gate(kind: str, weight: float, scale: float = 0.1) -> None:
    """``aligned``'s local cells (or, kind ``F...``, its whole LOC grid) mixed with the global
    grid by the gate ``kind`` (H, Q or S)."""
    cells = aligned.aligned_cell_distance
    final = kind.startswith("F")
    kind = kind.removeprefix("F")
    stash: dict[str, Any] = {}

    def cell_distance(q: FeatureMap, r: FeatureMap, maps: Any, *, radius: int = 1) -> Any:
        local = cells(q, r, maps, radius=radius)
        if radius != aligned.WINDOW_RADIUS:
            a = weight * stash["gate"]
            return fuse_normalised([local, stash["global"]], [1 - a, a]) if a > 0 and not final \
                else local
        glob = nearest_neighbour_distance(q.cell_vectors(), r.cell_vectors())[0].reshape(
            q.grid_shape)
        m = float(np.median(local / np.maximum(glob, 1e-6)))
        found = len(maps) > 1
        stash["gate"] = _gate(kind, m, found, scale)
        stash["global"] = glob
        LOG.append({"ratio": m, "found": found, "gate": stash["gate"]})
        return local

    aligned.aligned_cell_distance = cell_distance  # type: ignore[assignment]
    if not final:
        return
    run = aligned.METHOD.run

    def gated(inputs: MethodInputs, options: Any) -> Any:
        out = run(inputs, options)
        a = weight * stash["gate"]
        if a <= 0:
            return out
        loc = fuse_normalised([out.loc, stash["global"]], [1 - a, a])
        return MethodOutput(loc, out.objects, out.info)

    object.__setattr__(aligned.METHOD, "run", gated)


def patch_symmetric() -> None:
    """``aligned``'s local cells the mean of both directions' windowed distances at a place."""
    cells = aligned.aligned_cell_distance

    def cell_distance(q: FeatureMap, r: FeatureMap, maps: Any, *, radius: int = 1) -> Any:
        forward = cells(q, r, maps, radius=radius)
        if q.grid_shape != r.grid_shape:
            return forward
        inverse = [np.linalg.inv(np.asarray(m, np.float64)) for m in maps]
        backward = cells(r, q, inverse, radius=radius)
        return ((forward + backward) / 2).astype(np.float32)

    aligned.aligned_cell_distance = cell_distance  # type: ignore[assignment]


def apply(variant: str) -> None:
    replace = None
    for part in variant.split("+"):
        if part.startswith("hyper"):
            replace = hyper("pool4" if part == "hyper4" else "conv5_3")
        elif part.startswith("photo"):
            replace = photo(part.removeprefix("photo"))
        elif part.startswith("mixfine"):
            layer, _, w = part.removeprefix("mixfine").partition("@")
            patch_fine("pool4" if layer == "4" else "conv5_3", "mean", float(w or 0.5))
        elif part.startswith("fineH"):
            patch_fine("pool4" if part == "fineH4" else "conv5_3", unaligned=True)
        elif part.startswith("fine"):
            layer, _, how = part.removeprefix("fine").partition("@")
            how, _, only = how.partition(":")
            patch_fine("pool4" if layer == "4" else "conv5_3", how or "mean",
                       only=int(only) if only else None)
        elif part.startswith("gate"):
            kind, _, w = part.removeprefix("gate").partition("@")
            w, _, scale = w.partition(":")
            patch_gate(kind, float(w), float(scale or 0.1))
        elif part == "symmetric":
            patch_symmetric()
        elif part != "base":
            raise SystemExit(f"--variants: unknown variant {part!r}")
    track(replace)


def main() -> None:
    global LAYERS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--db", type=Path, default=Path("/work/devdata/store.sqlite"))
    parser.add_argument("--features", type=Path, default=Path("/tmp/panoramas3-feats"))
    parser.add_argument("--sets", required=True, help="NAME=MANIFEST[,...]")
    parser.add_argument("--variant", default="base", help="one variant (one process each)")
    parser.add_argument("--methods", default="aligned,pointwise")
    parser.add_argument("--log-ratio", type=Path)
    args = parser.parse_args()
    print(describe())
    LAYERS = Layers(args.features)
    apply(args.variant)
    sets = {n: Path(v) for n, v in (s.split("=", 1) for s in args.sets.split(","))}
    table = run_variant("base", sets, args.out / args.variant.replace("@", "_"), args.db,
                        tuple(args.methods.split(",")))
    print_table(args.variant, table)
    if args.log_ratio is not None:
        args.log_ratio.write_text("".join(json.dumps(e) + "\n" for e in LOG))


if __name__ == "__main__":
    main()
