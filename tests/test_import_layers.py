"""The layer rule of ``src/objchange``, read from the imports with ``ast`` (every import counts,
also those inside functions and under ``TYPE_CHECKING``).

The layers, lowest first (a name is a package or a top-level module of ``objchange``; names in
one layer may import each other, never a name of a later layer)::

    core                      maths and data types, image decoding and encoding
    io                        files, the reference store, manifests, progress on stderr
    components                per-image components, their cache and the proposal sources
    methods                   the change-detection methods and their registry
    calibration, changes      the object stage's calibration and its records
    change_stage, result      change objects of a method's output, the result of a detection
    detector                  ChangeDetector
    eval, datasets            metrics and ground truth, data-set builders
    render                    pictures, reports, the drive page
    run                       experiments: tasks, executors, the writer
    drive                     a drive against a reference map
    objchange                 the package's public API (``objchange/__init__.py``)
    cli, __main__             the command line

Besides, no module imports itself back through others (no circle between modules).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    ("io",),
    ("components",),
    ("methods",),
    ("calibration", "changes"),
    ("change_stage", "result"),
    ("detector",),
    ("eval", "datasets"),
    ("render",),
    ("run",),
    ("drive",),
    ("objchange",),
    ("cli", "__main__"),
)
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}


def modules(src: Path) -> dict[str, Path]:
    """{dotted module name: file} of every module of the ``objchange`` package under ``src``."""
    found = {}
    for path in sorted((src / "objchange").rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def imported(module: str, path: Path) -> Iterator[str]:
    """Every dotted name ``module`` imports (``from a import b`` gives ``a`` and ``a.b``)."""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            yield base
            yield from (f"{base}.{alias.name}" for alias in node.names)


def import_graph(src: Path) -> dict[str, set[str]]:
    """{module: the modules of ``objchange`` it imports} (a name resolves to its longest known
    module: ``objchange.core.boxes.Boxes`` is ``objchange.core.boxes``)."""
    known = modules(src)

    def resolve(name: str) -> str | None:
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for module, path in known.items():
        targets = {resolve(name) for name in imported(module, path)
                   if name == "objchange" or name.startswith("objchange.")}
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def layer(module: str) -> str:
    """The layer name of a module: ``objchange.run.tasks`` -> ``run``, ``objchange`` itself ->
    ``objchange``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """``"a imports b (layer x above y)"`` for every import of a later layer, and every module
    outside :data:`LAYERS`."""
    found = []
    for module, targets in sorted(graph.items()):
        if layer(module) not in RANK:
            found.append(f"{module}: its layer {layer(module)!r} is not in LAYERS")
            continue
        for target in sorted(targets):
            if RANK.get(layer(target), -1) > RANK[layer(module)]:
                found.append(f"{module} imports {target} (layer {layer(target)} is above "
                             f"{layer(module)})")
    return found


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph.get(node, ())):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph(SRC)


def test_no_module_imports_a_layer_above_it(graph: dict[str, set[str]]) -> None:
    assert upward_imports(graph) == []


def test_no_import_circle(graph: dict[str, set[str]]) -> None:
    assert circles(graph) == []


def test_the_checks_see_what_they_look_for(tmp_path: Path) -> None:
    """The reader on a tiny package: relative, function-level and ``TYPE_CHECKING`` imports
    count; an upward import and a circle are found."""
    package = tmp_path / "objchange"
    (package / "core").mkdir(parents=True)
    (package / "run").mkdir()
    (package / "__init__.py").write_text("")
    (package / "core" / "__init__.py").write_text("")
    (package / "run" / "__init__.py").write_text("")
    (package / "core" / "a.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import b\n")
    (package / "core" / "b.py").write_text(
        "def f():\n    from objchange.core.a import g\n    import objchange.run.c\n")
    (package / "core" / "d.py").write_text("")
    (package / "run" / "c.py").write_text("from ..core import d\n")
    found = import_graph(tmp_path)
    assert found == {"objchange": set(), "objchange.core": set(), "objchange.run": set(),
                     "objchange.core.a": {"objchange.core", "objchange.core.b"},
                     "objchange.core.b": {"objchange.core.a", "objchange.run.c"},
                     "objchange.core.d": set(),
                     "objchange.run.c": {"objchange.core", "objchange.core.d"}}
    assert upward_imports(found) == [
        "objchange.core.b imports objchange.run.c (layer run is above core)"]
    assert circles(found) == [["objchange.core.a", "objchange.core.b"]]
