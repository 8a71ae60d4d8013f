"""Compiled NMS works from a read-only install with a read-only home, and caches its machine code
in the user's cache folder, never beside the installed source."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

import objchange
from objchange.components.bing.nms import grid_nms
from objchange.core.compiled import numba_cache_dir

SCRIPT = """
import numpy as np, objchange
from objchange.core.boxes import nms
from objchange.components.bing.nms import grid_nms
assert objchange.__file__.startswith({site!r}), objchange.__file__
boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [20, 20, 30, 30]], float)
print(nms(boxes, [3, 2, 1]).tolist(), len(grid_nms(np.eye(8, dtype=np.float32))))
"""


EXPECTED = f"[0, 2] {len(grid_nms(np.eye(8, dtype=np.float32)))}"


def _unwritable(path: Path) -> Path:
    """A folder path nothing can be created under, even by root: its parent is a plain file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("not a folder")
    return path


def _run(tmp_path: Path, **env: str) -> str:
    """Runs SCRIPT on a copy of objchange whose __pycache__ cannot be created."""
    site = tmp_path / "site"
    shutil.copytree(Path(objchange.__file__).parent, site / "objchange",
                    ignore=shutil.ignore_patterns("__pycache__", "data"), dirs_exist_ok=True)
    for folder in [site / "objchange", *(site / "objchange").rglob("*")]:
        if folder.is_dir() and folder.name != "__pycache__":
            _unwritable(folder / "__pycache__")
    base = {k: v for k, v in os.environ.items()
            if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")}
    done = subprocess.run([sys.executable, "-c", SCRIPT.format(site=str(site))],
                          env={**base, "PYTHONPATH": str(site), "PYTHONDONTWRITEBYTECODE": "1",
                               **env},
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_read_only_install_and_home_compile_without_a_cache(tmp_path: Path) -> None:
    home = tmp_path / "home"
    _unwritable(home / ".cache")
    assert numba_cache_dir({"HOME": str(home)}) is None
    assert _run(tmp_path, HOME=str(home)) == EXPECTED


def test_machine_code_is_cached_in_the_user_cache_folder(tmp_path: Path) -> None:
    xdg = tmp_path / "xdg"
    _unwritable(tmp_path / "home" / ".cache")
    env = {"HOME": str(tmp_path / "home"), "XDG_CACHE_HOME": str(xdg)}
    assert numba_cache_dir(env) == xdg / "objchange" / "numba"
    assert _run(tmp_path, **env) == EXPECTED
    cached = sorted(p.suffix for p in (xdg / "objchange" / "numba").rglob("*") if p.is_file())
    assert ".nbi" in cached and ".nbc" in cached
    assert _run(tmp_path, **env) == EXPECTED  # loads what the first run cached
    assert numba_cache_dir({"NUMBA_CACHE_DIR": str(tmp_path / "n"), **env}) == tmp_path / "n"
