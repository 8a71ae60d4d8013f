"""Line charts as PNG, drawn with PIL (the report's mAP@X%recall curves, the paper's Fig. 6).

Drawn at twice the size and shrunk (Lanczos), so that lines and text are smooth; a missing value
(None) breaks its line. PIL is all it needs: importing a plotting library took longer than the
rest of a warm ``evaluate``.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from PIL import ImageDraw, ImageFont

#: Line colours, in order (matplotlib's "tab10").
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
_SCALE = 2


@dataclass(frozen=True)
class Series:
    """One line: its legend label and its y value at each of the chart's x values (None: no
    value there)."""

    label: str
    ys: tuple[float | None, ...]


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (ImportError, OSError, TypeError):  # a Pillow without FreeType
        return ImageFont.load_default()


def _text_size(draw: ImageDraw.ImageDraw, text: str,
               font: ImageFont.FreeTypeFont | ImageFont.ImageFont) -> tuple[float, float]:
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    return right - left, bottom - top


def line_chart_png(xs: Sequence[float], series: Sequence[Series], *, x_label: str,
                   y_label: str, title: str, y_range: tuple[float, float] = (0.0, 100.0),
                   y_step: float = 20.0, size: tuple[int, int] = (640, 440)) -> bytes:
    """PNG bytes of ``series`` over the x values ``xs`` (ticks at each x; y gridlines every
    ``y_step`` over ``y_range``), with a legend in the lower left corner."""
    from PIL import Image, ImageDraw

    for s in series:
        if len(s.ys) != len(xs):
            raise ValueError(f"series {s.label!r}: expected {len(xs)} values, got {len(s.ys)}")
    k = _SCALE
    width, height = size[0] * k, size[1] * k
    image = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(image)
    font, small = _font(13 * k), _font(11 * k)
    left, right, top, bottom = 62 * k, width - 16 * k, 34 * k, height - 52 * k
    x_lo, x_hi = min(xs), max(xs)
    pad = 0.05 * (x_hi - x_lo or 1.0)
    x_lo, x_hi = x_lo - pad, x_hi + pad
    y_lo, y_hi = y_range

    def px(x: float, y: float) -> tuple[float, float]:
        return (left + (x - x_lo) / (x_hi - x_lo) * (right - left),
                bottom - (y - y_lo) / (y_hi - y_lo) * (bottom - top))

    grid = "#e3e3e3"
    y = y_lo
    while y <= y_hi + 1e-9:
        _, gy = px(x_lo, y)
        draw.line([(left, gy), (right, gy)], fill=grid, width=k)
        text = f"{y:g}"
        tw, th = _text_size(draw, text, small)
        draw.text((left - 8 * k - tw, gy - th / 2 - 2 * k), text, fill="black", font=small)
        y += y_step
    for x in xs:
        gx, _ = px(x, y_lo)
        draw.line([(gx, top), (gx, bottom)], fill=grid, width=k)
        text = f"{x:g}"
        tw, _ = _text_size(draw, text, small)
        draw.text((gx - tw / 2, bottom + 6 * k), text, fill="black", font=small)
    draw.rectangle([left, top, right, bottom], outline="black", width=k)
    for n, s in enumerate(series):
        colour = COLOURS[n % len(COLOURS)]
        points = [px(x, v) if v is not None else None for x, v in zip(xs, s.ys, strict=True)]
        for a, b in pairwise(points):
            if a is not None and b is not None:
                draw.line([a, b], fill=colour, width=2 * k)
        for p in points:
            if p is not None:
                r = 4 * k
                draw.ellipse([p[0] - r, p[1] - r, p[0] + r, p[1] + r], fill=colour)
    if series:
        rows = [_text_size(draw, s.label, small) for s in series]
        row_h = max(h for _, h in rows) + 6 * k
        box_w = max(w for w, _ in rows) + 40 * k
        x0, y1 = left + 8 * k, bottom - 8 * k
        y0 = y1 - row_h * len(series) - 6 * k
        draw.rectangle([x0, y0, x0 + box_w, y1], fill="white", outline="#bbbbbb", width=k)
        for n, s in enumerate(series):
            cy = y0 + 3 * k + row_h * n + row_h / 2
            colour = COLOURS[n % len(COLOURS)]
            draw.line([(x0 + 6 * k, cy), (x0 + 28 * k, cy)], fill=colour, width=2 * k)
            draw.text((x0 + 34 * k, cy - rows[n][1] / 2 - 2 * k), s.label, fill="black",
                      font=small)
    tw, _ = _text_size(draw, title, font)
    draw.text(((left + right) / 2 - tw / 2, 10 * k), title, fill="black", font=font)
    tw, _ = _text_size(draw, x_label, font)
    draw.text(((left + right) / 2 - tw / 2, height - 26 * k), x_label, fill="black", font=font)
    label = Image.new("RGB", _text_box(draw, y_label, font), "white")
    ImageDraw.Draw(label).text((0, 0), y_label, fill="black", font=font)
    turned = label.rotate(90, expand=True)
    image.paste(turned, (8 * k, int((top + bottom) / 2 - turned.height / 2)))
    buf = io.BytesIO()
    image.resize(size, Image.Resampling.LANCZOS).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def _text_box(draw: ImageDraw.ImageDraw, text: str,
              font: ImageFont.FreeTypeFont | ImageFont.ImageFont) -> tuple[int, int]:
    """(width, height) of a box that holds ``text`` drawn at (0, 0)."""
    _, _, right, bottom = draw.textbbox((0, 0), text, font=font)
    return int(right) + 2, int(bottom) + 2
