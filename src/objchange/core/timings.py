"""Per-stage wall times of detections: the stage names, the timing log of one call, adding them
up, the one-line summary.

Stages of one query (seconds): ``prepare`` (decode, resize, content hash), the stage each
component declares (``Component.stage``: ``lcf``, ``yolo``, ``bing``, ``keypoints`` for every
keypoint kind; the pictures' ``thumbnail`` counts as ``write``), ``loc`` (the method's own work:
integral images, nearest neighbours, the LOC grid), ``write`` (rendering and writing the
outputs), ``reference`` (the reference image's prepare and components, when this detection
needed them) and ``total`` (their sum). A component may declare a stage of its own: it is
reported after the stages of :data:`STAGES`.

Example::

    logs = TimingLogs()
    with logs.scope() as log:
        logs.record(image_key, "lcf", 0.4)      # e.g. by a component cache
    log.stages(query=image_key)                 # {"lcf": 0.4}
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass

#: Every detection's stages, in the order timings list them (absent ones are 0).
STAGES = ("prepare", "lcf", "yolo", "bing", "keypoints", "loc", "write", "reference")
#: The stage of the time spent on images other than the query.
REFERENCE = "reference"


@dataclass(frozen=True)
class Spent:
    """Seconds spent on one image's value of a component (computed, or read from a store)."""

    image: str
    stage: str
    seconds: float


class TimingLog:
    """What one call spent, entry by entry, in order (see :class:`TimingLogs`)."""

    def __init__(self) -> None:
        self._entries: list[Spent] = []

    def add(self, entry: Spent) -> None:
        self._entries.append(entry)

    @property
    def entries(self) -> tuple[Spent, ...]:
        return tuple(self._entries)

    def seconds(self) -> float:
        """The seconds of every entry, summed."""
        return sum(e.seconds for e in self._entries)

    def stages(self, *, query: str | None = None, start: Mapping[str, float] | None = None
               ) -> dict[str, float]:
        """Seconds per stage: ``start``'s, plus each entry under its stage when its image is
        ``query`` (or ``query`` is None) and under :data:`REFERENCE` otherwise."""
        out = dict(start or {})
        for e in self._entries:
            stage = e.stage if query is None or e.image == query else REFERENCE
            out[stage] = out.get(stage, 0.0) + e.seconds
        return out


class TimingLogs:
    """The open timing logs of one recorder (e.g. a component cache): :meth:`record` adds an
    entry to every open log, so nested scopes each see what was spent while they were open; with
    no scope open nothing is kept."""

    def __init__(self) -> None:
        self._open: list[TimingLog] = []

    @contextmanager
    def scope(self) -> Iterator[TimingLog]:
        """A new log that records what is spent until the ``with`` block ends."""
        log = TimingLog()
        self._open.append(log)
        try:
            yield log
        finally:
            self._open.remove(log)

    def record(self, image: str, stage: str, seconds: float) -> None:
        """Log ``seconds`` spent on image ``image`` (its content key) in ``stage``.

        Raises:
            ValueError: ``stage`` is not a non-empty identifier (``"lcf"``).
        """
        if not stage.isidentifier():
            raise ValueError(f"stage: expected a non-empty identifier, got {stage!r}")
        entry = Spent(image, stage, seconds)
        for log in self._open:
            log.add(entry)


def stage_names(stages: Iterable[str]) -> list[str]:
    """:data:`STAGES`, then the other names of ``stages`` (sorted), ``total`` left out."""
    return [*STAGES, *sorted(set(stages) - set(STAGES) - {"total"})]


def with_total(stages: Mapping[str, float]) -> dict[str, float]:
    """Every stage of :data:`STAGES` (0 where absent), any other stage of ``stages`` after them
    and ``total``, their sum."""
    out = {s: float(stages.get(s, 0.0)) for s in stage_names(stages)}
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
    names = stage_names(timings)
    parts = [f"{1000 * timings[s] / n:.1f} ms {s}" for s in names if timings.get(s, 0.0) > 0]
    total = timings.get("total", sum(timings.get(s, 0.0) for s in names)) / n
    return f"Speed: {', '.join(parts) or 'nothing timed'} per {unit} (total {total:.3f} s)"
