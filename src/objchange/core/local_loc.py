"""Local LOC: each query feature compared with the reference features at its aligned place.

The paper's LOC is a *global* nearest neighbour: a query object's distance to the closest
reference feature anywhere in the reference image, so a new car that looks like a parked car
elsewhere gets a low LOC. Here a query cell or box is compared only with the reference at the
place an alignment (:mod:`objchange.core.align`) maps it to, within a small search window of
``radius`` reference cells in each direction (the minimum distance over the window absorbs
residual misalignment and parallax).

Coordinates: reference pixels of the reference feature map (its cell ``(i, j)`` covers
``[j s, (j + 1) s) x [i s, (i + 1) s)`` for stride ``s``, :class:`FeatureMap`). A query item
whose whole window falls outside the reference map has no local evidence: ``valid`` is False
and its distance :data:`MAX_DISTANCE`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.align import apply_homography, transform_boxes
from objchange.core.integral import FeatureMap, IntegralImage
from objchange.core.loc import MAX_DISTANCE, nearest_neighbour_distance

#: A shifted box counts only when at least this fraction of its area lies inside the map.
DEFAULT_MIN_INSIDE = 0.5


def window_offsets(radius: int) -> NDArray[np.intp]:
    """(S, 2) integer offsets ``(di, dj)`` with ``|di|, |dj| <= radius``, S = (2 r + 1)^2, in
    row-major order."""
    if int(radius) != radius or radius < 0:
        raise ValueError(f"radius: expected an integer >= 0, got {radius!r}")
    r = int(radius)
    di, dj = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
    return np.stack([di.ravel(), dj.ravel()], axis=1).astype(np.intp)


#: Dot products of query vectors and reference cells :func:`local_cell_distances` holds at a
#: time.
LOCAL_CELLS = 1 << 22


def _check_vectors(query: ArrayLike, channels: int) -> NDArray[np.float32]:
    q = np.asarray(query, dtype=np.float32)
    if q.ndim != 2 or q.shape[1] != channels:
        raise ValueError(f"query: expected shape (N, {channels}), got {q.shape}")
    return q


def local_cell_distances(
    query: ArrayLike, reference: FeatureMap, centres: ArrayLike, radii: Sequence[int],
) -> list[tuple[NDArray[np.float32], NDArray[np.bool_]]]:
    """:func:`local_cell_distance` for each of ``radii``, the dot products of the query vectors
    with the reference cells computed once for all of them."""
    c, h, w = reference.data.shape
    q = _check_vectors(query, c)
    p = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] != q.shape[0]:
        raise ValueError(f"centres: expected ({q.shape[0]}, 2), got {p.shape}")
    ci = np.floor(p[:, 1] / reference.stride).astype(np.intp)[:, None]
    cj = np.floor(p[:, 0] / reference.stride).astype(np.intp)[:, None]
    windows = []
    for radius in radii:
        offsets = window_offsets(radius)
        i, j = ci + offsets[None, :, 0], cj + offsets[None, :, 1]
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        windows.append((inside, np.where(inside, np.clip(i, 0, h - 1) * w
                                         + np.clip(j, 0, w - 1), 0)))
    # |q - r|^2 = |q|^2 + |r|^2 - 2 q.r, the dot products of a block of queries with every
    # reference cell in one matrix product (float64: no cancellation worth the name)
    cells = reference.cell_vectors().astype(np.float64)
    q64 = q.astype(np.float64)
    q_sq, r_sq = np.einsum("nc,nc->n", q64, q64), np.einsum("mc,mc->m", cells, cells)
    dists = [np.empty(flat.shape) for _, flat in windows]
    rows = max(1, LOCAL_CELLS // max(1, cells.shape[0]))
    for start in range(0, q.shape[0], rows):  # bounds the (rows, M) products
        part = slice(start, start + rows)
        dots = q64[part] @ cells.T
        for (_, flat), dist in zip(windows, dists, strict=True):
            squared = (q_sq[part, None] + r_sq[flat[part]]
                       - 2.0 * np.take_along_axis(dots, flat[part], axis=1))
            dist[part] = np.sqrt(np.maximum(squared, 0.0))
    out = []
    for (inside, _), dist in zip(windows, dists, strict=True):
        best = np.where(inside, dist, np.inf).min(axis=1, initial=np.inf)
        valid: NDArray[np.bool_] = np.asarray(inside.any(axis=1))
        out.append((np.where(valid, best, MAX_DISTANCE).astype(np.float32), valid))
    return out


def local_cell_distance(
    query: ArrayLike, reference: FeatureMap, centres: ArrayLike, *, radius: int = 1
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Windowed nearest distance of each query vector among the reference cells near its place.

    Args:
        query: (N, C) query feature vectors.
        reference: the (C, H, W) reference feature map.
        centres: (N, 2) ``(x, y)`` reference pixels where each query vector belongs; the window
            is centred on the cell containing it.
        radius: window half-size in cells.

    Returns:
        distances: (N,) float32 minimum Euclidean distance over the window's cells inside the map
            (:data:`MAX_DISTANCE` where there are none).
        valid: (N,) bool, whether the window met the map.
    """
    return local_cell_distances(query, reference, centres, (radius,))[0]


#: Boxes whose shifted sums :func:`local_box_distance` computes at a time.
LOCAL_CHUNK = 128


def local_box_distance(
    query: ArrayLike, reference: IntegralImage, boxes: ArrayLike, *, radius: int = 1,
    step: float | None = None, min_inside: float = DEFAULT_MIN_INSIDE,
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Windowed distance of each query box feature to the reference's mean feature over the same
    box at its aligned place, shifted by up to ``radius`` steps in x and y.

    Args:
        query: (N, C) query box features (mean LCFs).
        reference: integral image of the reference feature map.
        boxes: (N, 4) xyxy reference pixels: each query box mapped into the reference.
        radius: shifts ``k * step`` for ``k in [-radius, radius]`` in each direction.
        step: shift step in pixels (default: the reference stride, one cell).
        min_inside: a shifted box counts when at least this fraction of its area is inside the
            map.

    Returns:
        distances: (N,) float32 minimum over the counted shifts (:data:`MAX_DISTANCE` where none
            counts).
        valid: (N,) bool, whether some shift counted.
    """
    c = reference.table.shape[2]
    q = _check_vectors(query, c)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if b.shape[0] != q.shape[0]:
        raise ValueError(f"boxes: expected ({q.shape[0]}, 4), got {b.shape}")
    if not 0 < min_inside <= 1:
        raise ValueError(f"min_inside: expected a value in (0, 1], got {min_inside}")
    s = float(reference.stride if step is None else step)
    if not s > 0:
        raise ValueError(f"step: expected a positive number, got {step}")
    n = b.shape[0]
    if n == 0:
        return np.zeros(0, np.float32), np.zeros(0, bool)
    shifts = window_offsets(radius)[:, ::-1].astype(np.float64) * s  # (S, 2) as (dx, dy)
    shifted = b[:, None, :] + np.tile(shifts, 2)[None, :, :]  # (N, S, 4)
    own = ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) / reference.stride**2)
    dist = np.empty((n, shifts.shape[0]))
    areas = np.empty((n, shifts.shape[0]))
    # By chunks of boxes, in place: the (N * S, C) float64 sums of all boxes at once were the
    # largest arrays of the aligned method, and their fresh pages cost more than the arithmetic.
    for start in range(0, n, LOCAL_CHUNK):
        stop = min(n, start + LOCAL_CHUNK)
        sums, area = reference.box_sums(shifted[start:stop].reshape(-1, 4))
        diff = np.divide(sums, np.maximum(area, 1e-12)[:, None], out=sums).reshape(
            stop - start, -1, c)
        diff -= q[start:stop, None, :].astype(np.float64)
        dist[start:stop] = np.sqrt(np.einsum("nsc,nsc->ns", diff, diff))
        areas[start:stop] = area.reshape(stop - start, -1)
    counted = (areas > 0) & (areas >= min_inside * own[:, None])
    best = np.where(counted, dist, np.inf).min(axis=1, initial=np.inf)
    valid: NDArray[np.bool_] = np.asarray(counted.any(axis=1))
    return np.where(valid, best, MAX_DISTANCE).astype(np.float32), valid


def aligned_cell_distances(
    query: FeatureMap, reference: FeatureMap, query_to_reference: Sequence[ArrayLike],
    radii: Sequence[int],
) -> list[NDArray[np.float32]]:
    """:func:`aligned_cell_distance` for each of ``radii`` (one matrix product per map)."""
    if not query_to_reference:
        raise ValueError("query_to_reference: expected at least one (3, 3) matrix, got none")
    h, w = query.grid_shape
    ii, jj = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    centres = (np.stack([jj.ravel(), ii.ravel()], axis=1) + 0.5) * query.stride  # row-major
    q = query.cell_vectors()
    best = [np.full(q.shape[0], np.inf) for _ in radii]
    seen = [np.zeros(q.shape[0], bool) for _ in radii]
    for matrix in query_to_reference:
        found = local_cell_distances(q, reference, apply_homography(matrix, centres), radii)
        for k, (dist, valid) in enumerate(found):
            best[k] = np.where(valid, np.minimum(best[k], dist), best[k])
            seen[k] |= valid
    out = []
    for b, s in zip(best, seen, strict=True):
        if not s.all():
            b[~s] = nearest_neighbour_distance(q[~s], reference.cell_vectors())[0]
        out.append(b.reshape(query.grid_shape).astype(np.float32))
    return out


def aligned_cell_distance(
    query: FeatureMap, reference: FeatureMap, query_to_reference: Sequence[ArrayLike], *,
    radius: int = 1,
) -> NDArray[np.float32]:
    """(H, W) float32 local LOC of every query cell: the minimum over the given (3, 3)
    query-to-reference maps (e.g. the identity and a fitted homography) of the windowed distance
    at the cell centre's mapped place (:func:`local_cell_distance`); a cell that no map takes near
    the reference gets its global nearest-neighbour distance among the reference cells."""
    return aligned_cell_distances(query, reference, query_to_reference, (radius,))[0]


def fine_cell_distances(
    query: FeatureMap, reference: FeatureMap, query_to_reference: Sequence[ArrayLike],
    grid_shape: tuple[int, int], radii: Sequence[int],
) -> list[NDArray[np.float32]]:
    """(h, w) float32 local LOC of the cells of an (h, w) grid compared on finer maps, one grid
    per radius: the query's finer map has (f h, f w) cells for an integer f >= 1; each of its
    cells gets :func:`aligned_cell_distance` with a window of ``f * radius`` finer cells (the
    same extent in pixels as ``radius`` grid cells) and each grid cell the mean over its f x f
    finer cells."""
    h, w = grid_shape
    fh, fw = query.grid_shape
    f = fh // h if h > 0 else 0
    if f < 1 or (fh, fw) != (f * h, f * w):
        raise ValueError(f"query: expected a map of (f * {h}, f * {w}) cells for an integer "
                         f"f >= 1, got {query.grid_shape}")
    fine = aligned_cell_distances(query, reference, query_to_reference, [f * r for r in radii])
    out: list[NDArray[np.float32]] = [
        d.reshape(h, f, w, f).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)
        for d in fine]
    return out


def aligned_box_distance(
    query: ArrayLike, reference: IntegralImage, xyxy: ArrayLike,
    query_to_reference: Sequence[ArrayLike], fallback: ArrayLike, *, radius: int = 1,
) -> NDArray[np.float32]:
    """(N,) float32 local LOC of (N, C) query box features, boxes (N, 4) xyxy in query pixels:
    the minimum over the given (3, 3) query-to-reference maps of the windowed box distance at
    the box's mapped place (the mapped corners' bounding box, :func:`local_box_distance`); a box
    that no map takes into the reference gets its global nearest-neighbour distance among the
    (M, C) ``fallback`` reference features (:data:`MAX_DISTANCE` when M is 0)."""
    if not query_to_reference:
        raise ValueError("query_to_reference: expected at least one (3, 3) matrix, got none")
    q = _check_vectors(query, reference.table.shape[2])
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    best = np.full(q.shape[0], np.inf)
    seen = np.zeros(q.shape[0], bool)
    for matrix in query_to_reference:
        dist, valid = local_box_distance(q, reference, transform_boxes(matrix, b), radius=radius)
        best = np.where(valid, np.minimum(best, dist), best)
        seen |= valid
    if not seen.all():
        best[~seen] = nearest_neighbour_distance(q[~seen], fallback)[0]
    return best.astype(np.float32)


def fuse_normalised(grids: Sequence[ArrayLike], weights: Sequence[float]) -> NDArray[np.float32]:
    """Weighted sum of same-shape grids, each first divided by its own maximum (a grid whose
    maximum is not positive is used as it is), so grids in different units mix by rank-preserving
    per-image scaling; the weights must be >= 0."""
    if len(grids) != len(weights) or not grids:
        raise ValueError(f"grids, weights: expected as many weights as grids (at least one), got "
                         f"{len(grids)} and {len(weights)}")
    arrays = [np.asarray(g, dtype=np.float64) for g in grids]
    if any(a.shape != arrays[0].shape for a in arrays):
        raise ValueError(f"grids: expected one shape, got {[a.shape for a in arrays]}")
    if any(not (np.isfinite(w) and w >= 0) for w in weights):
        raise ValueError(f"weights: expected finite values >= 0, got {list(weights)}")
    out = np.zeros(arrays[0].shape)
    for a, w in zip(arrays, weights, strict=True):
        top = float(a.max()) if a.size else 0.0
        out += w * (a / top if top > 0 else a)
    return out.astype(np.float32)
