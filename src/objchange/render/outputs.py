"""Writing one detection's files: loc.npy, result.json, mask.png, overlay.png, panel.png,
top_cells.png."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.io import atomic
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

OUTPUT_FILES = ("loc.npy", "result.json", "mask.png", "overlay.png", "panel.png",
                "top_cells.png")


def overlay_picture(result: ChangeResult, query: NDArray[np.uint8], *, count: int = 5,
                    top: float = 0.1) -> NDArray[np.uint8]:
    """The query with the LOC heat map (opacity growing with LOC), the outline of the ``top``
    fraction of cells (the change mask) and the ``count`` top change objects boxed (Fig. 1)."""
    objects = result.top_objects(count)
    loc = objects.data["loc"]
    names = objects.label_names()
    captions = [f"{names[n] or objects.source_names[n]} {loc[n]:.2f}" for n in range(len(loc))]
    shaded = outline_cells(heatmap_overlay(query, result.loc), result.mask(top=top))
    return draw_boxes(shaded, objects.xyxy, captions)


def panel_picture(reference: NDArray[np.uint8], query: NDArray[np.uint8],
                  overlay: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """reference | query | overlay side by side, titled."""
    return side_by_side([("reference", reference), ("query", query),
                         ("change (LOC, top cells, objects)", overlay)])


def write_detection(result: ChangeResult, reference: NDArray[np.uint8],
                    query: NDArray[np.uint8], out: Path, *, top: float = 0.1) -> dict[str, Path]:
    """Render everything first, then write each file atomically into ``out``; returns the paths.

    ``reference`` and ``query`` are the (H, W, 3) images as given (the query's size is
    ``result.image_size``).
    """
    width, height = result.image_size
    mask = result.mask(top=top)
    overlay = overlay_picture(result, query, top=top)
    blobs = {
        "mask.png": encode_image(mask_image(mask, width, height)),
        "overlay.png": encode_image(overlay),
        "panel.png": encode_image(panel_picture(reference, query, overlay)),
        "top_cells.png": encode_image(top_cells_panel(query, result.loc, mask)),
    }
    paths = {"loc.npy": atomic.write_npy(out / "loc.npy", result.loc),
             "result.json": atomic.write_json(out / "result.json",
                                              {**result.to_json(), "mask_top": top})}
    for name, data in blobs.items():
        paths[name] = atomic.write_bytes(out / name, data)
    return paths
