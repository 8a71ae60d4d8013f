from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.cli import main
from objchange.io.manifest import pair_record, write_manifest


@pytest.fixture
def dataset(tmp_path: Path, shared_dir: Path) -> Path:
    """Two pairs over a real Penn-Fudan photo (559 x 536) and one pair with no change."""
    photo = shared_dir / "data/PennFudanPed/PNGImages/FudanPed00001.png"
    base = tmp_path / "set"
    base.mkdir()
    blank = base / "blank.png"
    Image.fromarray(np.zeros((64, 96, 3), np.uint8)).save(blank)
    write_manifest(base / "m.json", [
        pair_record("p1", photo, photo, [[160, 181, 302, 431]], base=base),
        pair_record("p2", photo, photo, [[420, 171, 535, 486]], base=base),
        pair_record("none", blank, blank, [], base=base),
    ])
    return base / "m.json"


def grid_for(box: list[float], shape: tuple[int, int], size: tuple[int, int]) -> np.ndarray:
    """A LOC grid that is 1 exactly on the cells the box intersects (a perfect prediction)."""
    h, w = shape
    xs = np.arange(w + 1) * size[0] / w
    ys = np.arange(h + 1) * size[1] / h
    loc = np.zeros(shape)
    for i in range(h):
        for j in range(w):
            if min(box[2], xs[j + 1]) > max(box[0], xs[j]) and \
               min(box[3], ys[i + 1]) > max(box[1], ys[i]):
                loc[i, j] = 1.0
    return loc


def test_scores_perfect_and_flat_predictions(dataset: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    pred = tmp_path / "pred"
    pred.mkdir()
    np.save(pred / "p1.npy", grid_for([160, 181, 302, 431], (16, 17), (559, 536)))
    np.save(pred / "p2.npy", np.ones((5, 5), np.float32))  # any grid shape is accepted
    np.save(pred / "none.npy", np.zeros((2, 3)))
    out = tmp_path / "out"
    assert main(["evaluate", str(dataset), "--predictions", str(pred), "--name", "mine",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())["methods"]["mine"]
    # p2's box covers columns 3..4 (x 420-535 of 559, cells 111.8 wide) and rows 1..4 of a 5 x 5
    # grid: 8 of 25 cells, so an all-equal grid has AP 8/25.
    assert metrics["per_pair"] == {"p1": 1.0, "p2": pytest.approx(8 / 25), "none": None}
    assert metrics["mAP"] == pytest.approx((1 + 8 / 25) / 2)
    assert set(metrics) == {"mAP", "mAP@10", "mAP@20", "mAP@50", "mAP@100", "per_pair",
                            "pixel", "F1_per_image", "pixel_source"}
    assert metrics["pixel_source"] == "loc"  # grids of another tool: no pixel-level maps
    # Pixel level, counted here by hand: a pixel takes the LOC of the cell holding its centre,
    # change = centre inside the box. Thresholds 1 (p1's box cells and all of p2) and 0.
    counts = {}
    for pid, box, loc, (w, h) in (("p1", [160, 181, 302, 431], np.load(pred / "p1.npy"),
                                   (559, 536)),
                                  ("p2", [420, 171, 535, 486], np.ones((5, 5)), (559, 536)),
                                  ("none", None, np.zeros((2, 3)), (96, 64))):
        cx, cy = np.arange(w) + 0.5, np.arange(h) + 0.5
        rows = np.floor(cy * loc.shape[0] / h).astype(int)
        cols = np.floor(cx * loc.shape[1] / w).astype(int)
        per_pixel = loc[rows[:, None], cols[None, :]]
        change = np.zeros((h, w), bool) if box is None else (
            ((cy >= box[1]) & (cy < box[3]))[:, None] & ((cx >= box[0]) & (cx < box[2]))[None])
        counts[pid] = {t: (int((change & (per_pixel >= t)).sum()),
                           int((~change & (per_pixel >= t)).sum()), int(change.sum()))
                       for t in (1.0, 0.0)}

    def f1(tp: int, fp: int, n_pos: int) -> float:
        return 2 * tp / (tp + fp + n_pos)

    set_level = {t: [sum(c[t][k] for c in counts.values()) for k in range(3)] for t in (1, 0)}
    best_t = max((1.0, 0.0), key=lambda t: f1(*set_level[t]))
    tp, fp, n_pos = set_level[best_t]
    assert metrics["pixel"] == pytest.approx({
        "F1": f1(tp, fp, n_pos), "precision": tp / (tp + fp), "recall": tp / n_pos,
        "IoU": tp / (fp + n_pos), "threshold": best_t})
    assert counts["p1"][1.0][2] == counts["p1"][1.0][0] > 30000      # p1: every change found
    per_image = [max(f1(*counts[pid][t]) for t in (1.0, 0.0)) for pid in ("p1", "p2")]
    assert metrics["F1_per_image"] == pytest.approx(np.mean(per_image))
    table = capsys.readouterr().out
    assert "mine" in table and f"{100 * (1 + 8 / 25) / 2:.1f}" in table
    assert "F1/img" in table and f"{100 * metrics['pixel']['F1']:.1f}" in table


def test_missing_or_bad_grid_names_pair_and_writes_nothing(
    dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pred = tmp_path / "pred"
    pred.mkdir()
    np.save(pred / "p1.npy", np.zeros((3, 3)))
    out = tmp_path / "out"
    assert main(["evaluate", str(dataset), "--predictions", str(pred), "--out", str(out)]) == 2
    assert "pair 'p2': no LOC grid" in capsys.readouterr().err
    assert not out.exists()
    np.save(pred / "p2.npy", np.zeros(3))
    np.save(pred / "none.npy", np.zeros((1, 1)))
    assert main(["evaluate", str(dataset), "--predictions", str(pred), "--out", str(out)]) == 2
    assert "pair 'p2': expected a 2-D (h, w) LOC grid, got (3,)" in capsys.readouterr().err
    assert not out.exists()


def test_keeps_other_methods_in_metrics(dataset: Path, tmp_path: Path) -> None:
    pred = tmp_path / "pred"
    pred.mkdir()
    for pid in ("p1", "p2", "none"):
        np.save(pred / f"{pid}.npy", np.ones((4, 4)))
    out = tmp_path / "out"
    for name in ("a", "b"):
        assert main(["evaluate", str(dataset), "--predictions", str(pred), "--name", name,
                     "--out", str(out)]) == 0
    assert set(json.loads((out / "metrics.json").read_text())["methods"]) == {"a", "b"}
    assert [p.name for p in out.iterdir()] == ["metrics.json"]
