"""objchange.render.chart: the report's line chart drawn with PIL."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from objchange.render.chart import COLOURS, Series, line_chart_png


def colour_rows(png: bytes, colour: str) -> np.ndarray:
    """Row index of every pixel within a small distance of ``colour``."""
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    want = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
    rows, _ = np.nonzero(np.abs(rgb - want).sum(axis=2) < 30)
    return rows


def test_lines_sit_at_their_values_and_none_breaks_a_line() -> None:
    xs = (10, 20, 50, 100)
    png = line_chart_png(xs, [Series("high", (80.0,) * 4), Series("low", (20.0, 20.0, None, 20.0))],
                         x_label="x", y_label="y", title="t", size=(400, 300))
    assert Image.open(io.BytesIO(png)).size == (400, 300)
    high, low = colour_rows(png, COLOURS[0]), colour_rows(png, COLOURS[1])
    assert high.size and low.size
    # y = 80 is drawn above y = 20 (rows grow downwards), most of each line at one height
    assert np.median(high) < np.median(low)
    assert np.mean(np.abs(high - np.median(high)) < 6) > 0.6
    # "low" has a gap around x = 50: fewer of its pixels than of the unbroken "high" line
    assert low.size < high.size


def test_series_of_the_wrong_length_is_an_error() -> None:
    with pytest.raises(ValueError, match=r"series 'a': expected 4 values, got 2"):
        line_chart_png((10, 20, 50, 100), [Series("a", (1.0, 2.0))], x_label="x", y_label="y",
                       title="t")
