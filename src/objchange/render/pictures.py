"""Pictures of results: LOC heat-map overlays, change masks, top-cell panels (the paper's Fig. 1
and Fig. 4), labelled boxes, side-by-side panels. All functions take and return RGB uint8 arrays
(H, W, 3)."""

from __future__ import annotations

from collections.abc import Sequence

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
    image: NDArray[np.uint8], loc: ArrayLike, *, alpha: float = 0.45, gamma: float = 2.0,
    floor: float | None = None, max_value: float | None = None,
) -> NDArray[np.uint8]:
    """The image with the (h, w) LOC grid blended in as a jet colour map.

    A cell's level is ``s = (loc - floor) / (max_value - floor)`` clipped to [0, 1] (``floor``
    default: the median LOC, 0 where that is the maximum; ``max_value``: the highest LOC); its
    colour is jet at ``s`` (blue .. red) and its opacity ``alpha * s ** gamma``, so cells at or
    below the floor stay clear and even the highest let the image show through.
    """
    import cv2

    lv = np.asarray(loc, dtype=np.float64)
    top = float(lv.max()) if max_value is None else max_value
    low = float(np.median(lv)) if floor is None else floor
    if low >= top:
        low = 0.0
    scaled = np.zeros_like(lv) if top <= low else np.clip((lv - low) / (top - low), 0, 1)
    h, w = image.shape[:2]
    levels = upsample((scaled * 255).round().astype(np.uint8), w, h)
    colour = cv2.cvtColor(cv2.applyColorMap(np.ascontiguousarray(levels), cv2.COLORMAP_JET),
                          cv2.COLOR_BGR2RGB)
    opacity = np.asarray(upsample((alpha * scaled ** gamma).astype(np.float32), w, h),
                         np.float32)[:, :, None]
    base = image.astype(np.float32)  # float32: fast, and looks the same as float64
    out: NDArray[np.uint8] = np.rint(base + opacity * (colour.astype(np.float32) - base)).astype(
        np.uint8)
    return out


def outline_cells(
    image: NDArray[np.uint8], mask: ArrayLike, *, colour: tuple[int, int, int] = (255, 230, 0),
    thickness: int = 2,
) -> NDArray[np.uint8]:
    """A copy of the image with the outline of the region the (h, w) bool cell mask covers (the
    cells' union: shared edges are not drawn), in ``colour`` over a black edge."""
    import cv2

    h, w = image.shape[:2]
    region = np.ascontiguousarray(upsample(np.asarray(mask, bool), w, h).astype(np.uint8))
    contours, _ = cv2.findContours(region, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
    out = np.ascontiguousarray(image.copy())
    cv2.drawContours(out, contours, -1, (0, 0, 0), thickness + 2)
    cv2.drawContours(out, contours, -1, colour, thickness)
    return out


Rect = tuple[int, int, int, int]


def _overlaps(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def place_labels(
    xyxy: ArrayLike, sizes: Sequence[tuple[int, int]], image_size: tuple[int, int], *,
    gap: int = 2, taken: Sequence[Rect] = (),
) -> list[Rect | None]:
    """Where each box's label goes: an integer half-open rect ``(x1, y1, x2, y2)`` of the given
    (width, height), inside the ``image_size`` = (W, H) image and overlapping no earlier label
    nor a ``taken`` rect; None when there is no such place (or the label is larger than the
    image).

    Boxes are served in order (put the most important first). The places tried, in turn: just
    above the box, just below it, inside its top edge, then ever farther above and below, each
    left-aligned with the box, right-aligned, then shifted into the image. The first of the
    places next to the box (the first three rows) that keeps clear of every box wins, else the
    first place clear of the other labels.
    """
    width, height = image_size
    boxes = np.asarray(xyxy, np.float64).reshape(-1, 4)
    box_rects = [(round(x1), round(y1), round(x2), round(y2)) for x1, y1, x2, y2 in boxes]
    placed: list[Rect] = list(taken)
    out: list[Rect | None] = []
    for (bx1, by1, bx2, by2), (tw, th) in zip(box_rects, sizes, strict=True):
        tops = [by1 - gap - th, by2 + gap, by1 + gap]
        step = th + gap
        for k in range(1, height // step + 2):
            tops += [by1 - gap - th - k * step, by2 + gap + k * step]
        spots = [] if tw > width or th > height else [
            (row, (left, top, left + tw, top + th))
            for row, top in enumerate(tops) if 0 <= top <= height - th
            for left in (bx1, bx2 - tw, min(max(bx1, 0), width - tw)) if 0 <= left <= width - tw
        ]
        free = [(row, r) for row, r in spots if not any(_overlaps(r, p) for p in placed)]
        clear = [r for row, r in free if row < 3 and not any(_overlaps(r, b) for b in box_rects)]
        spot = clear[0] if clear else free[0][1] if free else None
        if spot is not None:
            placed.append(spot)
        out.append(spot)
    return out


LABEL_FONT_SCALE = 0.45
LABEL_PAD = 3
#: Caption font scale per pixel of an image's long side (:func:`text_scale`), never below
#: :data:`LABEL_FONT_SCALE`.
TEXT_SCALE_PER_PX = 1 / 1600
Colour = tuple[int, int, int]


def text_scale(width: int, height: int) -> float:
    """cv2.putText font scale of captions on a ``width`` x ``height`` picture: the long side
    over 1,600 px, at least :data:`LABEL_FONT_SCALE` (a 320 x 240 frame: 0.45, a 1242 x 375
    KITTI frame: 0.78, a 6000 x 4000 photo: 3.75), so a caption is about as large a part of
    any picture and readable on the smallest."""
    return max(LABEL_FONT_SCALE, max(width, height) * TEXT_SCALE_PER_PX)


def line_thickness(font_scale: float) -> int:
    """Box outline thickness in pixels that goes with captions of ``font_scale`` (2 at
    :data:`LABEL_FONT_SCALE`)."""
    return max(2, round(font_scale * 2.5))


def _text_weight(font_scale: float) -> int:
    return max(1, round(font_scale * 1.5))


def _pad(font_scale: float) -> int:
    return max(LABEL_PAD, round(font_scale * 6))


def _tag_size(text: str, font_scale: float) -> tuple[tuple[int, int], int]:
    """((width, height), text height) of ``text``'s tag: the text and its padding."""
    import cv2

    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font_scale,
                                     _text_weight(font_scale))
    pad = _pad(font_scale)
    return (tw + 2 * pad, th + base + 2 * pad), th


def _draw_tag(out: NDArray[np.uint8], rect: Rect, text: str, text_height: int,
              font_scale: float, colour: Colour) -> None:
    """Darken ``rect`` of ``out`` to a quarter and write ``text`` in it (in place)."""
    import cv2

    x1, y1, x2, y2 = rect
    out[y1:y2, x1:x2] = (0.25 * out[y1:y2, x1:x2].astype(np.float64)).round().astype(np.uint8)
    pad = _pad(font_scale)
    cv2.putText(out, text, (x1 + pad, y1 + pad + text_height), cv2.FONT_HERSHEY_SIMPLEX,
                font_scale, colour, _text_weight(font_scale), cv2.LINE_AA)


def draw_boxes(
    image: NDArray[np.uint8], xyxy: ArrayLike, captions: Sequence[str] = (),
    *, colour: Colour = (255, 255, 255), colours: Sequence[Colour] = (), thickness: int = 2,
    font_scale: float = LABEL_FONT_SCALE, keep_clear: Sequence[Rect] = (),
) -> NDArray[np.uint8]:
    """A copy of the image with (N, 4) pixel boxes drawn (box n in ``colours[n]``, else
    ``colour``, over a black edge) and optional captions: text of the box's colour on a dark
    tag at ``font_scale``, placed by :func:`place_labels` so that no two overlap (first boxes
    first) nor cover a ``keep_clear`` rect, joined to their box by a line when not next to it;
    a caption with no room is left out."""
    import cv2

    out = np.ascontiguousarray(image.copy())
    boxes = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    tints = [colours[n] if n < len(colours) else colour for n in range(len(boxes))]
    for (x1, y1, x2, y2), tint in zip(boxes, tints, strict=True):
        p1 = (round(x1), round(y1))
        p2 = (max(round(x2) - 1, p1[0]), max(round(y2) - 1, p1[1]))
        cv2.rectangle(out, p1, p2, (0, 0, 0), thickness + 2)
        cv2.rectangle(out, p1, p2, tint, thickness)
    texts = [captions[n] if n < len(captions) else "" for n in range(len(boxes))]
    tags = [_tag_size(t, font_scale) for t in texts]
    named = [n for n, t in enumerate(texts) if t]
    spots = place_labels(boxes[named], [tags[n][0] for n in named],
                         (int(image.shape[1]), int(image.shape[0])), taken=keep_clear)
    weight = _text_weight(font_scale)
    for n, spot in zip(named, spots, strict=True):
        if spot is None:
            continue
        lx1, ly1, lx2, ly2 = spot
        x1, y1, x2, y2 = boxes[n]
        if ly2 < round(y1) - 4 or ly1 > round(y2) + 4:  # not next to its box: a leader line
            anchor = (round(min(max((lx1 + lx2) / 2, x1), x2 - 1)),
                      round(y1) if ly2 < y1 else round(y2) - 1)
            end = ((lx1 + lx2) // 2, ly2 if ly2 < y1 else ly1)
            cv2.line(out, anchor, end, (0, 0, 0), weight + 2, cv2.LINE_AA)
            cv2.line(out, anchor, end, tints[n], weight, cv2.LINE_AA)
        _draw_tag(out, spot, texts[n], tags[n][1], font_scale, tints[n])
    return out


def banner_rect(text: str, font_scale: float, image_size: tuple[int, int]) -> Rect | None:
    """Where :func:`draw_banner` puts ``text`` on a ``image_size`` = (W, H) picture: a tag
    centred at the top, inset by its padding; None when it does not fit."""
    (tw, th), _ = _tag_size(text, font_scale)
    width, height = image_size
    inset = _pad(font_scale)
    if tw > width or th + inset > height:
        return None
    left = (width - tw) // 2
    return (left, inset, left + tw, inset + th)


def draw_banner(image: NDArray[np.uint8], text: str, *, font_scale: float,
                colour: Colour = (255, 255, 255)) -> NDArray[np.uint8]:
    """A copy of the image with ``text`` on a dark tag at :func:`banner_rect` (the image as
    it is when the text does not fit)."""
    out = np.ascontiguousarray(image.copy())
    rect = banner_rect(text, font_scale, (int(image.shape[1]), int(image.shape[0])))
    if rect is not None:
        _draw_tag(out, rect, text, _tag_size(text, font_scale)[1], font_scale, colour)
    return out


def side_by_side(
    tiles: Sequence[tuple[str, NDArray[np.uint8]]], *, max_width: int = 800,
    max_height: int = 600, gap: int = 8,
) -> NDArray[np.uint8]:
    """One row of titled (title, (H, W, 3) image) tiles on white, e.g. reference | query |
    overlay: every tile scaled to the height of the first (each at most ``max_width`` x
    ``max_height``, aspect kept, never enlarged beyond that), a title bar above each."""
    import cv2

    if not tiles:
        raise ValueError("tiles: expected at least one (title, image), got none")
    h0, w0 = tiles[0][1].shape[:2]
    height = max(1, round(h0 * min(1.0, max_width / w0, max_height / h0)))
    scaled = []
    for _, img in tiles:
        h, w = img.shape[:2]
        width = max(1, round(w * height / h))
        if width > max_width:
            width = max_width
        scaled.append(cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
                      if (width, height) != (w, h) else img)
    bar = 24
    total = sum(t.shape[1] for t in scaled) + gap * (len(scaled) + 1)
    canvas = np.full((bar + height + gap, total, 3), 255, np.uint8)
    x = gap
    for (title, _), tile in zip(tiles, scaled, strict=True):
        th, tw = tile.shape[:2]
        canvas[bar:bar + th, x:x + tw] = tile
        cv2.putText(canvas, title, (x, bar - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1,
                    cv2.LINE_AA)
        x += tw + gap
    return canvas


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
