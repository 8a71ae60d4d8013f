"""objchange.core.registry.Registry: registration (a call and the decorator), duplicate names,
the error naming the valid names, listing order, and lazy loading of the plug-ins of a real tiny
package (tests/registry_plugins); the three registries built on it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from objchange.core.errors import InputError
from objchange.core.registry import Registry


def test_register_by_call_and_by_decorator() -> None:
    fruit: Registry[object] = Registry("fruit")
    assert fruit.register("apple", 1) == 1

    @fruit.register("banana")
    def banana() -> str:
        return "yellow"

    assert fruit.get("banana") is banana and banana() == "yellow"  # the decorator keeps it
    assert fruit.get("apple") == 1
    assert fruit.names() == ("apple", "banana") and list(fruit) == ["apple", "banana"]
    assert fruit.items() == (("apple", 1), ("banana", banana))
    assert "apple" in fruit and "cherry" not in fruit and len(fruit) == 2


def test_a_name_registers_once() -> None:
    fruit: Registry[int] = Registry("fruit")
    fruit.register("apple", 1)
    with pytest.raises(ValueError, match=r"^fruit 'apple' is registered twice$"):
        fruit.register("apple", 2)
    with pytest.raises(ValueError, match="registered twice"):
        fruit.register("apple")(3)
    assert fruit.get("apple") == 1


def test_an_unknown_name_is_an_input_error_naming_the_valid_ones() -> None:
    fruit: Registry[int] = Registry("fruit")
    fruit.register("apple", 1)
    fruit.register("banana", 2)
    with pytest.raises(InputError) as info:
        fruit.get("pear")
    assert str(info.value) == "fruit: expected one of ['apple', 'banana'], got 'pear'"
    assert info.value.parameter == "fruit" and isinstance(info.value, ValueError)


def test_order_sorts_listings_and_the_error() -> None:
    sizes: Registry[int] = Registry("size", order=lambda value: value)
    for name, value in (("large", 3), ("small", 1), ("medium", 2)):
        sizes.register(name, value)
    assert sizes.names() == ("small", "medium", "large")
    assert [v for _, v in sizes.items()] == [1, 2, 3]
    with pytest.raises(InputError, match=r"expected one of \['small', 'medium', 'large'\]"):
        sizes.get("huge")


def test_plug_ins_load_on_first_lookup() -> None:
    from registry_plugins import COLOURS, SHAPES

    plugins = ("registry_plugins.square", "registry_plugins.triangle",
               "registry_plugins._hexagon", "registry_plugins.colours")
    assert not any(m in sys.modules for m in plugins)  # importing the registry loads none
    # Every public module of the package, in module-name order; not the private one, not the
    # skipped one.
    assert SHAPES.names() == ("square", "triangle")
    assert SHAPES.get("square")(3.0) == 9.0
    assert SHAPES.get("triangle")(2.0) == pytest.approx(3 ** 0.5)
    assert "registry_plugins._hexagon" not in sys.modules
    assert "registry_plugins.colours" not in sys.modules
    assert "red" in COLOURS and "registry_plugins.colours" in sys.modules
    assert COLOURS.items() == (("red", "#ff0000"), ("green", "#00ff00"))
    with pytest.raises(InputError, match=r"^shape: expected one of \['square', 'triangle'\], "
                                         r"got 'hexagon'$"):
        SHAPES.get("hexagon")


def test_the_three_registries() -> None:
    from objchange.components.base import COMPONENTS, ComponentSet
    from objchange.components.proposals import PROPOSAL_SOURCES
    from objchange.methods.registry import METHODS, all_methods, get_method

    # In the order their modules were first imported.
    assert sorted(COMPONENTS.names()) == ["bing", "huesift", "lcf", "lcf_fine", "opponentsift",
                                          "sift", "thumbnail", "yolo"]
    with pytest.raises(InputError, match=r"^component: expected one of \[.*'lcf'.*\], got "
                                         r"'depth'$"):
        ComponentSet()["depth"]
    assert METHODS.names() == tuple(m.name for m in all_methods())
    assert [m.rank for m in all_methods()] == sorted(m.rank for m in all_methods())
    with pytest.raises(InputError, match=r"^method: expected one of \['hybrid', "):
        get_method("bogus")
    assert PROPOSAL_SOURCES.names() == ("yolo", "bing")


def test_a_new_proposal_source_is_a_choice_of_the_command(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A source registered in the library is a ``--source`` of ``objchange proposals`` with no
    edit of the CLI; the shared thresholds are refused for a source without options."""
    import json

    import numpy as np
    from PIL import Image

    from objchange.cli import main
    from objchange.components.proposals import PROPOSAL_SOURCES, ProposalSource
    from objchange.core.boxes import Boxes

    monkeypatch.setattr(PROPOSAL_SOURCES, "_objects", dict(PROPOSAL_SOURCES._objects))

    def halves(image: np.ndarray) -> Boxes:
        h, w = image.shape[:2]
        return Boxes.create([[0, 0, w / 2, h], [w / 2, 0, w, h]], scores=[0.25, 0.75],
                            source="grid")

    PROPOSAL_SOURCES.register("halves", ProposalSource("the two halves", lambda: halves))
    image = tmp_path / "gray.png"
    Image.fromarray(np.full((6, 8), 128, np.uint8)).save(image)
    assert main(["proposals", str(image), "--source", "halves", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc == {"image": [8, 6], "boxes": [
        {"xyxy": [4.0, 0.0, 8.0, 6.0], "score": 0.75, "label": None, "source": "grid"},
        {"xyxy": [0.0, 0.0, 4.0, 6.0], "score": 0.25, "label": None, "source": "grid"}]}
    assert main(["proposals", str(image), "--source", "halves", "--nms", "0.5"]) == 2
    assert "--nms: not an option of --source halves, got 0.5" in capsys.readouterr().err
