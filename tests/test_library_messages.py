"""The library speaks of its own parameters: no string literal outside ``objchange.cli`` (docstrings
aside) names a command-line flag (``--db``) or a shell command (``objchange index``, ``pip
install``, ``.venv/bin/...``, ``python -m ...``); the CLI alone maps errors to flags.

The scan reads the sources of the ``objchange`` package that is imported, so it checks another
checkout with ``PYTHONPATH=<checkout>/src``."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import objchange
from objchange.cli import COMMANDS

PACKAGE = Path(objchange.__file__).resolve().parent

#: A flag: two dashes and a letter, not inside a word or a longer run of dashes.
FLAG = re.compile(r"(?<![\w-])--[A-Za-z]")
#: A shell command: ``objchange COMMAND`` (not a page title such as ``<h1>objchange drive</h1>``,
#: which is a name), pip, a virtual environment's programs, ``python -m``.
SHELL = re.compile(r"\bobjchange (?:" + "|".join(COMMANDS) + r")\b(?!<)"
                   r"|\bpip (?:install|download)\b|\.venv/|\bpython3? -m ")


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the docstring nodes of ``tree``'s module, classes and functions."""
    found: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            first = node.body[0] if node.body else None
            if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                    and isinstance(first.value.value, str)):
                found.add(id(first.value))
    return found


def findings(source: str, where: str = "<source>") -> list[str]:
    """``where:line: text`` of every string literal (f-string parts included) of ``source``,
    docstrings aside, that names a flag or a shell command."""
    tree = ast.parse(source)
    docstrings = _docstrings(tree)
    hits = [node for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
            and id(node) not in docstrings
            and (FLAG.search(node.value) or SHELL.search(node.value))]
    return [f"{where}:{node.lineno}: {node.value!r}"
            for node in sorted(hits, key=lambda n: (n.lineno, n.col_offset))]


def library_files() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py")
                  if p.relative_to(PACKAGE).parts[0] != "cli")


def test_the_scan_finds_flags_and_commands_and_skips_docstrings() -> None:
    source = '''
"""A module docstring may say ``objchange index --db``."""
def f(name: str = "--positions") -> None:
    """So may a function's: ``--radius``."""
    raise ValueError(f"--db: {name} is damaged")
def g(store: str) -> str:
    warn = "install it: .venv/bin/pip install 'objchange[dask]'"
    return f"index them first (objchange index REFERENCE... --db {store})" + warn
ok = ("store: x is damaged", "a -- b", "x--y", "radius_m: expected > 0", "----",
      "<h1>objchange drive</h1>", "an objchange store")
'''
    found = findings(source)
    assert [line.split(":")[1] for line in found] == ["3", "5", "7", "8"], found


def test_the_library_names_no_flag_and_no_shell_command() -> None:
    files = library_files()
    assert len(files) > 50 and (PACKAGE / "io" / "store.py") in files
    found = [f for p in files
             for f in findings(p.read_text(encoding="utf-8"), str(p.relative_to(PACKAGE)))]
    assert not found, "library messages name flags or shell commands:\n" + "\n".join(found)
