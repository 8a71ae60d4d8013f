from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from objchange.io.manifest import load_manifest, pair_record, write_manifest


def make_images(folder: Path, size: tuple[int, int] = (64, 48)) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("ref.png", "qry.png"):
        Image.fromarray(np.zeros((size[1], size[0], 3), np.uint8)).save(folder / name)


def write(path: Path, pairs: list[dict[str, object]], **top: object) -> Path:
    path.write_text(json.dumps({"pairs": pairs, **top}))
    return path


def test_loads_relative_paths_and_keeps_unknown_keys(tmp_path: Path) -> None:
    make_images(tmp_path / "img")
    m = load_manifest(write(tmp_path / "m.json", [
        {"id": "a", "reference": "img/ref.png", "query": "img/qry.png",
         "changes": [[1, 2, 30, 40.5]], "weather": "rain"},
    ], version=3))
    (pair,) = m.pairs
    assert pair.reference == (tmp_path / "img/ref.png").resolve()
    assert pair.changes.dtype == np.float32 and pair.changes.tolist() == [[1, 2, 30, 40.5]]
    assert pair.extra == {"weather": "rain"} and pair.change_mask is None
    assert m["a"] is pair


def test_no_changes_is_allowed(tmp_path: Path) -> None:
    make_images(tmp_path)
    m = load_manifest(write(tmp_path / "m.json", [
        {"id": "a", "reference": "ref.png", "query": "qry.png", "changes": []}]))
    assert m.pairs[0].changes.shape == (0, 4)


@pytest.mark.parametrize(
    ("pair", "error", "message"),
    [
        ({"reference": "ref.png", "query": "qry.png", "changes": []}, ValueError,
         r"pairs\[0\]: expected 'id'"),
        ({"id": "p", "reference": "ref.png", "query": "missing.png", "changes": []},
         FileNotFoundError, r"pair 'p': query image not found"),
        ({"id": "p", "reference": "ref.png", "query": "qry.png", "changes": [[5, 5, 5, 9]]},
         ValueError, r"pair 'p': expected change boxes with x2 > x1"),
        ({"id": "p", "reference": "ref.png", "query": "qry.png", "changes": [[5, 5, 65, 9]]},
         ValueError, r"pair 'p': expected change boxes inside the 64 x 48 query image"),
        ({"id": "p", "reference": "ref.png", "query": "qry.png", "changes": [[1, 2, 3]]},
         ValueError, r"pair 'p': expected 'changes' as \[\[x1, y1, x2, y2\], ...\] of JSON "
         r"numbers"),
        ({"id": "p", "reference": "ref.png", "query": "qry.png",
          "changes": [["250", 1, 260, 20]]},
         ValueError, r"pair 'p': expected 'changes' .* of JSON numbers, got \[\['250'"),
        ({"id": "p", "reference": "ref.png", "query": "qry.png",
          "changes": [[True, 1, 20, 20]]},
         ValueError, r"pair 'p': expected 'changes' .* of JSON numbers, got \[\[True"),
        ({"id": "p", "reference": "ref.png", "query": "qry.png", "changes": "1, 2, 3, 4"},
         ValueError, r"pair 'p': expected 'changes' .* of JSON numbers"),
        ({"id": "p", "reference": "ref.png", "query": "qry.png"}, ValueError,
         r"pair 'p': missing required key 'changes'"),
    ],
)
def test_bad_pairs_name_the_pair(tmp_path: Path, pair: dict[str, object],
                                 error: type[Exception], message: str) -> None:
    make_images(tmp_path)
    with pytest.raises(error, match=message):
        load_manifest(write(tmp_path / "m.json", [pair]))


def test_duplicate_ids_and_bad_json(tmp_path: Path) -> None:
    make_images(tmp_path)
    p = {"id": "x", "reference": "ref.png", "query": "qry.png", "changes": []}
    with pytest.raises(ValueError, match="unique pair ids, got 'x' twice"):
        load_manifest(write(tmp_path / "m.json", [p, p]))
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_manifest(tmp_path / "bad.json")
    (tmp_path / "list.json").write_text("[]")
    with pytest.raises(ValueError, match="'pairs' list"):
        load_manifest(tmp_path / "list.json")


@pytest.mark.parametrize("key", ["change_mask", "ignore_mask"])
def test_masks_must_exist_and_match_query_size(tmp_path: Path, key: str) -> None:
    make_images(tmp_path)
    Image.fromarray(np.zeros((10, 10), np.uint8)).save(tmp_path / "mask.png")
    pair = {"id": "p", "reference": "ref.png", "query": "qry.png", "changes": []}
    with pytest.raises(ValueError, match=f"{key} of the query's size 64 x 48, got 10 x 10"):
        load_manifest(write(tmp_path / "m.json", [{**pair, key: "mask.png"}]))
    with pytest.raises(FileNotFoundError, match=f"pair 'p': {key} image not found"):
        load_manifest(write(tmp_path / "m.json", [{**pair, key: "nope.png"}]))
    with pytest.raises(ValueError, match=f"expected '{key}' to be a non-empty path string"):
        load_manifest(write(tmp_path / "m.json", [{**pair, key: 3}]))
    Image.fromarray(np.zeros((48, 64), np.uint8)).save(tmp_path / "mask.png")
    (loaded,) = load_manifest(write(tmp_path / "m.json", [{**pair, key: "mask.png"}])).pairs
    assert getattr(loaded, key) == (tmp_path / "mask.png").resolve()
    assert loaded.extra == {}


def test_pair_record_round_trip(tmp_path: Path) -> None:
    make_images(tmp_path / "data")
    out = tmp_path / "sets" / "m.json"
    out.parent.mkdir()
    rec = pair_record("a", tmp_path / "data/ref.png", tmp_path / "data/qry.png",
                      np.array([[1, 1, 5, 5]]), base=out.parent,
                      ignore_mask=tmp_path / "data/qry.png", source="test")
    assert rec["reference"] == "../data/ref.png" and rec["source"] == "test"
    assert rec["ignore_mask"] == "../data/qry.png" and "change_mask" not in rec
    write_manifest(out, [rec])
    m = load_manifest(out)
    assert m.pairs[0].query == (tmp_path / "data/qry.png").resolve()
    assert m.pairs[0].extra == {"source": "test"}


def test_truncated_change_mask_is_a_clear_error_at_load(tmp_path: Path) -> None:
    make_images(tmp_path)
    Image.fromarray(np.random.default_rng(0).integers(0, 2, (48, 64), np.uint8) * 255).save(
        tmp_path / "mask.png")
    data = (tmp_path / "mask.png").read_bytes()
    (tmp_path / "mask.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"pair 'p' change_mask: cannot read .*mask.png as an "
                                         r"image"):
        load_manifest(write(tmp_path / "m.json", [
            {"id": "p", "reference": "ref.png", "query": "qry.png", "changes": [],
             "change_mask": "mask.png"}]))


def test_paths_resolve_as_resolve_does_with_links_and_dot_dot(tmp_path: Path) -> None:
    make_images(tmp_path / "real")
    (tmp_path / "linked").symlink_to(tmp_path / "real")
    (tmp_path / "real" / "alias.png").symlink_to(tmp_path / "real" / "qry.png")
    (tmp_path / "sub").mkdir()
    values = ["real/ref.png", "linked/qry.png", "linked/alias.png", "sub/../real/ref.png",
              "./linked/../real/qry.png", str(tmp_path / "linked" / "alias.png"),
              "linked/./alias.png", "real/missing.png"]
    pairs = [{"id": f"p{k}", "reference": v, "query": "real/qry.png", "changes": []}
             for k, v in enumerate(values)]
    m = load_manifest(write(tmp_path / "m.json", pairs), check_images=False)
    # The oracle: each path on its own, resolved by pathlib.
    assert [p.reference for p in m.pairs] == [(tmp_path / v).resolve() for v in values]
    assert m.pairs[2].reference == tmp_path / "real" / "qry.png"


def test_ids_are_checked_before_any_image(tmp_path: Path) -> None:
    pairs = [{"id": "a", "reference": "none.png", "query": "none.png", "changes": []},
             {"id": "b", "reference": "none.png", "query": "none.png", "changes": []},
             {"id": "a", "reference": "none.png", "query": "none.png", "changes": []}]
    with pytest.raises(ValueError, match=r"unique pair ids, got 'a' twice \(pairs\[0\] and "
                                         r"pairs\[2\]\)"):
        load_manifest(write(tmp_path / "m.json", pairs))
    pairs[2]["id"] = "\ud800"
    with pytest.raises(ValueError, match=r"pairs\[2\]: expected 'id' to be Unicode text"):
        load_manifest(write(tmp_path / "m.json", pairs))
    pairs[2]["id"] = "c"
    pairs[1]["query"] = "x\udfff.png"
    with pytest.raises(ValueError, match=r"pair 'b': expected 'query' to be a path of Unicode"):
        load_manifest(write(tmp_path / "m.json", pairs), check_images=False)


def test_write_manifest_writes_nothing_invalid(tmp_path: Path) -> None:
    make_images(tmp_path)
    out = tmp_path / "m.json"
    out.write_text("old")
    for changes in ([[1, 1, 100, 5]], [[float("nan"), 1, 2, 3]], [[3, 1, 2, 3]]):
        rec = pair_record("a", tmp_path / "ref.png", tmp_path / "qry.png", changes,
                          base=tmp_path)
        with pytest.raises(ValueError, match="pair 'a': expected"):
            write_manifest(out, [rec])
        assert out.read_text() == "old"
    with pytest.raises(ValueError, match="got 'a' twice"):
        write_manifest(out, [rec, rec])
    assert out.read_text() == "old"


def test_large_manifest_shows_its_check_on_stderr(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    make_images(tmp_path)
    pair = {"reference": "ref.png", "query": "qry.png", "changes": [[1, 1, 5, 5]]}
    big = write(tmp_path / "big.json", [{"id": f"p{k}", **pair} for k in range(10_000)])
    assert len(load_manifest(big, progress=True)) == 10_000
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 11 and lines[0].startswith("checking 10000 pairs, hundredths 0/100 ")
    assert lines[-1].startswith("checking 10000 pairs, hundredths 100/100 "), lines
    load_manifest(big)
    small = write(tmp_path / "small.json", [{"id": f"p{k}", **pair} for k in range(9_999)])
    load_manifest(small, progress=True)
    assert capsys.readouterr().err == ""


def test_disappeared_boxes_are_reference_pixels(tmp_path: Path) -> None:
    make_images(tmp_path)
    Image.fromarray(np.zeros((100, 200, 3), np.uint8)).save(tmp_path / "big.png")
    m = load_manifest(write(tmp_path / "m.json", [
        {"id": "gone", "reference": "big.png", "query": "qry.png", "changes": [],
         "disappeared": [[100, 50, 190, 99]]},
        {"id": "none", "reference": "ref.png", "query": "qry.png", "changes": []},
        {"id": "new", "reference": "ref.png", "query": "qry.png", "changes": [[1, 1, 9, 9]]},
    ]))
    gone, none, new = m.pairs
    assert gone.disappeared.dtype == np.float32
    assert gone.disappeared.tolist() == [[100, 50, 190, 99]] and "disappeared" not in gone.extra
    assert none.disappeared.shape == (0, 4)
    assert (gone.has_change, none.has_change, new.has_change) == (True, False, True)


@pytest.mark.parametrize(
    ("disappeared", "message"),
    [
        ([[10, 10, 70, 20]], r"pair 'p': expected disappeared boxes inside the 64 x 48 "
         r"reference image, got box 0"),
        ([[10, 10, 5, 20]], r"pair 'p': expected disappeared boxes with x2 > x1"),
        ("box", r"pair 'p': expected 'disappeared' as \[\[x1, y1, x2, y2\], ...\]"),
        ([[1, 2, float("nan"), 4]], r"pair 'p': expected finite disappeared boxes"),
    ],
)
def test_bad_disappeared_boxes(tmp_path: Path, disappeared: object, message: str) -> None:
    make_images(tmp_path)
    with pytest.raises(ValueError, match=message):
        load_manifest(write(tmp_path / "m.json", [
            {"id": "p", "reference": "ref.png", "query": "qry.png", "changes": [],
             "disappeared": disappeared}]))
