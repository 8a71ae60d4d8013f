"""Per-stage wall times of detections: the stage names, adding them up, the one-line summary.

Stages of one query (seconds): ``prepare`` (decode, resize, content hash), ``lcf``, ``yolo``,
``bing``, ``keypoints`` (each component computed, or read from the store: its read time; the
pictures' ``thumbnail`` counts as ``write``),
``loc`` (the method's own work: integral images, nearest neighbours, the LOC grid),
``write`` (rendering and writing the outputs), ``reference`` (the reference image's prepare and
components, when this detection needed them) and ``total`` (their sum).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

STAGES = ("prepare", "lcf", "yolo", "bing", "keypoints", "loc", "write", "reference")
#: The stage of each component that has one of its own; every other (a keypoint kind) counts as
#: "keypoints". The pictures' thumbnail is part of writing them.
COMPONENT_STAGES = {"lcf": "lcf", "yolo": "yolo", "bing": "bing", "thumbnail": "write"}


def stage_of(component: str) -> str:
    """The stage a component's time counts under (every keypoint kind is "keypoints", the
    pictures' thumbnail "write")."""
    return COMPONENT_STAGES.get(component, "keypoints")


def with_total(stages: Mapping[str, float]) -> dict[str, float]:
    """Every stage of :data:`STAGES` (0 where absent) and ``total``, their sum."""
    unknown = set(stages) - set(STAGES)
    if unknown:
        raise ValueError(f"stages: expected names among {list(STAGES)}, got {sorted(unknown)}")
    out = {s: float(stages.get(s, 0.0)) for s in STAGES}
    out["total"] = sum(out.values())
    return out


def add_up(timings: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Stage-by-stage sums of many timings (``total`` included)."""
    out: dict[str, float] = {}
    for t in timings:
        for name, seconds in t.items():
            out[name] = out.get(name, 0.0) + float(seconds)
    return out


def speed_line(timings: Mapping[str, float], *, count: int = 1, unit: str = "query") -> str:
    """``Speed: 12.3 ms prepare, 450.1 ms lcf, ... per query (total 0.64 s)``: the non-zero
    stages of ``timings`` divided by ``count``, like ultralytics' summary line."""
    n = max(1, count)
    parts = [f"{1000 * timings[s] / n:.1f} ms {s}" for s in STAGES if timings.get(s, 0.0) > 0]
    total = timings.get("total", sum(timings.get(s, 0.0) for s in STAGES)) / n
    return f"Speed: {', '.join(parts) or 'nothing timed'} per {unit} (total {total:.3f} s)"
