"""Choosing a query's reference image: by position and heading, then by descriptor similarity.

With a query position, the candidates are the references within ``radius_m`` (and, when both the
query and a reference have a heading, whose heading is within ``heading_tolerance_deg``); the
chosen one is the most similar candidate (ties: the nearest, then the first indexed). No
candidate means no reference: the query is skipped with the reason, never paired with a
far-away image. Without a query position, the most similar reference of the whole map is chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from objchange.core.errors import InputError
from objchange.drive.positions import (
    COLUMNS,
    CoordinateKind,
    Position,
    distances_m,
    heading_difference,
)
from objchange.drive.refmap import References

#: Default search radius, metres (GPS-grade positions of both drives).
DEFAULT_RADIUS_M = 20.0
#: Default heading tolerance, degrees.
DEFAULT_HEADING_TOLERANCE_DEG = 45.0


@dataclass(frozen=True)
class MatchOptions:
    """How references are chosen (see the module docstring)."""

    radius_m: float = DEFAULT_RADIUS_M
    heading_tolerance_deg: float = DEFAULT_HEADING_TOLERANCE_DEG

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise InputError("radius_m", f"expected a positive number of metres, got "
                             f"{self.radius_m}")
        if not 0 <= self.heading_tolerance_deg <= 180:
            raise InputError("heading_tolerance_deg", f"expected degrees in [0, 180], got "
                             f"{self.heading_tolerance_deg}")


@dataclass(frozen=True)
class Match:
    """The reference chosen for one query, or why there is none.

    Attributes:
        index: the reference's row in :class:`References`; None when skipped.
        reference: its path as given to ``index``; None when skipped.
        distance_m: metres between the query and the reference (None without positions).
        similarity: cosine similarity of their descriptors (None when skipped).
        candidates: how many references were considered.
        skipped: why no reference was chosen, or None.
    """

    index: int | None
    reference: str | None
    distance_m: float | None
    similarity: float | None
    candidates: int
    skipped: str | None = None


def check_positions(kind: CoordinateKind | None, position: Position | None, *,
                    store: str = "the store") -> None:
    """InputError naming ``position`` unless a query at ``position`` can be matched by position
    against references whose positions are of ``kind`` (None: they have none); a query without
    one always can."""
    if position is None:
        return
    if kind is None:
        raise InputError("position", f"expected a store with reference positions, but {store} "
                         "holds none (index the references with their positions, or give no "
                         "query position to match by descriptor only)")
    if kind != position.kind:
        raise InputError("position", f"expected {','.join(COLUMNS[kind])} positions like those "
                         f"in {store}, got {','.join(COLUMNS[position.kind])}")


def _metres(distance: float) -> str:
    """A distance for a message: to 0.1 m under 100 km, else to three significant digits (no
    300-digit numbers from huge coordinates)."""
    return f"{distance:.1f}" if distance < 1e5 else f"{distance:.3g}"


def _skip(reason: str, candidates: int = 0) -> Match:
    return Match(None, None, None, None, candidates, reason)


@dataclass(frozen=True, eq=False)
class Candidates:
    """The references a query may be matched with: (K,) ``indices`` into :class:`References`
    and their (K,) ``distances_m`` (None without a query position)."""

    indices: NDArray[np.intp]
    distances_m: NDArray[np.float64] | None


def find_candidates(references: References, position: Position | None = None,
                    options: MatchOptions | None = None) -> Candidates | Match:
    """The candidates for a query at ``position`` (every reference without one), or the
    skipped :class:`Match` saying why there is none. Needs no descriptor."""
    opts = MatchOptions() if options is None else options
    if len(references) == 0:
        return _skip("the reference map is empty")
    if position is None:
        return Candidates(np.arange(len(references), dtype=np.intp), None)
    check_positions(references.kind, position)
    has = references.has_position
    dist = np.full(len(references), np.inf)
    dist[has] = distances_m(position, references.coords[has])
    within = dist <= opts.radius_m
    if not within.any():
        return _skip(f"no reference within {opts.radius_m:g} m (the nearest is "
                     f"{_metres(float(dist.min()))} m away)")
    keep = within
    if position.heading is not None:
        known = np.isfinite(references.headings)
        close = np.ones(len(references), dtype=bool)
        close[known] = heading_difference(references.headings[known],
                                          position.heading) <= opts.heading_tolerance_deg
        keep = within & close
        if not keep.any():
            return _skip(f"no reference within {opts.radius_m:g} m has a heading within "
                         f"{opts.heading_tolerance_deg:g} degrees of {position.heading:g} "
                         f"({int(within.sum())} within the radius)", int(within.sum()))
    idx = np.flatnonzero(keep)
    return Candidates(idx, dist[idx])


def choose_among(references: References, candidates: Candidates,
                 descriptor: NDArray[np.float32]) -> Match:
    """The candidate most similar to the query's (D,) unit ``descriptor`` (ties: the nearest,
    then the first indexed)."""
    idx = candidates.indices
    # float64, row by row (no BLAS blocking): equal descriptors get exactly equal similarities,
    # so ties go to the nearest as documented.
    sims = np.einsum("kd,d->k", references.descriptors[idx].astype(np.float64),
                     np.asarray(descriptor, dtype=np.float64))
    dist = np.zeros(idx.size) if candidates.distances_m is None else candidates.distances_m
    k = int(np.lexsort((idx, dist, -sims))[0])
    best = int(idx[k])
    return Match(best, references.paths[best],
                 None if candidates.distances_m is None else float(dist[k]), float(sims[k]),
                 int(idx.size))


def choose_reference(references: References, descriptor: NDArray[np.float32],
                     position: Position | None = None,
                     options: MatchOptions | None = None) -> Match:
    """The reference for a query with (D,) unit ``descriptor`` and optional ``position``."""
    found = find_candidates(references, position, options)
    return found if isinstance(found, Match) else choose_among(references, found, descriptor)
