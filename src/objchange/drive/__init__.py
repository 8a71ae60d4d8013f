"""Drive mode: a reference map with positions, each query frame matched to its reference and
compared with it (``objchange index --positions``, ``objchange drive``).

Python API, usable on a live stream (one frame at a time against an open store)::

    from objchange.drive import Drive, Position, index_references
    from objchange.io.store import ReferenceStore

    with ReferenceStore("refs.sqlite") as store:
        index_references(store, ["a.png", "b.png"], positions=[Position.xy(0, 0),
                                                               Position.xy(5, 0)])
        drive = Drive(store, method="pointwise")
        for frame, (x, y) in camera:                      # any source of frames
            result = drive.process(frame, Position.xy(x, y))
            if result.result is not None:
                print(result.match.reference, result.max_loc)
"""

from __future__ import annotations

from objchange.drive.indexing import IndexSummary, index_references
from objchange.drive.matching import Match, MatchOptions
from objchange.drive.positions import Position, read_positions
from objchange.drive.session import Drive, DriveFrame

__all__ = ["Drive", "DriveFrame", "IndexSummary", "Match", "MatchOptions", "Position",
           "index_references", "read_positions"]
