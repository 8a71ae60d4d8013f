"""The object stage: a method's output made into change objects and the pair's verdict.

It reads what the method returned (its LOC grid and objects) and, where the method declares
them, both images' detector boxes (the ``yolo`` component's, down to its candidate score: the
query's below the method's threshold are :func:`faint_detections`) and LCF maps from the
component cache (:func:`collect_evidence`); nothing is computed that the method did not
already need, except the detector's boxes of an image the working size enlarged, at the image's
own size (:func:`native_detections`), and of enlarged tiles of one it did not
(:func:`sliced_detections`), and the pixel difference of the two working images
(:func:`pair_difference`). Candidates and their features come from
:mod:`objchange.core.change_objects`, the shipped logistic calibration
(:mod:`objchange.calibration`) scores them, an overlapping one's score gives way to a better
one's (soft NMS) and the best :data:`MAX_OBJECTS` stay (:func:`select`, :func:`changes_of`).
The top :data:`LABEL_COUNT` confident objects without a label are labelled from crops
(:func:`label_by_crops`), without changing boxes or scores.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.calibration import NO_OBJECT_LOGIT, Calibration, calibration_for, sigmoid
from objchange.changes import ChangeKind, ChangeObject, Changes
from objchange.core.align import size_scaling, transform_boxes
from objchange.core.boxes import Boxes, concatenate, iou_matrix, soft_nms, source_code
from objchange.core.change_objects import (
    ORIGINS,
    Candidates,
    best_iou,
    candidate_features,
    region_boxes,
)
from objchange.core.difference import (
    DifferenceRegions,
    box_contrast,
    difference_map,
    difference_regions,
    warp_onto,
)
from objchange.core.grid import Grid
from objchange.core.integral import FeatureMap
from objchange.core.local_loc import aligned_box_distance
from objchange.core.prepare import PreparedImage
from objchange.core.resize import resize_rgb
from objchange.core.slices import busiest_windows, tile_windows
from objchange.methods.registry import MethodInputs, MethodOutput

#: Soft NMS of the candidates (:func:`~objchange.core.boxes.soft_nms`): the Gaussian's sigma.
SOFT_NMS_SIGMA = 0.15
SAME_PLACE_IOU = 0.5
MAX_OBJECTS = 20
LABEL_COUNT = 3
CROP_MARGIN = 0.1
#: A callable giving the detector's boxes (with class names) of an (H, W, 3) uint8 image.
Detector = Callable[[NDArray[np.uint8]], Boxes]
#: Sliced detection (:func:`sliced_detections`): tiles (rows, columns), their overlap, their
#: scale.
SLICE_TILES = (2, 2)
SLICE_OVERLAP = 0.2
SLICE_SCALE = 2.0
#: The query's tiles (rows, columns; narrower than the reference's), their overlap, and how
#: many of them are detected: those holding its highest LOC (the reference's: every tile).
FOCUS_TILES = (2, 4)
FOCUS_OVERLAP = 0.1
SLICE_BUSIEST = 2
#: The width (px) at most at which the pair's pixel difference is computed.
DIFFERENCE_WIDTH = 512
#: A mapped reference box keeps at least this fraction of its area inside the query.
MIN_INSIDE = 0.5


@dataclass(frozen=True, eq=False)
class Evidence:
    """A pair's candidates, their (N, F) features and the absolute grid's maximum."""

    candidates: Candidates
    features: NDArray[np.float64]
    absolute_max: float


def absolute_grid(output: MethodOutput, grid: Grid) -> NDArray[np.float64]:
    """(h, w) LOC in the method's own units: its grid cells' own LOC where it returns one
    object per cell (e.g. ``aligned``'s local cells, whose fused grid is scaled per image),
    else its LOC grid."""
    cells = output.objects[output.objects.sources == source_code("grid")]
    if len(cells) != grid.shape[0] * grid.shape[1]:
        return np.asarray(output.loc, dtype=np.float64)
    centres = np.stack([(cells.xyxy[:, 0] + cells.xyxy[:, 2]) / 2,
                        (cells.xyxy[:, 1] + cells.xyxy[:, 3]) / 2], axis=1)
    i0, _, j0, _ = grid.cell_ranges(np.concatenate([centres, centres + 1e-3], axis=1))
    out = np.zeros(grid.shape)
    seen = np.zeros(grid.shape, bool)
    i0 = np.minimum(i0, grid.shape[0] - 1)
    j0 = np.minimum(j0, grid.shape[1] - 1)
    out[i0, j0] = cells.data["loc"]
    seen[i0, j0] = True
    return out if seen.all() else np.asarray(output.loc, dtype=np.float64)


def _reference_to_query(inputs: MethodInputs, output: MethodOutput) -> list[NDArray[np.float64]]:
    """Maps from reference to query working pixels: the found homography's inverse (from the
    method's info), then the size scaling."""
    q, r = inputs.query_image.working_size, inputs.reference_image.working_size
    maps = []
    alignment = output.info.get("alignment")
    matrix = alignment.get("query_to_reference") if isinstance(alignment, dict) else None
    if matrix is not None:
        maps.append(np.linalg.inv(np.asarray(matrix, dtype=np.float64)))
    maps.append(size_scaling(r, q))
    return maps


def _area(xyxy: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = (np.clip(xyxy[:, 2] - xyxy[:, 0], 0, None)
                                * np.clip(xyxy[:, 3] - xyxy[:, 1], 0, None))
    return out


def _detections(boxes: Boxes) -> tuple[NDArray[np.float64], list[str | None]]:
    return boxes.xyxy.astype(np.float64), boxes.label_names()


def native_detections(detector: Detector, image: PreparedImage) -> Boxes:
    """The detector's boxes of ``image`` as decoded, in its working pixels, where the decoded
    image is narrower than the working image (which enlarged it: an object that fills a small
    frame outgrows the detector's largest anchors there); none otherwise."""
    if image.size[0] >= image.working_size[0]:  # not enlarged: nothing decoded
        return Boxes.empty()
    rgb = image.rgb
    found = detector(rgb)
    found = found.scaled(image.working_size[0] / rgb.shape[1],
                         image.working_size[1] / rgb.shape[0])
    return found[found.areas > 0]


def sliced_detections(detector: Detector, image: PreparedImage,
                      focus: tuple[Grid, NDArray[np.float32]] | None = None) -> Boxes:
    """The detector's boxes of the :data:`SLICE_TILES` tiles of the working image (neighbours
    sharing :data:`SLICE_OVERLAP` of a side), each enlarged :data:`SLICE_SCALE` times, in
    working pixels, where the working image is no enlargement (the decoded image is at least as
    wide: its small objects are small for the detector too); none otherwise. Given a ``focus``
    (a grid over the working image and its (h, w) LOC), of the :data:`FOCUS_TILES` tiles
    (sharing :data:`FOCUS_OVERLAP`) only the :data:`SLICE_BUSIEST` that hold its highest cells
    well inside (:func:`~objchange.core.slices.busiest_windows`)."""
    if image.size[0] < image.working_size[0]:
        return Boxes.empty()
    working = image.working
    if focus is None:
        windows = tile_windows(working.shape[1], working.shape[0], SLICE_TILES, SLICE_OVERLAP)
    else:
        windows = tile_windows(working.shape[1], working.shape[0], FOCUS_TILES, FOCUS_OVERLAP)
        windows = windows[np.sort(busiest_windows(windows, *focus, SLICE_BUSIEST,
                                                  FOCUS_OVERLAP))]
    parts = []
    for x0, y0, x1, y1 in windows.tolist():
        tile = resize_rgb(working[y0:y1, x0:x1], (round((x1 - x0) * SLICE_SCALE),
                                                  round((y1 - y0) * SLICE_SCALE)))
        found = detector(np.ascontiguousarray(tile)).scaled(1 / SLICE_SCALE, 1 / SLICE_SCALE)
        parts.append(found.shifted(x0, y0))
    found = concatenate(parts)
    return found[found.areas > 0]


def faint_detections(inputs: MethodInputs) -> Boxes:
    """The query's ``yolo`` boxes below the component's confidence (the method's proposals are
    the others), where the method declares ``yolo``; none otherwise."""
    if "yolo" not in inputs.method.components:
        return Boxes.empty()
    boxes: Boxes = inputs.query("yolo")
    return boxes[boxes.scores < inputs.config.yolo.confidence]


def _own_query_boxes(inputs: MethodInputs, output: MethodOutput, detector: Detector | None
                     ) -> tuple[Boxes, NDArray[np.float64]]:
    """The query's detector boxes the method did not compare (:func:`faint_detections`, and
    with a ``detector`` its :func:`native_detections` and :func:`sliced_detections`) and their
    :func:`_local_loc`."""
    found = faint_detections(inputs)
    if detector is not None:
        q_image = inputs.query_image
        found = concatenate([found, native_detections(detector, q_image),
                             sliced_detections(detector, q_image, (inputs.grid, output.loc))])
    return found, _local_loc(inputs, output, found.xyxy.astype(np.float64))


def _local_loc(inputs: MethodInputs, output: MethodOutput, boxes: NDArray[np.float64]
               ) -> NDArray[np.float64]:
    """(N,) local LOC of the (N, 4) query boxes against the reference: the windowed box
    distance at their aligned places (:func:`aligned_box_distance`); 0 without LCF maps."""
    if len(boxes) == 0 or "lcf" not in inputs.method.components:
        return np.zeros(len(boxes))
    q_map: FeatureMap = inputs.query("lcf")
    r_map: FeatureMap = inputs.reference("lcf")
    to_reference = [np.linalg.inv(m) for m in reversed(_reference_to_query(inputs, output))]
    loc = aligned_box_distance(q_map.integral().box_means(boxes), r_map.integral(), boxes,
                               to_reference, np.zeros((0, q_map.integral().table.shape[2]),
                                                      np.float32), radius=1)
    return loc.astype(np.float64)


def _reference_candidates(inputs: MethodInputs, output: MethodOutput, detector: Detector | None,
                          q_boxes: NDArray[np.float64]) -> dict[str, Any]:
    """The reference's detector boxes (with their :func:`native_detections` given a
    ``detector``) kept inside the query (at least :data:`MIN_INSIDE` of their mapped area),
    with their places in the query, labels, scores and own LOC (the reference box compared
    with the query at its place)."""
    declared = inputs.method.components
    r_det = inputs.reference("yolo") if "yolo" in declared else Boxes.empty()
    if detector is not None and "yolo" in declared:
        r_image = inputs.reference_image
        r_native = inputs.remember("reference", ("yolo",), "native_detections",
                                   lambda: concatenate([native_detections(detector, r_image),
                                                        sliced_detections(detector, r_image)]))
        r_det = concatenate([r_det, r_native])
    maps = _reference_to_query(inputs, output)
    own = r_det.xyxy.astype(np.float64)
    mapped = transform_boxes(maps[0], own) if len(own) else np.zeros((0, 4))
    width, height = inputs.grid.image_size
    clipped = np.clip(mapped, 0, [width, height, width, height])
    inside = _area(clipped) >= MIN_INSIDE * np.maximum(_area(mapped), 1e-9)
    own, clipped = own[inside], clipped[inside]
    scores = r_det.scores[inside].astype(np.float64)
    labels = [lab for lab, k in zip(r_det.label_names(), inside, strict=True) if k]
    loc = np.zeros(len(own))
    if len(own) and "lcf" in declared:
        r_map: FeatureMap = inputs.reference("lcf")
        q_map: FeatureMap = inputs.query("lcf")
        features = r_map.integral().box_means(own)
        fallback = (q_map.integral().box_means(q_boxes) if len(q_boxes)
                    else np.zeros((0, features.shape[1]), np.float32))
        loc = aligned_box_distance(features, q_map.integral(), own, maps, fallback,
                                   radius=1).astype(np.float64)
    return {"own": own, "place": clipped, "labels": labels, "scores": scores, "loc": loc}


@dataclass(frozen=True, eq=False)
class PairDifference:
    """The pair's pixel difference (:func:`~objchange.core.difference.difference_map`).

    Attributes:
        map: (h, w) float32 the difference over the query's working image shrunk to at most
            :data:`DIFFERENCE_WIDTH` wide.
        scale: (4,) float64 map pixels per query working pixel (x, y, x, y).
    """

    map: NDArray[np.float32]
    scale: NDArray[np.float64]

    def regions(self) -> DifferenceRegions:
        """The map's connected regions (:func:`~objchange.core.difference.difference_regions`),
        boxes in query working pixels."""
        found = difference_regions(self.map)
        return replace(found, xyxy=found.xyxy / self.scale)

    def inside_and_ring(self, xyxy: NDArray[np.float64]
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(N,) the mean difference inside each of the (N, 4) boxes (query working pixels) and
        (N,) in the ring around it (:func:`~objchange.core.difference.box_contrast`), over
        255."""
        inside, ring = box_contrast(self.map, xyxy.reshape(-1, 4) * self.scale)
        return inside / 255.0, ring / 255.0


def pair_difference(inputs: MethodInputs, output: MethodOutput) -> PairDifference:
    """The pair's pixel difference: the query's working image shrunk to at most
    :data:`DIFFERENCE_WIDTH` wide, the reference's warped onto it by the method's alignment,
    else the size scaling."""
    q, r = inputs.query_image, inputs.reference_image
    factor = min(1.0, DIFFERENCE_WIDTH / q.working_size[0])
    size = (round(q.working_size[0] * factor), round(q.working_size[1] * factor))
    shrink = np.diag([size[0] / q.working_size[0], size[1] / q.working_size[1], 1.0])
    warped, covered = warp_onto(r.working, shrink @ _reference_to_query(inputs, output)[0],
                                size)
    return PairDifference(difference_map(resize_rgb(q.working, size), warped, covered),
                          np.array([shrink[0, 0], shrink[1, 1]] * 2))


def collect_evidence(inputs: MethodInputs, output: MethodOutput,
                     detector: Detector | None = None) -> Evidence:
    """The candidates of a pair (module docstring) and their features; with a ``detector``
    (the method's YOLO network), also both images' :func:`native_detections` (the
    reference's computed once per reference)."""
    grid = inputs.grid
    objects = output.objects
    detected = objects[objects.sources == source_code("supervised")]
    native, native_loc = _own_query_boxes(inputs, output, detector)
    q_boxes, q_labels = _detections(detected)
    native_boxes, native_labels = _detections(native)
    q_boxes = np.concatenate([q_boxes, native_boxes]).reshape(-1, 4)
    q_labels += native_labels
    ref = _reference_candidates(inputs, output, detector, q_boxes)
    grid_regions = region_boxes(grid, output.loc)
    pixels = pair_difference(inputs, output)
    differences = pixels.regions()
    regions = np.concatenate([grid_regions, differences.xyxy]).reshape(-1, 4)
    region_labels: list[str | None] = [None] * len(regions)
    region_iou = np.zeros(len(regions))
    if len(regions) and len(q_boxes):
        iou = iou_matrix(regions, q_boxes)
        best = iou.argmax(axis=1)
        region_iou = iou.max(axis=1)
        region_labels = [q_labels[b] if iou[k, b] >= SAME_PLACE_IOU else None
                         for k, b in enumerate(best)]
    n_d, n_r = len(detected), len(ref["own"])
    xyxy = np.concatenate([q_boxes, regions, ref["place"]]).reshape(-1, 4)
    n_q = len(q_boxes) + len(regions)
    cross = np.concatenate([best_iou(xyxy[:n_q], ref["place"]),
                            best_iou(ref["place"], q_boxes)])
    origin = np.repeat([ORIGINS.index(o)
                        for o in ("detector", "native", "region", "difference", "reference")],
                       [n_d, len(native), len(grid_regions), len(differences), n_r]
                       ).astype(np.intp)
    zeros = np.zeros(len(regions))
    pixel_inside, pixel_ring = pixels.inside_and_ring(xyxy)
    candidates = Candidates(
        xyxy=xyxy, own_xyxy=np.concatenate([q_boxes, regions, ref["own"]]).reshape(-1, 4),
        origin=origin, labels=(*q_labels, *region_labels, *ref["labels"]),
        own_loc=np.concatenate([detected.data["loc"].astype(np.float64), native_loc,
                                np.zeros(len(grid_regions)),
                                _local_loc(inputs, output, differences.xyxy), ref["loc"]]),
        pixel_inside=pixel_inside, pixel_ring=pixel_ring,
        detector_score=np.concatenate([detected.scores.astype(np.float64),
                                       native.scores.astype(np.float64), zeros,
                                       ref["scores"]]),
        cross_iou=cross,
        detector_iou=np.concatenate([np.ones(len(q_boxes)), region_iou, np.ones(n_r)]))
    absolute = absolute_grid(output, grid)
    return Evidence(candidates, candidate_features(candidates, grid, output.loc, absolute,
                                                   spread=differences.spread),
                    float(absolute.max()) if absolute.size else 0.0)


def _scale(box: NDArray[np.float64], working: tuple[int, int], size: tuple[int, int]
           ) -> tuple[float, float, float, float]:
    sx, sy = size[0] / working[0], size[1] / working[1]
    x1, y1, x2, y2 = (float(v) for v in np.clip(box * [sx, sy, sx, sy], 0,
                                                 [size[0], size[1], size[0], size[1]]))
    return x1, y1, x2, y2


def select(evidence: Evidence, logits: NDArray[np.float64]
           ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The kept candidates, best first, and their scores: soft NMS
    (:data:`SOFT_NMS_SIGMA`) over their query places of their calibrated scores
    (``sigmoid(logits)``), at most :data:`MAX_OBJECTS`. A candidate overlapping a better one
    keeps a lower score: it is less likely another changed object."""
    return soft_nms(evidence.candidates.xyxy, sigmoid(logits), sigma=SOFT_NMS_SIGMA,
                    max_kept=MAX_OBJECTS)


def changes_of(evidence: Evidence, calibration: Calibration, *,
               query_sizes: tuple[tuple[int, int], tuple[int, int]],
               reference_sizes: tuple[tuple[int, int], tuple[int, int]]) -> Changes:
    """The pair's :class:`Changes` from its evidence: boxes in the original pixels of their
    image (``*_sizes``: (working size, original size), each (width, height)).

    Kinds: a reference detector box *disappeared* (its box in reference pixels); a query
    candidate is *changed* where a reference detector box lies at its place (IoU at least
    :data:`SAME_PLACE_IOU`), else *appeared*. The pair's score is the calibration's of the best
    logit of the pixel difference's regions and of the other candidates
    (:meth:`~objchange.calibration.Calibration.pair_score`).
    """
    c = evidence.candidates
    logits = calibration.object_logits(evidence.features)
    kept, scores = select(evidence, logits)
    out: list[ChangeObject] = []
    for k, score in zip(kept.tolist(), scores.tolist(), strict=True):
        reference = bool(c.origin[k] == ORIGINS.index("reference"))
        kind: ChangeKind = ("disappeared" if reference else
                            "changed" if c.cross_iou[k] >= SAME_PLACE_IOU else "appeared")
        sizes = reference_sizes if reference else query_sizes
        out.append(ChangeObject(_scale(c.own_xyxy[k], *sizes), kind,
                                "reference" if reference else "query", c.labels[k],
                                score))
    difference = c.origin == ORIGINS.index("difference")
    others, regions = (float(logits[mask].max()) if mask.any() else NO_OBJECT_LOGIT
                       for mask in (~difference, difference))
    return Changes(tuple(out), calibration.pair_score(others, regions, evidence.absolute_max),
                   calibration.threshold)


def crop_label(detector: Detector, image: PreparedImage,
               box: tuple[float, float, float, float], *, min_score: float = 0.0
               ) -> str | None:
    """The class of the best detection scoring at least ``min_score`` that matches ``box`` (the
    image's own pixels) in its crop, or None: the box with a margin of :data:`CROP_MARGIN` of
    its size on each side, cut from the image as decoded and given to ``detector`` at the
    crop's own scale (a small object YOLO misses in the whole working image it may find there);
    a detection matches at IoU at least :data:`SAME_PLACE_IOU`."""
    rgb = image.rgb
    sx, sy = rgb.shape[1] / image.image_size[0], rgb.shape[0] / image.image_size[1]
    x1, y1, x2, y2 = box
    mx, my = CROP_MARGIN * (x2 - x1), CROP_MARGIN * (y2 - y1)
    c0 = max(0, int((x1 - mx) * sx))
    r0 = max(0, int((y1 - my) * sy))
    c1 = min(rgb.shape[1], int(np.ceil((x2 + mx) * sx)))
    r1 = min(rgb.shape[0], int(np.ceil((y2 + my) * sy)))
    if c1 - c0 < 32 or r1 - r0 < 32:
        return None
    found = detector(np.ascontiguousarray(rgb[r0:r1, c0:c1]))
    found = found[found.scores >= min_score]
    if len(found) == 0:
        return None
    target = np.array([[x1 * sx - c0, y1 * sy - r0, x2 * sx - c0, y2 * sy - r0]])
    iou = iou_matrix(found.xyxy.astype(np.float64), target)[:, 0]
    match = np.flatnonzero(iou >= SAME_PLACE_IOU)
    if match.size == 0:
        return None
    return found.label_names()[int(match[np.argmax(found.scores[match])])]


def label_by_crops(changes: Changes, detector: Detector, *, query: PreparedImage,
                   reference: PreparedImage, min_score: float = 0.0) -> Changes:
    """``changes`` with the best unlabelled confident objects labelled by :func:`crop_label`
    (detections scoring at least ``min_score``)."""
    objects = list(changes.objects)
    todo = [k for k, o in enumerate(objects)
            if o.label is None and o.score >= changes.threshold][:LABEL_COUNT]
    for k in todo:
        o = objects[k]
        label = crop_label(detector, query if o.image == "query" else reference, o.box,
                           min_score=min_score)
        if label is not None:
            objects[k] = replace(o, label=label)
    return replace(changes, objects=tuple(objects))


def detect_changes(inputs: MethodInputs, output: MethodOutput,
                   calibration: Calibration | None = None, *,
                   detector: Detector | None = None) -> Changes:
    """The change objects and verdict of a method's output (the method's shipped calibration
    unless ``calibration`` is given); with a ``detector`` (the ``yolo`` component's network, at
    its candidate score), also the candidates of its boxes at the images' own sizes, and the
    best unlabelled objects are labelled by crops (:func:`label_by_crops`, detections at the
    component's confidence)."""
    cal = calibration_for(inputs.method.name) if calibration is None else calibration
    q, r = inputs.query_image, inputs.reference_image
    changes = changes_of(collect_evidence(inputs, output, detector), cal,
                         query_sizes=(q.working_size, q.image_size),
                         reference_sizes=(r.working_size, r.image_size))
    return changes if detector is None else label_by_crops(
        changes, detector, query=q, reference=r, min_score=inputs.config.yolo.confidence)


def evidence_json(evidence: Evidence) -> dict[str, Any]:
    """JSON-ready candidates and features (for fitting the calibration)."""
    c = evidence.candidates
    return {"xyxy": c.xyxy.tolist(), "own_xyxy": c.own_xyxy.tolist(),
            "origin": c.origin.tolist(), "labels": list(c.labels),
            "features": evidence.features.tolist(), "absolute_max": evidence.absolute_max}
