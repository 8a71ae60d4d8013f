"""Pictures of results: LOC heat-map overlays, change masks, top-cell panels (the paper's Fig. 1
and Fig. 4). All functions take and return RGB uint8 arrays (H, W, 3)."""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.core.grid import Grid


def cell_index_map(grid: Grid, width: int, height: int) -> tuple[NDArray[np.intp], ...]:
    """(rows (H,), cols (W,)): the grid cell of every pixel row / column (by pixel centre)."""
    rows = np.clip(np.searchsorted(grid.y_edges, np.arange(height) + 0.5, side="right") - 1,
                   0, grid.shape[0] - 1)
    cols = np.clip(np.searchsorted(grid.x_edges, np.arange(width) + 0.5, side="right") - 1,
                   0, grid.shape[1] - 1)
    return rows, cols


def upsample(cells: ArrayLike, width: int, height: int) -> NDArray[np.generic]:
    """(H, W) pixel array from an (h, w) cell array covering a ``width`` x ``height`` image."""
    arr = np.asarray(cells)
    rows, cols = cell_index_map(Grid((float(width), float(height)), arr.shape), width, height)
    out: NDArray[np.generic] = arr[rows[:, None], cols[None, :]]
    return out


def mask_image(mask: ArrayLike, width: int, height: int) -> NDArray[np.uint8]:
    """(H, W) uint8 picture of an (h, w) bool cell mask: 255 = change, 0 = no change."""
    return (upsample(np.asarray(mask, bool), width, height).astype(np.uint8) * 255)


def heatmap_overlay(
    image: NDArray[np.uint8], loc: ArrayLike, *, alpha: float = 0.45,
    max_value: float | None = None,
) -> NDArray[np.uint8]:
    """The image with the (h, w) LOC grid blended in as a jet colour map (0 blue .. max red)."""
    import cv2

    lv = np.asarray(loc, dtype=np.float64)
    top = float(lv.max()) if max_value is None else max_value
    scaled = np.zeros_like(lv) if top <= 0 else np.clip(lv / top, 0, 1)
    h, w = image.shape[:2]
    levels = upsample((scaled * 255).round().astype(np.uint8), w, h)
    colour = cv2.cvtColor(cv2.applyColorMap(np.ascontiguousarray(levels), cv2.COLORMAP_JET),
                          cv2.COLOR_BGR2RGB)
    out = (1 - alpha) * image.astype(np.float64) + alpha * colour.astype(np.float64)
    return np.asarray(out.round().clip(0, 255), dtype=np.uint8)


def draw_boxes(
    image: NDArray[np.uint8], xyxy: ArrayLike, captions: Sequence[str] = (),
    *, colour: tuple[int, int, int] = (255, 255, 255), thickness: int = 2,
) -> NDArray[np.uint8]:
    """A copy of the image with (N, 4) pixel boxes drawn and optional captions above them."""
    import cv2

    out = np.ascontiguousarray(image.copy())
    for n, (x1, y1, x2, y2) in enumerate(np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)):
        p1 = (round(x1), round(y1))
        p2 = (max(round(x2) - 1, p1[0]), max(round(y2) - 1, p1[1]))
        cv2.rectangle(out, p1, p2, (0, 0, 0), thickness + 2)
        cv2.rectangle(out, p1, p2, colour, thickness)
        if n < len(captions) and captions[n]:
            org = (p1[0] + 2, max(p1[1] - 5, 12))
            cv2.putText(out, captions[n], org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3,
                        cv2.LINE_AA)
            cv2.putText(out, captions[n], org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1,
                        cv2.LINE_AA)
    return out


def top_cells_panel(
    image: NDArray[np.uint8], loc: ArrayLike, mask: ArrayLike, *, patch: int = 48,
    columns: int = 10,
) -> NDArray[np.uint8]:
    """Fig. 4 style: the image with cells outside ``mask`` darkened (left) and the patches of the
    masked cells, highest LOC first, tiled ``columns`` wide (right)."""
    import cv2

    lv = np.asarray(loc, dtype=np.float64)
    m = np.asarray(mask, bool)
    h, w = image.shape[:2]
    grid = Grid((float(w), float(h)), lv.shape)
    keep = upsample(m, w, h)[:, :, None]
    left = np.where(keep, image, (image * 0.25).astype(np.uint8))
    cells = grid.cell_boxes()
    order = [int(k) for k in np.argsort(-lv.ravel(), kind="stable") if m.ravel()[k]]
    rows_needed = max(1, -(-len(order) // columns))
    tiles = np.full((rows_needed * patch, columns * patch, 3), 32, np.uint8)
    for n, k in enumerate(order):
        x1, y1, x2, y2 = (round(v) for v in cells[k])
        crop = image[y1:max(y2, y1 + 1), x1:max(x2, x1 + 1)]
        r, c = divmod(n, columns)
        tiles[r * patch:(r + 1) * patch, c * patch:(c + 1) * patch] = cv2.resize(
            crop, (patch, patch), interpolation=cv2.INTER_AREA)
    height = max(h, tiles.shape[0])
    canvas = np.full((height, w + 8 + tiles.shape[1], 3), 255, np.uint8)
    canvas[:h, :w] = left
    canvas[:tiles.shape[0], w + 8:] = tiles
    return canvas


def encode_image(image: NDArray[np.uint8], *, image_format: Literal["PNG", "JPEG"] = "PNG",
                 quality: int = 85, max_width: int | None = None) -> bytes:
    """PNG (or JPEG at ``quality``) bytes of an (H, W) or (H, W, 3) uint8 image, first scaled
    down (Lanczos, aspect kept) to ``max_width`` when it is wider."""
    from PIL import Image

    im = Image.fromarray(np.ascontiguousarray(image))
    if max_width is not None and im.width > max_width:
        im = im.resize((max_width, round(im.height * max_width / im.width)),
                       Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    if image_format == "JPEG":
        im.save(buf, format="JPEG", quality=quality)
    else:
        im.save(buf, format="PNG")
    return buf.getvalue()
