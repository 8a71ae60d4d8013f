"""Safe file names from ids (issue 9): readable ids kept, hostile ids confined, names distinct."""

from __future__ import annotations

import re
import string
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from objchange.io.paths import HASH_CHARS, safe_name, safe_names

HOSTILE = ["../../x", "/abs/x", "..", ".", "", "a/../b", "a\\b", "C:\\x", "con", "a\x00b",
           "x" * 500, ".hidden", "-", " ", "é", "日本", "a b", "a_b", "a?b", "a*b", "~/x",
           "name-0123456789", "name-0123456789abcdef"]


def assert_component(name: str) -> None:
    assert name and name not in (".", "..") and not name.startswith(".")
    assert "/" not in name and "\\" not in name and "\x00" not in name
    assert not Path(name).is_absolute() and Path(name).name == name
    assert set(name) <= set(string.ascii_letters + string.digits + "._-")
    assert len(name) <= 120


def test_readable_ids_stay_as_they_are() -> None:
    for pid in ["p1", "pedestrians-in000300", "img_CAMERA1_1261228749.918590_left", "a.b-c_d"]:
        assert safe_name(pid) == pid


def test_hostile_ids_become_one_distinct_component_each() -> None:
    names = safe_names(HOSTILE)
    for name in names.values():
        assert_component(name)
    assert len(set(names.values())) == len(HOSTILE)
    assert re.fullmatch(rf"_\.\._x-[0-9a-f]{{{HASH_CHARS}}}", names["../../x"])
    assert re.fullmatch(rf"_abs_x-[0-9a-f]{{{HASH_CHARS}}}", names["/abs/x"])
    # Replaced characters always bring the hash: "a b" and "a_b" differ.
    assert names["a_b"] == "a_b" and names["a b"] != "a_b"


def test_case_insensitive_collisions_get_distinct_names() -> None:
    names = safe_names(["Pair1", "pair1", "other"])
    assert names["other"] == "other"
    assert len({n.casefold() for n in names.values()}) == 3
    assert names["Pair1"].startswith("Pair1-") and names["pair1"].startswith("pair1-")


def test_random_ids_never_collide_and_are_stable() -> None:
    rng = np.random.default_rng(9)
    alphabet = list("aA./\\-_ .é0")
    ids = list(dict.fromkeys("".join(rng.choice(alphabet, int(rng.integers(1, 6))))
                             for _ in range(3000)))
    names = safe_names(ids)
    assert len({n.casefold() for n in names.values()}) == len(ids)
    for n in names.values():
        assert_component(n)
    assert safe_names(reversed(ids)) == names


def test_non_string_id_is_a_type_error() -> None:
    ids: list[Any] = ["a", 3]
    with pytest.raises(TypeError, match="id: expected a string, got int"):
        safe_names(ids)
