"""Shared fixtures: a seeded random generator and the read-only ../shared folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """../shared beside the checkout (paper, data, reference models); tests that read it fail
    loudly when it is missing rather than skipping."""
    if not SHARED.is_dir():
        raise FileNotFoundError(f"expected the shared data folder at {SHARED}")
    return SHARED


@pytest.fixture(scope="session")
def voc_dir(shared_dir: Path) -> Path:
    """The reference BING models trained on VOC 2007 (OpenCV's files)."""
    return shared_dir / "models" / "bing-voc2007"
