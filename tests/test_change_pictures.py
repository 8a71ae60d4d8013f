"""Pictures of change objects on real images with hand-made :class:`Changes`: each object's box
in its kind's colour on the right image, captions scaled to the picture and whole, "no change
found" only on a no-change verdict, disappeared objects on the reference of the panel, the
ground truth's boxes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from objchange.changes import ChangeObject, Changes
from objchange.components.thumbnail import shrink
from objchange.core.boxes import Boxes
from objchange.core.image import read_image
from objchange.core.resize import resize_rgb
from objchange.datasets.demo import CHANGE_BOX, demo_pair
from objchange.render.outputs import (
    KIND_COLOURS,
    NO_CHANGE_TEXT,
    TRUTH_COLOUR,
    overlay_picture,
    panel_picture,
    truth_picture,
)
from objchange.render.pictures import heatmap_overlay
from objchange.result import ChangeResult

Box = tuple[float, float, float, float]
MAGENTA, WHITE, CYAN = KIND_COLOURS["appeared"], KIND_COLOURS["changed"], KIND_COLOURS[
    "disappeared"]


def result_for(size: tuple[int, int], hot: Box, *, reference_size: tuple[int, int] | None = None
               ) -> ChangeResult:
    """A result over a ``size`` image whose LOC is 1 on the 32 px cells of ``hot``, 0.2
    elsewhere (its objects do not matter to pictures of change objects)."""
    w, h = size
    loc = np.full((max(1, round(h / 32)), max(1, round(w / 32))), 0.2, np.float32)
    gh, gw = loc.shape
    x1, y1, x2, y2 = hot
    loc[int(y1 * gh / h):int(np.ceil(y2 * gh / h)), int(x1 * gw / w):int(np.ceil(x2 * gw / w))] = 1
    none = Boxes(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64),
                 np.zeros(0, np.int8), data={"loc": np.zeros(0, np.float32)})
    return ChangeResult("aligned", loc, none, size, size, reference_size or size)


def verdict(*objects: ChangeObject, score: float = 0.9) -> Changes:
    return Changes(objects, score, 0.5)


def is_colour(picture: NDArray[np.uint8], colour: tuple[int, int, int]) -> NDArray[np.bool_]:
    """(..., ) where the (..., 3) ``picture`` is exactly ``colour``."""
    return np.asarray((picture == np.array(colour, np.uint8)).all(axis=-1))


def near_colour(picture: NDArray[np.uint8], colour: tuple[int, int, int], tolerance: int = 48
                ) -> NDArray[np.bool_]:
    """Where ``picture`` is within ``tolerance`` of ``colour`` in every channel (anti-aliased
    text)."""
    return np.asarray((np.abs(picture.astype(int) - colour) <= tolerance).all(axis=-1))


def test_overlay_boxes_the_query_objects_in_their_kinds_colours() -> None:
    pair = demo_pair()
    new = ChangeObject(CHANGE_BOX, "appeared", "query", "cat", 0.91)
    other = ChangeObject((420.0, 100.0, 520.0, 260.0), "changed", "query", None, 0.55)
    gone = ChangeObject((560.0, 60.0, 700.0, 200.0), "disappeared", "reference", "car", 0.77)
    result = result_for((741, 500), CHANGE_BOX)
    out = overlay_picture(result, pair.query, changes=verdict(new, other, gone))
    assert out.shape == pair.query.shape
    for obj, colour in ((new, MAGENTA), (other, WHITE)):
        x1, y1, x2, y2 = (round(v) for v in obj.box)
        assert is_colour(out[(y1 + y2) // 2, [x1, x2 - 1]][None], colour).all(), obj
        assert is_colour(out[[y1, y2 - 1], (x1 + x2) // 2][None], colour).all(), obj
    # the disappeared object is not on the query: its edges keep the (tinted) query
    x1, y1, x2, y2 = (round(v) for v in gone.box)
    assert not is_colour(out[y1:y2, x1:x2], CYAN).any()
    np.testing.assert_array_equal(out[(y1 + y2) // 2, x1], heatmap_overlay(
        pair.query, result.loc, alpha=0.3)[(y1 + y2) // 2, x1])
    # a thumbnail: boxes scaled from the result's image size
    small = shrink(pair.query, width=370)
    thumb = overlay_picture(result, small, changes=verdict(new))
    x1, y1, x2, y2 = (round(v * 370 / 741) for v in new.box)
    assert is_colour(thumb[(y1 + y2) // 2, x1 - 1:x1 + 2], MAGENTA).any()
    assert is_colour(thumb[(y1 + y2) // 2, x2 - 2:x2 + 1], MAGENTA).any()


def test_the_tint_is_lighter_with_change_objects() -> None:
    pair = demo_pair()
    result = result_for((741, 500), CHANGE_BOX)
    today = overlay_picture(result, pair.query, changes=None)
    light = overlay_picture(result, pair.query, changes=verdict())
    x1, y1, x2, y2 = (round(v) for v in CHANGE_BOX)
    inside = (slice(y1 + 40, y2 - 40), slice(x1 + 40, x2 - 40))  # hot cells, away from lines
    query = pair.query[inside].astype(float)
    assert 0 < np.abs(light[inside] - query).mean() < 0.75 * np.abs(today[inside] - query).mean()


def caption_extent(image: NDArray[np.uint8], obj: ChangeObject, size: tuple[int, int]
                   ) -> tuple[int, int, int, int]:
    """(x1, y1, x2, y2) of the pixels a caption changed: the overlay with ``obj`` against the
    overlay without it, less a band around the box's outline."""
    result = result_for(size, obj.box)
    with_it = overlay_picture(result, image, changes=verdict(obj))
    without = overlay_picture(result, image, changes=verdict())
    changed = (with_it != without).any(axis=2)
    x1, y1, x2, y2 = (round(v * image.shape[1] / size[0]) for v in obj.box)
    band = max(12, image.shape[1] // 300)
    outline = np.zeros_like(changed)
    outline[max(0, y1 - band):y2 + band, max(0, x1 - band):x2 + band] = True
    outline[y1 + band:y2 - band, x1 + band:x2 - band] = False
    ys, xs = np.nonzero(changed & ~outline)
    assert ys.size, "no caption drawn"
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


@pytest.mark.parametrize("frame", ["cdnet", "kitti", "photo"])
def test_captions_scale_with_the_picture_and_stay_whole_inside_it(frame: str,
                                                                  shared_dir: Path) -> None:
    import cv2

    data = shared_dir / "data"
    if frame == "cdnet":
        image = read_image(data / "cdnet2014/cameraJitter/traffic/input/in000900.jpg")
    elif frame == "kitti":
        image = read_image(data / "kitti2015-stereo-pair/training/image_2/000046_10.png")
    else:  # a 6000 x 4000 photo
        image = resize_rgb(read_image(data / "PennFudanPed/PNGImages/FudanPed00001.png"),
                           (6000, 4000))
    h, w = image.shape[:2]
    assert (w, h) in {(320, 240), (1242, 375), (6000, 4000)}
    # a person at the right edge, low in the frame: its caption must shift inside
    obj = ChangeObject((0.8 * w, 0.55 * h, float(w), 0.9 * h), "appeared", "query", "person",
                       0.91)
    x1, y1, x2, y2 = caption_extent(image, obj, (w, h))
    assert x1 >= 0 and y1 >= 0 and x2 <= w and y2 <= h
    (text_w, text_h), _ = cv2.getTextSize(obj.caption, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)
    width = x2 - x1
    assert width >= text_w * 0.45  # the whole caption, at least at the smallest scale
    assert 0.1 * w <= width <= 0.5 * w, (width, w)  # a readable part of any picture
    assert y2 - y1 >= 16  # a tag at least 16 px high: 10 px letters
    # the caption's text is drawn in the kind's colour
    out = overlay_picture(result_for((w, h), obj.box), image, changes=verdict(obj))
    assert near_colour(out[y1:y2, x1:x2], MAGENTA).sum() > text_h


def test_no_change_found_only_when_the_verdict_is_no() -> None:
    import cv2

    pair = demo_pair()
    result = result_for((741, 500), CHANGE_BOX)  # hot cells low on the left, far from the top
    tint = heatmap_overlay(pair.query, result.loc, alpha=0.3)
    top = slice(0, 60)
    yes = overlay_picture(result, pair.query, changes=verdict(score=0.5))
    no = overlay_picture(result, pair.query, changes=verdict(score=0.49))
    today = overlay_picture(result, pair.query, changes=None)
    np.testing.assert_array_equal(yes[top], tint[top])  # nothing written at the top
    words = near_colour(no[top], WHITE) & ~near_colour(tint[top], WHITE)
    ys, xs = np.nonzero(words)
    assert ys.size > 200
    (text_w, _), _ = cv2.getTextSize(NO_CHANGE_TEXT, cv2.FONT_HERSHEY_SIMPLEX, 1.5 * 0.46, 1)
    assert abs((xs.max() - xs.min()) - text_w) < 0.1 * text_w  # the words' width, centred
    assert abs((xs.max() + xs.min()) / 2 - 741 / 2) < 10
    assert (near_colour(today[top], WHITE) & ~near_colour(tint[top], WHITE)).sum() < 20
    # no outline of the top cells on a no-change verdict: the rest is the tint
    np.testing.assert_array_equal(no[60:], tint[60:])
    assert (yes[60:] != tint[60:]).any()


def test_panel_draws_disappeared_objects_on_the_reference() -> None:
    pair = demo_pair()
    reference, query = shrink(pair.query, width=480), shrink(pair.reference, width=480)
    gone = ChangeObject(CHANGE_BOX, "disappeared", "reference", "cat", 0.8)  # swapped pair
    new = ChangeObject((420.0, 100.0, 520.0, 260.0), "appeared", "query", None, 0.6)
    changes = verdict(gone, new)
    result = result_for((741, 500), (420.0, 100.0, 520.0, 260.0))
    overlay = overlay_picture(result, query, changes=changes)
    panel = panel_picture(reference, query, overlay, changes=changes, reference_size=(741, 500))
    plain = panel_picture(reference, query, overlay, changes=None)
    bar, gap, tile_w = 24, 8, reference.shape[1]
    assert panel.shape == plain.shape
    s = 480 / 741
    x1, y1, x2, y2 = (round(v * s) for v in CHANGE_BOX)
    left_edge = panel[bar + (y1 + y2) // 2, gap + x1 - 1:gap + x1 + 2]
    assert is_colour(left_edge[None], CYAN).any()
    ref_tile = (slice(bar, bar + reference.shape[0]), slice(gap, gap + tile_w))
    assert is_colour(panel[ref_tile], CYAN).sum() > 2 * (x2 - x1 + y2 - y1)
    assert not is_colour(panel[ref_tile], MAGENTA).any()
    right = (slice(None), slice(gap + tile_w, None))
    assert not is_colour(panel[right], CYAN).any()  # nothing gone on the query or overlay
    np.testing.assert_array_equal(panel[right], plain[right])
    assert is_colour(panel[right], MAGENTA).any()  # the new object, on the overlay


def test_truth_picture_draws_the_ground_truth_boxes() -> None:
    pair = demo_pair()
    query, reference = shrink(pair.query, width=480), shrink(pair.reference, width=480)
    s = 480 / 741
    truth = result_for((741, 500), CHANGE_BOX).loc > 0.5
    alone = truth_picture(query, truth, pair.change, (741, 500))
    assert alone.shape == query.shape
    x1, y1, x2, y2 = (round(v * s) for v in CHANGE_BOX)
    assert is_colour(alone[(y1 + y2) // 2, x1 - 1:x1 + 2][None], TRUTH_COLOUR).any()
    assert is_colour(alone[y2 - 2:y2 + 1, (x1 + x2) // 2][None], TRUTH_COLOUR).any()
    gone = [[300.0, 100.0, 400.0, 200.0]]
    both = truth_picture(query, truth, pair.change, (741, 500), reference=reference,
                         disappeared=gone, reference_size=(741, 500))
    assert both.shape[1] > 2 * query.shape[1]  # reference | query
    gx1, gy1, _, gy2 = (round(v * s) for v in gone[0])
    assert is_colour(both[24 + (gy1 + gy2) // 2, 8 + gx1 - 1:8 + gx1 + 2][None],
                     TRUTH_COLOUR).any()
