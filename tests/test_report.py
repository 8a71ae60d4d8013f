"""The report says per pair what a method did (its alignment, its change objects), from the pair's
info file; a real browser loads it with every picture."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from objchange.changes import ChangeObject, Changes
from objchange.components.config import ComponentConfig
from objchange.eval.metrics import Metrics
from objchange.eval.protocol import RECALL_LEVELS
from objchange.io import atomic
from objchange.io.manifest import Manifest, Pair
from objchange.methods.options import LocOptions
from objchange.run.report import report_html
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


NEW_CAT = ChangeObject((40.0, 300.0, 250.0, 440.0), "appeared", "query", "cat", 0.91)
GONE_CAR = ChangeObject((300.0, 200.0, 420.0, 330.0), "disappeared", "reference", "car", 0.77)


def test_report_lists_each_methods_change_objects(tmp_path: Path) -> None:
    spec = ExperimentSpec(methods=("hybrid", "aligned"), config=ComponentConfig(),
                          options=LocOptions(), store=tmp_path / "s.sqlite", out=tmp_path)
    pairs = tuple(Pair(pid, tmp_path / "r.png", tmp_path / "q.png", np.zeros((0, 4), np.float32))
                  for pid in ("a", "b", "c"))
    metrics = {m: Metrics(0.5, dict.fromkeys(RECALL_LEVELS, 0.5), {"a": 0.9, "b": 0.5, "c": 0.1})
               for m in spec.methods}
    atomic.write_json(spec.picture_path(pairs[0], PAIR_INFO), {
        "hybrid": {"changes": Changes((NEW_CAT, GONE_CAR), 0.83, 0.5).to_json()},
        "aligned": {"changes": Changes((), 0.12, 0.5).to_json()}})
    atomic.write_json(spec.picture_path(pairs[1], PAIR_INFO), {  # an unreadable record: skipped
        "hybrid": {"changes": {"objects": [{"box": "?"}]}}, "aligned": {}})
    page = report_html(spec, Manifest(tmp_path / "m.json", pairs), metrics)
    block = page[page.index("<h3>a</h3>"):page.index("</section>", page.index("<h3>a</h3>"))]
    assert ("<b>Proposed (H)</b>: changed (score 0.83 &gt;= 0.50), 2 change objects" in block)
    assert '<li><span class="caption">new cat 0.91</span> in the query at [40, 300, 250, 440]' \
        in block
    assert '<span class="caption">gone car 0.77</span> in the reference at [300, 200, 420, 330]' \
        in block
    assert "<b>Aligned (H + local)</b>: no change found (score 0.12 &lt; 0.50)</p>" in block
    assert page.count('class="changes"') == 2  # pairs b (bad record) and c (none): no list


@pytest.mark.models
def test_evaluate_report_in_a_browser(tmp_path: Path) -> None:
    """A real `objchange evaluate` on two pairs of the demo images (a pasted cat, and the same
    pair swapped: the cat gone, a manifest "disappeared" box), then its report in headless
    Chromium: every picture loads, no console error, each method's change objects listed (one
    pair's hand-made ones, kept in its info file, and any the method made)."""
    from PIL import Image

    from browser import open_page
    from objchange.cli import main
    from objchange.datasets.demo import CHANGE_BOX, demo_pair
    from objchange.io.manifest import pair_record, write_manifest

    demo = demo_pair()
    base = tmp_path / "set"
    base.mkdir()
    Image.fromarray(demo.reference).save(base / "empty.png")
    Image.fromarray(demo.query).save(base / "cat.png")
    write_manifest(base / "m.json", [
        pair_record("cat", base / "empty.png", base / "cat.png", [CHANGE_BOX], base=base),
        pair_record("gone", base / "cat.png", base / "empty.png", [], base=base,
                    disappeared=[list(CHANGE_BOX)]),
    ])
    out = tmp_path / "out"
    args = ["evaluate", str(base / "m.json"), "--methods", "pointwise", "--long-side", "320",
            "--out", str(out), "--quiet"]
    assert main(args) == 0
    info_path = out / "pairs" / "cat" / PAIR_INFO
    info = json.loads(info_path.read_text())
    info["pointwise"]["changes"] = Changes((NEW_CAT, GONE_CAR), 0.83, 0.5).to_json()
    atomic.write_json(info_path, info)
    assert main(args) == 0  # every pair done: the report is written again
    with Image.open(out / "pairs" / "gone" / "truth.jpg") as truth:
        assert truth.size[0] > 2 * 480  # reference (the gone box) | query
    page = open_page((out / "report.html").as_uri())
    assert page.errors == []
    assert len(page.images) == 1 + 2 * 2  # the plot; each pair's panel and ground truth
    assert all(width > 0 for _, width in page.images), page.images
    listed = 0
    for folder in ("cat", "gone"):
        for method, entry in json.loads((out / "pairs" / folder / PAIR_INFO).read_text()).items():
            for obj in entry.get("changes", {}).get("objects", []):
                caption = ChangeObject(tuple(obj["box"]), obj["kind"], obj["image"],
                                       obj["label"], obj["score"]).caption
                assert caption in page.text, (folder, method, caption)
                listed += 1
    assert listed >= 2 and "new cat 0.91" in page.text and "gone car 0.77" in page.text
