"""The report says per pair what a method did (its alignment), from the pair's info file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from objchange.components.base import ComponentConfig
from objchange.eval.metrics import Metrics
from objchange.eval.protocol import RECALL_LEVELS
from objchange.io import atomic
from objchange.io.manifest import Manifest, Pair
from objchange.methods.options import LocOptions
from objchange.render.report import report_html
from objchange.run.spec import PAIR_INFO, ExperimentSpec


def test_report_shows_each_pairs_alignment(tmp_path: Path) -> None:
    spec = ExperimentSpec(methods=("hybrid", "aligned"), config=ComponentConfig(),
                          options=LocOptions(), store=tmp_path / "s.sqlite", out=tmp_path)
    pairs = tuple(Pair(pid, tmp_path / "r.png", tmp_path / "q.png", np.zeros((0, 4), np.float32))
                  for pid in ("a", "b", "c"))
    manifest = Manifest(tmp_path / "m.json", pairs)
    metrics = {m: Metrics(0.5, dict.fromkeys(RECALL_LEVELS, 0.5), {"a": 0.9, "b": 0.5, "c": 0.1})
               for m in spec.methods}
    found = {"model": "homography", "found": True, "matches": 655, "inliers": 412,
             "error_px": 1.3149}
    atomic.write_json(spec.picture_path(pairs[0], PAIR_INFO), {"hybrid": {},
                                                               "aligned": {"alignment": found}})
    atomic.write_json(spec.picture_path(pairs[1], PAIR_INFO), {
        "hybrid": {}, "aligned": {"alignment": {**found, "found": False, "inliers": 0}}})
    page = report_html(spec, manifest, metrics)  # pair c has no info file (an older run)
    assert page.count("alignment: ") == 2
    assert ("<p>Aligned (H + local): alignment: homography found (412 inliers of 655 matches, "
            "median error 1.31 px)</p>") in page
    assert ("alignment: homography not found (655 matches); compared at the identity only"
            in page)
