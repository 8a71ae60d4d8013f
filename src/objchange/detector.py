"""Change detection between a reference and a query image: the paper's methods.

Methods (``ChangeDetector(method=...)``):

- ``hybrid`` (H): YOLO and BING proposals; each query object's LOC is its nearest-neighbour LCF
  distance among the reference objects (by default of the same source: ``compare_with``); grid
  weights supervised 1, unsupervised 1/20.
- ``supervised`` (S) / ``unsupervised`` (US): one proposal source alone.
- ``pointwise``: every LCF cell is a box, compared with every reference cell.
- ``sift`` / ``opponentsift`` / ``huesift``: dense keypoints
  (:mod:`objchange.components.keypoints`), LOC = NN descriptor distance, a cell's LOC the mean over
  its keypoints.

BING selection (the paper's III-B,
:func:`objchange.components.bing.selection.select_proposals`): the ``bing_top`` best proposals,
those whose area (in working-image pixels) lies in
``[min_area, max_area]``, then NMS at ``nms_iou``. On the query the NMS ranks by LOC ("a proposal
is eliminated when its IoU with any other proposal having a higher LOC is larger than 0.5"); the
reference has no LOC, so its NMS ranks by objectness.

Empty cases: a query without proposals gives an all-zero LOC grid; a reference without proposals
of the compared kind gives every query object the maximum LOC 2 (see
:data:`objchange.core.loc.MAX_DISTANCE`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from objchange.analysis import AnalysisConfig, Analyzer, Component, PreparedImage, prepare_image
from objchange.components.bing.selection import (
    PAPER_IOU,
    PAPER_MAX_AREA,
    PAPER_MIN_AREA,
    select_indices,
    select_proposals,
)
from objchange.components.keypoints import cell_loc_grid, keypoint_loc
from objchange.core.boxes import Boxes, concatenate
from objchange.core.grid import CELL_SIZE, Grid, grid_shape_for
from objchange.core.image import ImageInput
from objchange.core.loc import SourceWeights, loc_grid, nearest_neighbour_distance
from objchange.io.store import ReferenceStore
from objchange.result import ChangeResult

Method = Literal["hybrid", "supervised", "unsupervised", "pointwise", "sift", "opponentsift",
                 "huesift"]
METHODS: tuple[Method, ...] = get_args(Method)
CompareWith = Literal["same-source", "all"]
COMPARE_WITH: tuple[CompareWith, ...] = get_args(CompareWith)

#: The components each method needs from both images.
METHOD_COMPONENTS: Mapping[Method, tuple[Component, ...]] = {
    "hybrid": ("lcf", "yolo", "bing"),
    "supervised": ("lcf", "yolo"),
    "unsupervised": ("lcf", "bing"),
    "pointwise": ("lcf",),
    "sift": ("sift",),
    "opponentsift": ("opponentsift",),
    "huesift": ("huesift",),
}


@dataclass(frozen=True)
class DetectorOptions:
    """Options of the LOC stage (the paper's choices are the defaults)."""

    weights: SourceWeights = field(default_factory=SourceWeights)
    compare_with: CompareWith = "same-source"
    min_area: float = PAPER_MIN_AREA
    max_area: float = PAPER_MAX_AREA
    nms_iou: float = PAPER_IOU

    def __post_init__(self) -> None:
        if self.compare_with not in COMPARE_WITH:
            raise ValueError(
                f"compare_with: expected one of {list(COMPARE_WITH)}, got {self.compare_with!r}"
            )
        if not 0 <= self.min_area <= self.max_area:
            raise ValueError(
                f"min_area, max_area: expected 0 <= min_area <= max_area, got "
                f"{self.min_area} and {self.max_area}"
            )
        if not 0 <= self.nms_iou <= 1:
            raise ValueError(f"nms_iou: expected a value in [0, 1], got {self.nms_iou}")


class ChangeDetector:
    """Detects object-level changes of a query image against a reference image.

    Args:
        method: one of :data:`METHODS`.
        store: an optional reference store; components found there are not recomputed, and
            computed ones are added.
        analyzer: share one :class:`Analyzer` (models, caches) between detectors.
        **options: :class:`AnalysisConfig` fields (models) and :class:`DetectorOptions` fields
            (LOC stage); ``weights`` may be a mapping of source to weight.
    """

    def __init__(self, method: Method = "hybrid", *, store: ReferenceStore | None = None,
                 analyzer: Analyzer | None = None, **options: Any) -> None:
        if method not in METHODS:
            raise ValueError(f"method: expected one of {list(METHODS)}, got {method!r}")
        self.method: Method = method
        config_fields = set(AnalysisConfig.__dataclass_fields__)
        detector_fields = set(DetectorOptions.__dataclass_fields__)
        unknown = set(options) - config_fields - detector_fields
        if unknown:
            raise TypeError(
                f"options: unexpected {sorted(unknown)}; expected among "
                f"{sorted(config_fields | detector_fields)}"
            )
        det = {k: v for k, v in options.items() if k in detector_fields}
        if isinstance(det.get("weights"), Mapping):
            det["weights"] = SourceWeights(det["weights"])
        self.options = DetectorOptions(**det)
        cfg = {k: v for k, v in options.items() if k in config_fields}
        if analyzer is None:
            analyzer = Analyzer(AnalysisConfig(**cfg), store)
        elif cfg:
            raise TypeError(f"options: {sorted(cfg)} belong to the analyzer; pass them to it")
        elif store is not None:
            analyzer.store = store
        self.analyzer = analyzer

    def prepare(self, image: ImageInput, *, name: str = "image") -> PreparedImage:
        return prepare_image(image, long_side=self.analyzer.config.long_side, name=name)

    def detect(self, reference: ImageInput | PreparedImage,
               query: ImageInput | PreparedImage) -> ChangeResult:
        """The change result of ``query`` against ``reference`` (paths or RGB uint8 arrays, of
        any sizes: each goes to its working size)."""
        ref = reference if isinstance(reference, PreparedImage) else self.prepare(
            reference, name="reference")
        qry = query if isinstance(query, PreparedImage) else self.prepare(query, name="query")
        w, h = qry.working_size
        grid = Grid((float(w), float(h)), grid_shape_for(w, h, cell_size=CELL_SIZE))
        if self.method in ("sift", "opponentsift", "huesift"):
            loc, objects, object_loc = self._keypoint_method(ref, qry, grid)
        else:
            loc, objects, object_loc = self._object_method(ref, qry, grid)
        order = np.lexsort((np.arange(len(objects)), -object_loc))
        return ChangeResult(
            method=self.method, loc=loc, objects=objects[order], object_loc=object_loc[order],
            image_size=qry.image_size, working_size=qry.working_size,
            reference_size=ref.image_size,
        )

    def _keypoint_method(self, ref: PreparedImage, qry: PreparedImage, grid: Grid
                         ) -> tuple[NDArray[np.float32], Boxes, NDArray[np.float32]]:
        kind = self.method
        q = self.analyzer.keypoints(qry, kind)  # type: ignore[arg-type]
        r = self.analyzer.keypoints(ref, kind)  # type: ignore[arg-type]
        values = keypoint_loc(q, r)
        return cell_loc_grid(q.points, values, grid), q.boxes(), values

    def _object_method(self, ref: PreparedImage, qry: PreparedImage, grid: Grid
                       ) -> tuple[NDArray[np.float32], Boxes, NDArray[np.float32]]:
        a, opts = self.analyzer, self.options
        q_map, r_map = a.lcf(qry), a.lcf(ref)
        q_int, r_int = q_map.integral(), r_map.integral()
        # (query boxes, reference features, whether the boxes are BING's) per compared source.
        parts: list[tuple[Boxes, NDArray[np.float32], bool]] = []
        if self.method == "pointwise":
            cells = Boxes.create(Grid(grid.image_size, q_map.grid_shape).cell_boxes(),
                                 source="grid")
            parts.append((cells, r_map.cell_vectors(), False))
        if self.method in ("hybrid", "supervised"):
            parts.append((a.yolo(qry), _features(r_int, a.yolo(ref)), False))
        if self.method in ("hybrid", "unsupervised"):
            q_bing = a.bing(qry).filter_area(min_area=opts.min_area, max_area=opts.max_area)
            # Query boxes are compared first; the NMS below then ranks them by their LOC.
            r_bing = select_proposals(a.bing(ref), min_area=opts.min_area,
                                      max_area=opts.max_area, iou_threshold=opts.nms_iou)
            parts.append((q_bing, _features(r_int, r_bing), True))
        if opts.compare_with == "all":
            pooled = np.concatenate([p[1] for p in parts])
            parts = [(boxes, pooled, is_bing) for boxes, _, is_bing in parts]
        kept_boxes, kept_loc = [], []
        for boxes, reference_features, is_bing in parts:
            dist, _ = nearest_neighbour_distance(_features(q_int, boxes), reference_features)
            if is_bing:  # the paper's NMS, in the order of LOC (highest first)
                by_loc = np.lexsort((np.arange(dist.size), -dist))
                boxes, dist = boxes[by_loc], dist[by_loc]
                keep = select_indices(boxes, min_area=opts.min_area, max_area=opts.max_area,
                                      iou_threshold=opts.nms_iou)
                boxes, dist = boxes[keep], dist[keep]
            kept_boxes.append(boxes)
            kept_loc.append(dist)
        objects = concatenate(kept_boxes)
        object_loc = np.concatenate(kept_loc).astype(np.float32)
        loc = loc_grid(objects.xyxy, object_loc, opts.weights.of(objects), grid)
        return loc, objects, object_loc

    def with_method(self, method: Method) -> ChangeDetector:
        """A detector for another method sharing this one's models, caches and options."""
        other = ChangeDetector(method, analyzer=self.analyzer)
        other.options = replace(self.options)
        return other


def _features(integral: Any, boxes: Boxes) -> NDArray[np.float32]:
    """(N, C) mean LCF of boxes (clipped to the map); boxes without area inside it get none."""
    if len(boxes) == 0:
        return np.zeros((0, integral.table.shape[2]), np.float32)
    result: NDArray[np.float32] = integral.box_means(boxes.xyxy)
    return result
