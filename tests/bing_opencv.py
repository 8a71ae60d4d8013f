"""OpenCV's own BING (``cv2.saliency.ObjectnessBING``), run so that it touches only one folder:
the reference our BING is tested and timed against.

OpenCV loads ``<training path>/ObjNessB2W8<COLOR>.*.yml.gz`` for MAXBGR, HSV and I in turn
(skipping a colour whose files are missing) and writes ``<results dir>/BBoxesB2W8I/bb.txt``
(with an empty results dir: ``/BBoxesB2W8I/`` at the filesystem root). Here only the wanted
colours' files are linked into ``<folder>/training``, the results dir is ``<folder>/results``,
and it runs with ``folder`` as the working directory. It returns boxes only: OpenCV's
"objectness values" are rank placeholders.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.components.bing.model import ColorSpace, model_files
from objchange.core.boxes import from_opencv_inclusive


def opencv_bing(
    image_rgb: NDArray[np.uint8], model_dir: str | Path, colors: Sequence[ColorSpace],
    folder: str | Path,
) -> tuple[NDArray[np.float32], Path]:
    """(N, 4) half-open xyxy boxes OpenCV gives for an (H, W, 3) RGB uint8 image with the
    ``colors`` models of ``model_dir``, in OpenCV's order, and the folder of its side files."""
    import cv2

    tmp = Path(folder)
    train = tmp / "training"
    results = tmp / "results"
    train.mkdir(parents=True, exist_ok=True)
    results.mkdir(exist_ok=True)
    for color in colors:
        for path in model_files(model_dir, color).values():
            link = train / path.name
            if not link.exists():
                link.symlink_to(path.resolve())
    saliency: Any = cv2.saliency  # the contrib module has no type stubs
    bing = saliency.ObjectnessBING_create()
    bing.setTrainingPath(str(train))
    bing.setBBResDir(str(results))
    logging: Any = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)  # "Can't open archive" for skipped colours
    cwd = os.getcwd()
    os.chdir(tmp)
    try:
        ok, corners = bing.computeSaliency(np.ascontiguousarray(image_rgb[:, :, ::-1]))
    finally:
        os.chdir(cwd)
        logging.setLogLevel(level)
    if not ok:
        raise RuntimeError("cv2.saliency.ObjectnessBING.computeSaliency failed")
    # Its boxes are 1-based inclusive corners: converted once, here.
    return from_opencv_inclusive(np.asarray(corners).reshape(-1, 4).astype(np.float32)), results
