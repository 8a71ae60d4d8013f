"""BING's non-maximal suppression on a stage-I score map (OpenCV's ``ObjectnessBING::nonMaxSup``).

Points are visited best first; a point is kept unless a kept point lies within ``nss`` pixels in
both x and y (a (2 nss + 1)^2 neighbourhood, 5 x 5 for OpenCV's ``_NSS = 2``); the visit stops
after ``max_points`` kept points. The visiting order is OpenCV's exactly: by score descending and,
for equal scores, by raster index (``row * width + column``) descending, which is what its
``std::sort`` with ``std::greater<std::pair<float, int>>`` gives.

The greedy loop is compiled with numba; only the top ``max_points * (2 nss + 1)^2`` points are
sorted, since every kept point suppresses at most that many, so the first ``max_points`` kept
points are always among them.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np
from numpy.typing import NDArray

from objchange.core.compiled import njit


def ranked_points(scores: NDArray[np.float32], *, limit: int) -> NDArray[np.int64]:
    """Raster indices of the ``limit`` best points of a 2-D float32 map, best first.

    Order: score descending, then raster index descending (OpenCV's ``std::greater`` on
    ``(score, index)`` pairs). Each score and index are packed into one uint64 key whose
    integer order is that order (the float bits mapped to an order-preserving uint32).
    """
    flat = scores.reshape(-1) + np.float32(0.0)  # -0.0 becomes +0.0, as C++ compares them
    bits = flat.view(np.uint32)
    ordered = np.where(bits & np.uint32(0x80000000), ~bits, bits | np.uint32(0x80000000))
    keys = (ordered.astype(np.uint64) << np.uint64(32)) | np.arange(flat.size, dtype=np.uint64)
    n = keys.size
    if limit < n:
        keys = np.partition(keys, n - limit)[n - limit:]
    keys = np.sort(keys)[::-1]
    return (keys & np.uint64(0xFFFFFFFF)).astype(np.int64)


def greedy_grid_nms(
    order: NDArray[np.int64], height: int, width: int, nss: int, max_points: int
) -> NDArray[np.int64]:
    """Kept raster indices, in visiting order, of greedy NMS over ``order`` (pure Python loop;
    :func:`compiled_greedy_grid_nms` is the same function compiled)."""
    suppressed = np.zeros(height * width, np.bool_)
    picks = np.empty(min(max_points, order.size), np.int64)
    n = 0
    for k in range(order.size):
        p = order[k]
        if suppressed[p]:
            continue
        picks[n] = p
        n += 1
        if n >= max_points:
            break
        y = p // width
        x = p - y * width
        for yy in range(max(0, y - nss), min(height, y + nss + 1)):
            for xx in range(max(0, x - nss), min(width, x + nss + 1)):
                suppressed[yy * width + xx] = True
    return picks[:n]


@cache
def compiled_greedy_grid_nms() -> Callable[[NDArray[np.int64], int, int, int, int],
                                           NDArray[np.int64]]:
    """:func:`greedy_grid_nms` compiled with numba (:func:`objchange.core.compiled.njit`)."""
    return njit(greedy_grid_nms)


def grid_nms(
    scores: NDArray[np.float32], *, nss: int = 2, max_points: int = 250
) -> NDArray[np.int64]:
    """(K,) raster indices of the points BING's NMS keeps in a 2-D float32 map, best first.

    K = min(max_points, number kept). An empty map gives no points.
    """
    if scores.ndim != 2 or scores.dtype != np.float32:
        raise ValueError(f"scores: expected a 2-D float32 map, got {scores.dtype} {scores.shape}")
    if nss < 0:
        raise ValueError(f"nss: expected a non-negative integer, got {nss}")
    if max_points < 1:
        raise ValueError(f"max_points: expected a positive integer, got {max_points}")
    height, width = scores.shape
    if scores.size == 0:
        return np.zeros(0, np.int64)
    order = ranked_points(scores, limit=max_points * (2 * nss + 1) ** 2)
    picks: NDArray[np.int64] = compiled_greedy_grid_nms()(order, height, width, nss, max_points)
    return picks
