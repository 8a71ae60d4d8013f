"""Writing one detection's files: loc.npy, loc_pixels.npy (with a pixel-level map), result.json,
mask.png, overlay.png, panel.png, top_cells.png."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.io import atomic
from objchange.io.atomic import json_bytes, npy_bytes
from objchange.render.pictures import (
    draw_boxes,
    encode_image,
    heatmap_overlay,
    mask_image,
    outline_cells,
    side_by_side,
    top_cells_panel,
)
from objchange.result import ChangeResult

#: A detection's data files (written with or without pictures; ``loc_pixels.npy`` only for a
#: result with a pixel-level map).
DATA_FILES = ("loc.npy", "loc_pixels.npy", "result.json", "mask.png")
OUTPUT_FILES = (*DATA_FILES, "overlay.png", "panel.png", "top_cells.png")


def overlay_picture(result: ChangeResult, query: NDArray[np.uint8], *, count: int = 5,
                    top: float = 0.1) -> NDArray[np.uint8]:
    """The query with the LOC heat map (opacity growing with LOC), the outline of the ``top``
    fraction of cells (the change mask) and the ``count`` top change objects boxed (Fig. 1), at
    the size of ``query`` (boxes scaled from ``result.image_size`` when the query was decoded
    reduced)."""
    objects = result.top_objects(count)
    loc = objects.data["loc"]
    names = objects.label_names()
    captions = [f"{names[n] or objects.source_names[n]} {loc[n]:.2f}" for n in range(len(loc))]
    shaded = outline_cells(heatmap_overlay(query, result.loc), result.mask(top=top))
    scale = np.array([query.shape[1] / result.image_size[0],
                      query.shape[0] / result.image_size[1]] * 2)
    return draw_boxes(shaded, objects.xyxy * scale, captions)


def panel_picture(reference: NDArray[np.uint8], query: NDArray[np.uint8],
                  overlay: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """reference | query | overlay side by side, titled."""
    return side_by_side([("reference", reference), ("query", query),
                         ("change (LOC, top cells, objects)", overlay)])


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
    overlay = overlay_picture(result, query, top=top)
    return {
        **files,
        "overlay.png": encode_image(overlay),
        "panel.png": encode_image(panel_picture(reference, query, overlay)),
        "top_cells.png": encode_image(top_cells_panel(query, result.loc, mask)),
    }


def write_detection(result: ChangeResult, reference: NDArray[np.uint8] | None,
                    query: NDArray[np.uint8] | None, out: Path, *, top: float = 0.1,
                    extra: Mapping[str, bytes] | None = None
                    ) -> tuple[dict[str, Path], ChangeResult]:
    """Render everything (no pictures without the images: :func:`detection_files`), then
    write it into folder ``out`` as one set (:func:`objchange.io.atomic.write_folder`: a
    reader sees the old complete set or the new one); ``extra`` files join the set. Returns
    {file name: path} and ``result`` with the rendering time added to its ``write`` stage, as
    result.json records it (the folder write itself follows it)."""
    from objchange.run.timings import with_total

    start = time.perf_counter()
    files = detection_files(result, reference, query, top=top)
    if result.timings:
        stages = {k: v for k, v in result.timings.items() if k != "total"}
        stages["write"] = stages.get("write", 0.0) + time.perf_counter() - start
        result = dataclasses.replace(result, timings=with_total(stages))
    files["result.json"] = json_bytes({
        **result.to_json(), "mask_top": top,
        "loc_pixels": None if result.loc_pixels is None else "loc_pixels.npy",
        "mask": "loc_pixels" if result.loc_pixels is not None else "loc"})
    return atomic.write_folder(out, {**files, **(extra or {})}), result
