"""A LOC grid refined to image resolution along the image's edges (the pixel-level change map).

:func:`refine_loc`: (1) the grid interpolated bilinearly between cell centres
(:func:`upsample_cells`; the border value beyond the outer centres); (2) an edge-aware guided
filter (He, Sun and Tang) with the image as guide (:func:`guided_filter`: in every ``(2 r + 1)``
square window, clipped to the image, the least-squares affine function of the guide's channels,
ridge ``eps``, averaged over the windows covering a pixel), its coefficients fitted at
``detail`` pixels per cell and interpolated back (the fast guided filter, He and Sun 2015);
(3) clipped to the grid's range. Guide values are in [0, 1] (uint8 / 255).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class RefineOptions:
    """Options of :func:`refine_loc`.

    Attributes:
        radius: the guided filter's window radius, in cells (a cell's side is the image's
            size over the grid's, their mean over both axes).
        eps: its ridge term (guide values in [0, 1]): larger values smooth more, smaller ones
            follow weaker edges.
        detail: pixels per cell side at which the coefficients are fitted (the guide shrunk to
            it; never enlarged); 0: at the image's own resolution (the exact filter).
        color: guide with the three colour channels (else the luma).
    """

    radius: float = 0.5
    eps: float = 1e-4
    detail: float = 4.0
    color: bool = True

    def __post_init__(self) -> None:
        for name in ("radius", "eps"):
            if not _number(getattr(self, name)) or getattr(self, name) <= 0:
                raise ValueError(f"{name}: expected a positive number, got "
                                 f"{getattr(self, name)!r}")
        if not _number(self.detail) or not (self.detail == 0 or self.detail >= 1):
            raise ValueError(f"detail: expected 0 or a number >= 1, got {self.detail!r}")


def _number(value: object) -> bool:
    return (not isinstance(value, bool) and isinstance(value, int | float)
            and bool(np.isfinite(value)))


def upsample_cells(loc: NDArray[np.floating], size: tuple[int, int]) -> NDArray[np.float32]:
    """(H, W) float32: the (h, w) grid interpolated bilinearly between cell centres to
    ``size`` = (W, H) (pixel centres ``(c + 0.5) w / W - 0.5`` in cell units; beyond the outer
    centres the border cells' values)."""
    import cv2

    grid = np.ascontiguousarray(loc, dtype=np.float32)
    return _resized(grid, size, cv2.INTER_LINEAR)


def _resized(values: NDArray[np.float32], size: tuple[int, int], interpolation: int
             ) -> NDArray[np.float32]:
    """(H, W[, C]) float32 ``values`` resized to ``size`` = (W, H) (channels kept, also one)."""
    import cv2

    shape = (size[1], size[0], *values.shape[2:])
    return np.asarray(cv2.resize(values, size, interpolation=interpolation),
                      dtype=np.float32).reshape(shape)


def box_mean(values: NDArray[np.float32], radius: int) -> NDArray[np.float32]:
    """(H, W, ...) mean of ``values`` over the ``(2 radius + 1)`` square window around each pixel,
    clipped to the image (every channel of a 3-D array alike)."""
    import cv2

    h, w = values.shape[:2]
    size = (2 * radius + 1, 2 * radius + 1)
    count = cv2.boxFilter(np.ones((h, w), np.float32), -1, size, normalize=False,
                          borderType=cv2.BORDER_CONSTANT)
    flat = np.ascontiguousarray(values.reshape(h, w, -1), dtype=np.float32)
    sums = np.stack([cv2.boxFilter(flat[..., k], -1, size, normalize=False,
                                   borderType=cv2.BORDER_CONSTANT)
                     for k in range(flat.shape[2])], axis=-1)
    return np.asarray(sums / count[..., None], dtype=np.float32).reshape(values.shape)


def _coefficients(guide: NDArray[np.float32], src: NDArray[np.float32], radius: int,
                  eps: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(H, W, C) ``a`` and (H, W) ``b`` of each window's ridge fit ``src ~ a . guide + b``,
    averaged over the windows covering each pixel."""
    c = guide.shape[2]
    mean_i = box_mean(guide, radius)
    mean_p = box_mean(src, radius)
    products = np.concatenate([guide * src[..., None],
                               np.stack([guide[..., j] * guide[..., k]
                                         for j in range(c) for k in range(j, c)], axis=-1)],
                              axis=-1)
    means = box_mean(products, radius)
    cov_ip = means[..., :c] - mean_i * mean_p[..., None]
    sigma: dict[tuple[int, int], NDArray[np.float32]] = {}
    n = c
    for j in range(c):
        for k in range(j, c):
            sigma[j, k] = sigma[k, j] = np.asarray(
                means[..., n] - mean_i[..., j] * mean_i[..., k] + (eps if j == k else 0.0),
                dtype=np.float32)
            n += 1
    a32 = _solve_symmetric(sigma, cov_ip)
    b = mean_p - _dot(a32, mean_i)
    return box_mean(a32, radius), box_mean(b, radius)


def _solve_symmetric(sigma: dict[tuple[int, int], NDArray[np.float32]],
                     rhs: NDArray[np.float32]) -> NDArray[np.float32]:
    """(H, W, C) solutions of the per-pixel C x C (C = 1 or 3) symmetric positive definite
    systems ``sigma[j, k]`` (each (H, W)) with right-hand sides (H, W, C) (Cramer's rule)."""
    if rhs.shape[-1] == 1:
        one: NDArray[np.float32] = rhs / sigma[0, 0][..., None]
        return one
    s = sigma
    # Cofactors of the symmetric matrix: its inverse times its determinant.
    c00 = s[1, 1] * s[2, 2] - s[1, 2] * s[1, 2]
    c01 = s[0, 2] * s[1, 2] - s[0, 1] * s[2, 2]
    c02 = s[0, 1] * s[1, 2] - s[0, 2] * s[1, 1]
    c11 = s[0, 0] * s[2, 2] - s[0, 2] * s[0, 2]
    c12 = s[0, 1] * s[0, 2] - s[0, 0] * s[1, 2]
    c22 = s[0, 0] * s[1, 1] - s[0, 1] * s[0, 1]
    det = s[0, 0] * c00 + s[0, 1] * c01 + s[0, 2] * c02
    r0, r1, r2 = rhs[..., 0], rhs[..., 1], rhs[..., 2]
    out: NDArray[np.float32] = np.stack([c00 * r0 + c01 * r1 + c02 * r2,
                                         c01 * r0 + c11 * r1 + c12 * r2,
                                         c02 * r0 + c12 * r1 + c22 * r2], axis=-1) / det[..., None]
    return out


def _dot(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    """(H, W) per-pixel dot product of two (H, W, C) arrays."""
    out = a[..., 0] * b[..., 0]
    for k in range(1, a.shape[-1]):
        out += a[..., k] * b[..., k]
    return out


def guided_filter(guide: NDArray[np.floating], src: NDArray[np.floating], *, radius: int,
                  eps: float, subsample: float = 1.0) -> NDArray[np.float32]:
    """(H, W) float32: ``src`` (H, W) filtered with the (H, W) or (H, W, C) ``guide`` (values
    in [0, 1]) by the guided filter of window radius ``radius`` (pixels of ``guide``, at
    least 1) and ridge ``eps``; ``subsample`` > 1 fits the coefficients at the guide shrunk by
    ``1 / subsample`` (area averaging; radius scaled alike, at least 1) and interpolates them
    back bilinearly (see the module docstring)."""
    import cv2

    g = np.asarray(guide, dtype=np.float32)
    g = g[..., None] if g.ndim == 2 else g
    p = np.asarray(src, dtype=np.float32)
    if g.ndim != 3 or p.shape != g.shape[:2]:
        raise ValueError(f"guide, src: expected (H, W[, C]) and (H, W) arrays of one size, got "
                         f"{np.shape(guide)} and {np.shape(src)}")
    if int(radius) != radius or radius < 1:
        raise ValueError(f"radius: expected a positive integer, got {radius!r}")
    height, width = p.shape
    if subsample <= 1:
        a, b = _coefficients(g, p, radius, eps)
    else:
        small = (max(1, round(width / subsample)), max(1, round(height / subsample)))
        a_small, b_small = _coefficients(_resized(g, small, cv2.INTER_AREA),
                                         _resized(p, small, cv2.INTER_AREA),
                                         max(1, round(radius / subsample)), eps)
        a = _resized(a_small, (width, height), cv2.INTER_LINEAR)
        b = _resized(b_small, (width, height), cv2.INTER_LINEAR)
    out = _dot(a, g)
    out += b
    return out


def refine_loc(loc: NDArray[np.floating], image: NDArray[np.uint8],
               options: RefineOptions | None = None) -> NDArray[np.float32]:
    """(H, W) float32 pixel-level change map of the (h, w) LOC grid over the (H, W, 3) uint8
    RGB ``image`` (the grid's cells tile it): interpolated between cell centres, guided-filtered
    along the image's edges, clipped to the grid's range (module docstring)."""
    opts = RefineOptions() if options is None else options
    grid = np.asarray(loc, dtype=np.float32)
    if grid.ndim != 2 or grid.size == 0 or not np.isfinite(grid).all():
        raise ValueError(f"loc: expected a non-empty finite (h, w) grid, got shape {grid.shape}")
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image: expected an (H, W, 3) uint8 array, got {image.dtype} "
                         f"{image.shape}")
    height, width = image.shape[:2]
    cell = (width / grid.shape[1] + height / grid.shape[0]) / 2
    subsample = 1.0 if opts.detail == 0 else max(1.0, cell / opts.detail)
    radius = max(1, round(opts.radius * cell))
    smooth = upsample_cells(grid, (width, height))
    if opts.color:
        guide = image.astype(np.float32) / 255.0
    else:
        weights = np.array([0.299, 0.587, 0.114], np.float32) / 255.0
        guide = image.astype(np.float32) @ weights
    filtered = guided_filter(guide, smooth, radius=radius, eps=opts.eps, subsample=subsample)
    out: NDArray[np.float32] = np.clip(filtered, grid.min(), grid.max()).astype(np.float32)
    return out
