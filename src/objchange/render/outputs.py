"""Writing one detection's files: loc.npy, result.json, mask.png, overlay.png, top_cells.png."""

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
    top_cells_panel,
)
from objchange.result import ChangeResult

OUTPUT_FILES = ("loc.npy", "result.json", "mask.png", "overlay.png", "top_cells.png")


def overlay_picture(result: ChangeResult, query: NDArray[np.uint8], *, count: int = 5
                    ) -> NDArray[np.uint8]:
    """The query with the LOC heat map and the ``count`` top change objects boxed (Fig. 1)."""
    objects = result.top_objects(count)
    loc = objects.data["loc"]
    names = objects.label_names()
    captions = [f"{names[n] or objects.source_names[n]} {loc[n]:.2f}" for n in range(len(loc))]
    return draw_boxes(heatmap_overlay(query, result.loc), objects.xyxy, captions)


def write_detection(result: ChangeResult, query: NDArray[np.uint8], out: Path, *,
                    top: float = 0.1) -> dict[str, Path]:
    """Render everything first, then write each file atomically into ``out``; returns the paths.

    ``query`` is the (H, W, 3) query image as given (``result.image_size``).
    """
    width, height = result.image_size
    mask = result.mask(top=top)
    blobs = {
        "mask.png": encode_image(mask_image(mask, width, height)),
        "overlay.png": encode_image(overlay_picture(result, query)),
        "top_cells.png": encode_image(top_cells_panel(query, result.loc, mask)),
    }
    paths = {"loc.npy": atomic.write_npy(out / "loc.npy", result.loc),
             "result.json": atomic.write_json(out / "result.json",
                                              {**result.to_json(), "mask_top": top})}
    for name, data in blobs.items():
        paths[name] = atomic.write_bytes(out / name, data)
    return paths
