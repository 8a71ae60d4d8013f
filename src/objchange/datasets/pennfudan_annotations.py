"""Penn-Fudan pedestrian boxes from the dataset's PASCAL-format annotation text files.

Each ``Annotation/<name>.txt`` names its image (``Image filename : "PennFudanPed/PNGImages/..."``)
and one line per pedestrian ``Bounding box for object k ... : (Xmin, Ymin) - (Xmax, Ymax)`` in
1-based inclusive pixels (the file says "Top left pixel co-ordinates : (1, 1)"); they are
converted once to half-open xyxy with :func:`objchange.core.boxes.from_opencv_inclusive`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from objchange.core.boxes import from_opencv_inclusive

_IMAGE = re.compile(r'^Image filename\s*:\s*"([^"]+)"', re.MULTILINE)
_BOX = re.compile(
    r"^Bounding box for object \d+.*:\s*\((\d+),\s*(\d+)\)\s*-\s*\((\d+),\s*(\d+)\)", re.MULTILINE
)


@dataclass(frozen=True)
class PennFudanAnnotation:
    """One annotated image.

    Attributes:
        image: path of the image file.
        xyxy: (N, 4) float32 half-open pixel boxes of its pedestrians.
    """

    image: Path
    xyxy: NDArray[np.float32]


def read_annotation(path: str | Path) -> PennFudanAnnotation:
    """Parse one annotation file; the image path is resolved beside the ``Annotation`` folder
    (``<root>/PNGImages/<file>`` for the dataset root ``<root>``)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"path: no such annotation file: {p}")
    text = p.read_text(encoding="utf-8", errors="replace")
    found = _IMAGE.search(text)
    if found is None:
        raise ValueError(f"path: expected an 'Image filename : \"...\"' line in {p}, found none")
    image = p.parent.parent / Path(found.group(1)).relative_to(Path(found.group(1)).parts[0])
    corners = np.array([[int(v) for v in m.groups()] for m in _BOX.finditer(text)],
                       dtype=np.float32).reshape(-1, 4)
    return PennFudanAnnotation(image, from_opencv_inclusive(corners))


def read_annotations(root: str | Path) -> list[PennFudanAnnotation]:
    """Every ``<root>/Annotation/*.txt`` of a Penn-Fudan dataset folder, sorted by file name."""
    folder = Path(root) / "Annotation"
    if not folder.is_dir():
        raise FileNotFoundError(f"root: expected a Penn-Fudan folder with Annotation/, got {root}")
    return [read_annotation(p) for p in sorted(folder.glob("*.txt"))]


def split_heldout(
    annotations: Sequence[PennFudanAnnotation], *, every: int = 5
) -> tuple[list[PennFudanAnnotation], list[PennFudanAnnotation]]:
    """(training, held-out) annotations: every ``every``-th one (positions 0, every, 2 every, ...
    of the given order) is held out, the rest is for training."""
    if int(every) != every or every < 2:
        raise ValueError(f"every: expected an integer >= 2, got {every!r}")
    train = [a for k, a in enumerate(annotations) if k % every]
    heldout = [a for k, a in enumerate(annotations) if k % every == 0]
    return train, heldout
