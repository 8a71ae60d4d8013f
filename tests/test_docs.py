"""The README and docs/: a short user's page whose commands CI runs, links that resolve, recipes
that write only into ignored folders, and figures that match the code."""

from __future__ import annotations

import re
from pathlib import Path

from objchange.methods import aligned

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))


def test_readme_is_a_short_page_that_starts_with_the_two_commands() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= 200
    assert lines[4] == "    bash scripts/setup.sh && .venv/bin/objchange demo"
    assert lines[8] == "    bash scripts/setup.sh --dev && .venv/bin/python -m pytest -q"
    # CI runs the README's test command.
    assert lines[8].strip() in (ROOT / ".ci" / "run").read_text().splitlines()


def test_readme_and_docs_tell_no_history() -> None:
    for page in (README, *DOCS):
        assert not re.search(r"\bissues? \d+", page.read_text(), re.I), page.name


def test_links_and_pictures_resolve() -> None:
    assert DOCS
    for page in (README, *DOCS):
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if re.match(r"[a-z]+://", target):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            assert path.exists(), f"{page.name}: {target}"
    picture = ROOT / "docs" / "demo-panel.jpg"
    assert picture.stat().st_size < 150_000


def _ignored_folders() -> set[str]:
    return {line.strip("/") for line in (ROOT / ".gitignore").read_text().splitlines()
            if line.startswith("/") and line.endswith("/")}


def test_readme_recipes_write_only_into_ignored_folders() -> None:
    commands = [line.strip() for line in README.read_text().splitlines()
                if line.startswith("    ") and ("objchange" in line or "awk" in line)]
    written = [m for c in commands
               for m in re.findall(r"(?:--out|--db|>)\s+(\S+)", c)]
    assert len(written) >= 6  # detect, evaluate, the two CSVs, index, drive
    ignored = _ignored_folders()
    for path in written:
        assert path.split("/")[0] in ignored, path


def test_docs_state_the_default_methods_weights_as_the_code_has_them() -> None:
    text = " ".join((ROOT / "docs" / "methods.md").read_text().split())
    names = {"hybrid": "the paper's hybrid grid"} | {
        k: v for k, v in aligned.GRID_NAMES.items() if k != "hybrid"}
    stated = ", ".join(f"{names[k]} {w:g}" for k, w in aligned.FUSION_WEIGHTS.items())
    assert stated in text
