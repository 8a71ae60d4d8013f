"""Writing one detection's files: loc.npy, loc_pixels.npy (with a pixel-level map), result.json,
mask.png, overlay.png, panel.png, top_cells.png."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from objchange.changes import ChangeKind, ChangeObject, Changes
from objchange.io import atomic
from objchange.io.atomic import npy_bytes
from objchange.io.image_files import encode_image
from objchange.render.pictures import (
    Colour,
    Rect,
    banner_rect,
    draw_banner,
    draw_boxes,
    heatmap_overlay,
    line_thickness,
    mask_image,
    outline_cells,
    side_by_side,
    text_scale,
    top_cells_panel,
)
from objchange.result import ChangeResult

#: A detection's data files (written with or without pictures; ``loc_pixels.npy`` only for a
#: result with a pixel-level map).
DATA_FILES = ("loc.npy", "loc_pixels.npy", "result.json", "mask.png")
OUTPUT_FILES = (*DATA_FILES, "overlay.png", "panel.png", "top_cells.png")


#: Box and caption colour of each kind of change object (RGB): magenta, white, cyan.
KIND_COLOURS: dict[ChangeKind, Colour] = {"appeared": (255, 64, 255), "changed": (255, 255, 255),
                                          "disappeared": (0, 255, 255)}
#: The heat map's opacity at the highest LOC on pictures of change objects (lighter than
#: :func:`heatmap_overlay`'s default, so the objects stay visible).
CHANGES_TINT = 0.3
#: What a picture says when the pair's verdict is no.
NO_CHANGE_TEXT = "no change found"


def _scale_to(image: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.float64]:
    """(4,) factors from pixels of an image of ``size`` = (W, H) to pixels of ``image``."""
    return np.array([image.shape[1] / size[0], image.shape[0] / size[1]] * 2)


def draw_change_objects(image: NDArray[np.uint8], objects: Sequence[ChangeObject],
                        size: tuple[int, int], *, keep_clear: Sequence[Rect] = ()
                        ) -> NDArray[np.uint8]:
    """``image`` (a picture of an image of ``size`` = (W, H), e.g. a thumbnail) with each
    object's box in its kind's colour (:data:`KIND_COLOURS`) and its caption (``new person
    0.91``) at a font scaled to the picture (:func:`text_scale`)."""
    scale = text_scale(int(image.shape[1]), int(image.shape[0]))
    boxes = np.array([o.box for o in objects], np.float64).reshape(-1, 4)
    return draw_boxes(image, boxes * _scale_to(image, size), [o.caption for o in objects],
                      colours=[KIND_COLOURS[o.kind] for o in objects],
                      thickness=line_thickness(scale), font_scale=scale, keep_clear=keep_clear)


def overlay_picture(result: ChangeResult, query: NDArray[np.uint8], *, changes: Changes | None,
                    count: int = 5, top: float = 0.1) -> NDArray[np.uint8]:
    """The query at the size of ``query`` (boxes scaled from ``result.image_size`` when the
    query was decoded reduced, or is a thumbnail) with the LOC heat map (opacity growing with
    LOC) and:

    - with ``changes``: a lighter tint (:data:`CHANGES_TINT`), the query's shown change
      objects (:meth:`Changes.shown`: appeared, changed) boxed and captioned, and either the
      outline of the ``top`` fraction of cells (the change mask) when ``changes.changed``, or
      "no change found" at the top;
    - without (None): the outline of the top cells and the ``count`` top proposals
      (:meth:`ChangeResult.top_objects`) boxed with their source or label and LOC (Fig. 1).
    """
    if changes is None:
        objects = result.top_objects(count)
        loc = objects.data["loc"]
        names = objects.label_names()
        captions = [f"{names[n] or objects.source_names[n]} {loc[n]:.2f}"
                    for n in range(len(loc))]
        shaded = outline_cells(heatmap_overlay(query, result.loc), result.mask(top=top))
        return draw_boxes(shaded, objects.xyxy * _scale_to(query, result.image_size), captions)
    size = (int(query.shape[1]), int(query.shape[0]))
    shaded = heatmap_overlay(query, result.loc, alpha=CHANGES_TINT)
    if changes.changed:
        shaded = outline_cells(shaded, result.mask(top=top),
                               thickness=line_thickness(text_scale(*size)))
    banner_scale = 1.5 * text_scale(*size)
    banner = None if changes.changed else banner_rect(NO_CHANGE_TEXT, banner_scale, size)
    boxed = draw_change_objects(shaded, [o for o in changes.shown() if o.image == "query"],
                                result.image_size, keep_clear=() if banner is None else (banner,))
    return boxed if changes.changed else draw_banner(boxed, NO_CHANGE_TEXT,
                                                     font_scale=banner_scale)


def panel_picture(reference: NDArray[np.uint8], query: NDArray[np.uint8],
                  overlay: NDArray[np.uint8], *, changes: Changes | None,
                  reference_size: tuple[int, int] | None = None) -> NDArray[np.uint8]:
    """reference | query | overlay side by side, titled; with ``changes``, its shown disappeared
    objects (:meth:`Changes.shown`; boxes in the pixels of the reference image of
    ``reference_size``, default the size of ``reference``) are boxed and captioned on the
    reference."""
    gone = [] if changes is None else [o for o in changes.shown() if o.image == "reference"]
    if gone:
        size = reference_size or (int(reference.shape[1]), int(reference.shape[0]))
        reference = draw_change_objects(reference, gone, size)
    return side_by_side([("reference", reference), ("query", query),
                         ("change (LOC, top cells, objects)", overlay)])


#: Colour of the ground truth's boxes (RGB): green, and of its cells' outline: pale green.
TRUTH_COLOUR: Colour = (0, 230, 0)
TRUTH_CELLS_COLOUR: Colour = (170, 255, 170)


def truth_picture(query: NDArray[np.uint8], truth: ArrayLike, boxes: ArrayLike,
                  query_size: tuple[int, int], *, reference: NDArray[np.uint8] | None = None,
                  disappeared: ArrayLike = (), reference_size: tuple[int, int] | None = None
                  ) -> NDArray[np.uint8]:
    """The ground truth: the query (a picture of the ``query_size`` = (W, H) image) with the
    (h, w) bool ``truth`` cells outlined (thin, :data:`TRUTH_CELLS_COLOUR`) and the (K, 4)
    ``boxes`` (query pixels) drawn (:data:`TRUTH_COLOUR`); with disappeared boxes ((M, 4), in
    pixels of the reference image of ``reference_size``), the reference with them drawn
    beside it."""
    scale = text_scale(int(query.shape[1]), int(query.shape[0]))

    def boxed(image: NDArray[np.uint8], xyxy: ArrayLike, size: tuple[int, int]
              ) -> NDArray[np.uint8]:
        return draw_boxes(image, np.asarray(xyxy, np.float64).reshape(-1, 4)
                          * _scale_to(image, size), colour=TRUTH_COLOUR,
                          thickness=line_thickness(scale), font_scale=scale)

    marked = boxed(outline_cells(query, truth, colour=TRUTH_CELLS_COLOUR, thickness=1), boxes,
                   query_size)
    gone = np.asarray(disappeared, np.float64).reshape(-1, 4)
    if reference is None or not len(gone):
        return marked
    ref_size = reference_size or (int(reference.shape[1]), int(reference.shape[0]))
    return side_by_side([("reference: gone (truth)", boxed(reference, gone, ref_size)),
                         ("query: truth", marked)])


def detection_files(result: ChangeResult, reference: NDArray[np.uint8] | None,
                    query: NDArray[np.uint8] | None, *, top: float = 0.1
                    ) -> dict[str, bytes]:
    """{file name: bytes} of one detection's files but ``result.json`` (:data:`OUTPUT_FILES`;
    :func:`write_detection` adds it last, with the rendering time), rendered in memory; without
    the images (None) only the other :data:`DATA_FILES`.

    ``reference`` and ``query`` are the (H, W, 3) images as decoded (the query's size is
    ``result.image_size``, or smaller for a large JPEG decoded reduced). ``mask.png`` is the
    pixel-level mask (:meth:`ChangeResult.pixel_mask`) where the result has a pixel-level map,
    else the ``top`` cells.
    """
    width, height = result.image_size
    mask = result.mask(top=top)
    pixels = result.pixel_mask(top=top)
    files = {
        "loc.npy": npy_bytes(result.loc),
        "mask.png": encode_image(mask_image(mask if pixels is None else pixels, width, height)),
    }
    if result.loc_pixels is not None:
        files["loc_pixels.npy"] = npy_bytes(result.loc_pixels)
    if reference is None or query is None:
        return files
    overlay = overlay_picture(result, query, changes=result.changes, top=top)
    return {
        **files,
        "overlay.png": encode_image(overlay),
        "panel.png": encode_image(panel_picture(reference, query, overlay,
                                                changes=result.changes,
                                                reference_size=result.reference_size)),
        "top_cells.png": encode_image(top_cells_panel(query, result.loc, mask)),
    }


def write_detection(result: ChangeResult, reference: NDArray[np.uint8] | None,
                    query: NDArray[np.uint8] | None, out: Path, *, top: float = 0.1,
                    extra: Mapping[str, bytes] | None = None
                    ) -> tuple[dict[str, Path], ChangeResult]:
    """Render everything (no pictures without the images: :func:`detection_files`), then
    write it into folder ``out`` as one set, result.json last listing the others' sizes and
    SHA-256 (:func:`objchange.io.atomic.write_set`: :func:`objchange.io.atomic.read_set` reads
    the old complete set or the new one); ``extra`` files join the set. Returns {file name:
    path} and ``result`` with the rendering time added to its ``write`` stage, as result.json
    records it (the folder write itself follows it)."""
    from objchange.core.timings import with_total

    start = time.perf_counter()
    files = detection_files(result, reference, query, top=top)
    if result.timings:
        stages = {k: v for k, v in result.timings.items() if k != "total"}
        stages["write"] = stages.get("write", 0.0) + time.perf_counter() - start
        result = dataclasses.replace(result, timings=with_total(stages))
    record = {**result.to_json(), "mask_top": top,
              "loc_pixels": None if result.loc_pixels is None else "loc_pixels.npy",
              "mask": "loc_pixels" if result.loc_pixels is not None else "loc"}
    return atomic.write_set(out, {**files, **(extra or {})}, record), result
