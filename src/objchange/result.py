"""The result of change detection for one query image."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from objchange.changes import Changes
from objchange.core.boxes import Boxes, nms, source_code
from objchange.core.grid import Grid
from objchange.core.integral import FeatureMap
from objchange.core.prepare import PreparedImage

if TYPE_CHECKING:
    from objchange.methods.registry import MethodOutput


@dataclass(frozen=True, eq=False)
class ChangeResult:
    """LOC grid and scored objects of a query image (plain data: nothing is transformed here;
    :meth:`from_output` makes one from a method's working-image output).

    Attributes:
        method: the method that made it.
        loc: (h, w) float32 LOC grid over the query's working image (32 px cells).
        objects: the query objects (proposals, grid cells or keypoint patches) in query-image
            pixels, highest LOC first (ties: the method's order); ``data["loc"]`` is each one's
            (N,) float32 LOC, ``scores`` the detector / objectness scores.
        image_size, working_size, reference_size: (width, height) in pixels.
        info: what the method did (JSON-ready; e.g. whether an alignment was found).
        timings: seconds per stage (:mod:`objchange.core.timings`; empty when not timed).
        changes: the change objects and the pair's verdict (:mod:`objchange.change_stage`;
            None for a result made without the object stage).
        loc_pixels: (H, W) float32 pixel-level change map in query pixels (``image_size``): the
            LOC grid refined along the query's edges (:func:`objchange.core.refine.refine_loc`);
            None when the detection was not refined.
    """

    method: str
    loc: NDArray[np.float32]
    objects: Boxes
    image_size: tuple[int, int]
    working_size: tuple[int, int]
    reference_size: tuple[int, int]
    info: Mapping[str, Any] = field(default_factory=dict)
    timings: Mapping[str, float] = field(default_factory=dict)
    changes: Changes | None = None
    loc_pixels: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        if "loc" not in self.objects.data:
            raise ValueError("objects: expected a data['loc'] column with each object's LOC")
        expected = (self.image_size[1], self.image_size[0])
        if self.loc_pixels is not None and self.loc_pixels.shape != expected:
            raise ValueError(f"loc_pixels: expected an (H, W) map of the query's shape "
                             f"{expected}, got {self.loc_pixels.shape}")

    @classmethod
    def from_output(cls, method: str, output: MethodOutput, *, query: PreparedImage,
                    reference: PreparedImage,
                    timings: Mapping[str, float] | None = None,
                    loc_pixels: NDArray[np.float32] | None = None,
                    changes: Changes | None = None) -> ChangeResult:
        """The result of ``output`` (working-image pixels): objects sorted by LOC (highest
        first, stable), scaled to query pixels and clipped to the query image; ``loc_pixels``
        the pixel-level map in query pixels, if any."""
        objects = output.objects
        loc = objects.data["loc"]
        order = np.lexsort((np.arange(len(objects)), -loc))
        sx = query.image_size[0] / query.working_size[0]
        sy = query.image_size[1] / query.working_size[1]
        return cls(method=method, loc=output.loc,
                   objects=objects[order].scaled(sx, sy).clip(*query.image_size),
                   image_size=query.image_size, working_size=query.working_size,
                   reference_size=reference.image_size, info=dict(output.info),
                   timings=dict(timings or {}), loc_pixels=loc_pixels, changes=changes)

    @property
    def object_loc(self) -> NDArray[np.float32]:
        """(N,) float32 LOC of each object (``objects.data["loc"]``)."""
        loc: NDArray[np.float32] = self.objects.data["loc"]
        return loc

    @property
    def grid(self) -> Grid:
        """The LOC grid's cells over the query image as given (query pixels)."""
        return Grid((float(self.image_size[0]), float(self.image_size[1])), self.loc.shape)

    @property
    def cell_size(self) -> tuple[float, float]:
        """(width, height) of one cell in query pixels (32 working pixels)."""
        return (self.image_size[0] / self.loc.shape[1], self.image_size[1] / self.loc.shape[0])

    def ranked_cells(self) -> NDArray[np.intp]:
        """(h * w, 2) (row, column) of every cell, highest LOC first (ties: row-major order)."""
        flat = self.loc.ravel()
        order = np.lexsort((np.arange(flat.size), -flat))
        return np.stack(np.unravel_index(order, self.loc.shape), axis=1).astype(np.intp)

    def mask(self, *, top: float | None = None, threshold: float | None = None
             ) -> NDArray[np.bool_]:
        """(h, w) bool change mask: ``threshold`` keeps cells with LOC >= t; ``top`` keeps the
        ``ceil(top * h * w)`` highest cells, cells tied with the last one included, and never a
        cell with LOC 0 (no evidence). Default: ``top=0.1``, the paper's top 10 %."""
        if top is not None and threshold is not None:
            raise ValueError(f"mask: expected top or threshold, got both ({top}, {threshold})")
        if threshold is not None:
            return np.asarray(self.loc >= threshold)
        fraction = 0.1 if top is None else top
        if not 0 < fraction <= 1:
            raise ValueError(f"top: expected a fraction in (0, 1], got {fraction}")
        k = int(np.ceil(fraction * self.loc.size))
        kth = np.sort(self.loc.ravel())[::-1][k - 1]
        return np.asarray((self.loc >= kth) & (self.loc > 0))

    def pixel_mask(self, *, top: float = 0.1) -> NDArray[np.bool_] | None:
        """(H, W) bool change mask in query pixels from :attr:`loc_pixels` at the threshold of
        :meth:`mask` (the ``top`` cells' lowest LOC; never a pixel of LOC 0); None without a
        pixel-level map."""
        if self.loc_pixels is None:
            return None
        cells = self.mask(top=top)
        if not cells.any():
            return np.zeros(self.loc_pixels.shape, dtype=bool)
        threshold = float(self.loc[cells].min())
        return np.asarray((self.loc_pixels >= threshold) & (self.loc_pixels > 0))

    def top_objects(self, count: int = 5, *, iou_threshold: float = 0.3) -> Boxes:
        """The ``count`` change objects: ranked by the mean LOC-grid value of the cells each
        object intersects (the fused evidence), then by its own LOC; overlapping ones (IoU above
        ``iou_threshold``) give way to better ones. Their LOC is ``data["loc"]``.

        Grid cells are candidates only when the method has no other objects (point-wise): where
        proposals exist (e.g. ``aligned``, whose local cells feed its grid), the objects shown
        are proposals, which outline whole objects."""
        objects = self.objects
        proposals = objects.sources != source_code("grid")
        if proposals.any():
            objects = objects[proposals]
        if len(objects) == 0:
            return objects
        i0, i1, j0, j1 = self.grid.cell_ranges(objects.xyxy)
        cells = np.stack([j0, i0, j1, i1], axis=1).astype(np.float64)
        sums, areas = FeatureMap(self.loc[None].astype(np.float32), 1.0).integral().box_sums(
            cells)
        evidence = np.divide(sums[:, 0], areas, out=np.zeros(len(areas)), where=areas > 0)
        order = np.lexsort((np.arange(evidence.size), -objects.data["loc"], -evidence))
        kept = order[nms(objects.xyxy[order], -np.arange(order.size, dtype=np.float64),
                         iou_threshold=iou_threshold)][:count]
        return objects[kept]

    def to_json(self, *, max_objects: int = 200) -> dict[str, Any]:
        """JSON-ready summary: sizes, ranked cells with query-pixel boxes, the ``max_objects``
        objects of highest LOC, the change objects and verdict (``changes``; null without)."""
        ranked = self.ranked_cells()
        flat = ranked[:, 0] * self.loc.shape[1] + ranked[:, 1]
        boxes = np.round(self.grid.cell_boxes()[flat], 2).tolist()
        locs = self.loc.ravel()[flat].astype(np.float64).tolist()
        cells = [{"row": i, "col": j, "loc": loc, "box": box}
                 for (i, j), loc, box in zip(ranked.tolist(), locs, boxes, strict=True)]
        objects = objects_json(self.objects[:max_objects])
        return {
            "method": self.method,
            "grid_shape": list(self.loc.shape),
            "cell_size": [round(v, 4) for v in self.cell_size],
            "image_size": list(self.image_size),
            "working_size": list(self.working_size),
            "reference_size": list(self.reference_size),
            "ranked_cells": cells,
            "objects": objects,
            "objects_total": len(self.objects),
            "info": dict(self.info),
            "timings_s": {k: round(float(v), 6) for k, v in self.timings.items()},
            "changes": None if self.changes is None else self.changes.to_json(),
        }


def objects_json(objects: Boxes) -> list[dict[str, Any]]:
    """JSON-ready records of objects with a ``data["loc"]`` column: query-pixel box (rounded
    to 0.01 px), source, label, score, LOC."""
    rows = zip(np.round(objects.xyxy.astype(np.float64), 2).tolist(), objects.source_names,
               objects.label_names(), objects.scores.astype(np.float64).tolist(),
               objects.data["loc"].astype(np.float64).tolist(), strict=True)
    return [{"box": box, "source": source, "label": label, "score": score, "loc": loc}
            for box, source, label, score, loc in rows]
