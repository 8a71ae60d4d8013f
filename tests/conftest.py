"""Shared fixtures (a seeded random generator, the read-only ../shared folder), the test layers'
markers and the guard that keeps them honest.

Two markers split the suite (registered in pyproject.toml):

- ``models``: the test needs the installed model files: it loads a real model (VGG-16, YOLO,
  BING, EfficientNet), reads one, or runs a command that does. Set here for every test that uses
  the ``real_models`` fixture (a fixture that builds a model requests it) or ``voc_dir``, or is
  ``slow``, and explicitly (``pytestmark``, a decorator) elsewhere.
- ``shared``: the test reads ``../shared``. Set here for every test that uses the ``shared_dir``
  fixture (directly or through another fixture) or whose module imports :data:`SHARED`.

The fast layer is ``pytest -m "not models and not shared"``; ``.ci/run`` runs everything. The
guard enforces the markers in every run: a test without ``models`` that finds a packaged model
file or opens one (the model packages, the packaged BING model, the converted-weights cache,
``../shared/models``) fails, and so does a test without ``shared`` that opens or lists
anything under ``../shared``.
Child processes inherit environment variables that point every model file at a path that does not
exist, so a child of an unmarked test cannot load VGG-16, YOLO or EfficientNet either.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared"
MODELS_MARK = "models"
SHARED_MARK = "shared"
#: Fixtures whose users read ../shared.
SHARED_FIXTURES = frozenset({"shared_dir"})
#: Fixtures whose users load real models (voc_dir: the reference BING models in ../shared).
MODEL_FIXTURES = frozenset({"real_models", "voc_dir"})
#: Where model files point for a test without the ``models`` marker (it never exists).
NO_MODELS = Path("/nonexistent/objchange-test-without-the-models-marker")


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


@pytest.fixture(scope="session")
def real_models() -> None:
    """Requested by a fixture that builds a real model (a detector, a network): every test that
    uses that fixture is marked ``models``."""


def _imports_shared(module: Any) -> bool:
    return any(isinstance(v, Path) and v == SHARED for v in vars(module).values())


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark ``shared`` and ``models`` where they follow from a test's fixtures, module or
    ``slow`` marker (before ``-m`` selects)."""
    for item in items:
        fixtures = set(getattr(item, "fixturenames", ()))
        module = getattr(item, "module", None)
        if fixtures & SHARED_FIXTURES or (module is not None and _imports_shared(module)):
            item.add_marker(SHARED_MARK)
        if fixtures & MODEL_FIXTURES or item.get_closest_marker("slow") is not None:
            item.add_marker(MODELS_MARK)


class LayerGuard:
    """What the running test may not touch, and what it touched anyway."""

    def __init__(self) -> None:
        self.forbid_models = False
        self.forbid_shared = False
        self.model_roots: tuple[str, ...] = ()
        self.shared_root = os.path.realpath(SHARED)
        self.found: list[str] = []

    def start(self) -> None:
        """Find the model files' folders (from the real environment, before any test)."""
        from objchange.components.bing.model import packaged_model_dir
        from objchange.components.weights_cache import cache_folder
        from objchange.io import weights

        roots = {weights.model_packages_dir(), packaged_model_dir(), cache_folder(),
                 SHARED / "models"}
        for entry in weights.REGISTRY:
            roots.update(weights.package_dirs(entry.package))
        self.model_roots = tuple(os.path.realpath(r) for r in roots)
        original = weights.packaged_path

        def guarded_packaged_path(entry: Any, **kwargs: Any) -> Path:
            found: Path = original(entry, **kwargs)
            if entry in weights.REGISTRY:
                self.check_model_lookup(f"{entry.model} {entry.kind} at {found}")
            return found

        weights.packaged_path = guarded_packaged_path  # type: ignore[assignment]

    def violation(self, what: str) -> None:
        self.found.append(what)
        raise LayerViolation(what)

    def check_model_lookup(self, what: str) -> None:
        if self.forbid_models:
            self.violation(f"found the packaged model file ({what}) without the "
                           f"'{MODELS_MARK}' marker")

    def audit(self, event: str, args: tuple[Any, ...]) -> None:
        if not (self.forbid_models or self.forbid_shared):
            return
        if event == "open" or event in ("os.listdir", "os.scandir"):
            target = args[0] if args else None
            if target is None or isinstance(target, int):
                return
            path = os.path.realpath(os.fsdecode(target))
            if self.forbid_shared and _inside(path, (self.shared_root,)):
                self.violation(f"read {path} without the '{SHARED_MARK}' marker")
            if self.forbid_models and event == "open" and _inside(path, self.model_roots):
                self.violation(f"opened the model file {path} without the '{MODELS_MARK}' "
                               f"marker")

    def take(self) -> list[str]:
        found, self.found = self.found, []
        return found


class LayerViolation(RuntimeError):
    """A test touched what its markers say it does not (see the module docstring)."""


def _inside(path: str, roots: tuple[str, ...]) -> bool:
    return any(path == r or path.startswith(r + os.sep) for r in roots)


GUARD = LayerGuard()


def pytest_configure(config: pytest.Config) -> None:
    GUARD.start()
    sys.addaudithook(GUARD.audit)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[Any]:
    """Guard the test's set-up, call and teardown by its markers."""
    from objchange.io.weights import REGISTRY

    GUARD.forbid_models = item.get_closest_marker(MODELS_MARK) is None
    GUARD.forbid_shared = item.get_closest_marker(SHARED_MARK) is None
    saved = {e.env_var: os.environ.get(e.env_var) for e in REGISTRY}
    if GUARD.forbid_models:
        os.environ.update({var: str(NO_MODELS / var) for var in saved})
    try:
        return (yield)
    finally:
        GUARD.forbid_models = GUARD.forbid_shared = False
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item,
                              call: pytest.CallInfo[None]) -> Generator[None, Any, Any]:
    """Fail the phase in which the test touched what its markers forbid (even if it caught the
    error)."""
    report = yield
    found = GUARD.take()
    if found:
        report.outcome = "failed"
        report.longrepr = (f"{item.nodeid}: the test layers' guard (tests/conftest.py): "
                           + "; ".join(dict.fromkeys(found)))
    return report
