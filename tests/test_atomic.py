from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from objchange.io import atomic


def test_atomic_files_get_normal_permissions(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    try:
        path = atomic.write_text(tmp_path / "a" / "x.txt", "hello")
    finally:
        os.umask(mask)
    assert path.read_text() == "hello" and (path.stat().st_mode & 0o777) == 0o644
    assert [p.name for p in path.parent.iterdir()] == ["x.txt"]


def test_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    path = atomic.write_npy(tmp_path / "a.npy", np.arange(3))
    with pytest.raises(ValueError, match="not JSON compliant"):
        atomic.write_json(path, {"bad": float("nan")})
    np.testing.assert_array_equal(np.load(path), np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["a.npy"]
