"""The one registry of change-detection methods (:data:`METHODS`, a
:class:`objchange.core.registry.Registry`).

A method is one module in this package that calls :func:`register` with a :class:`Method`: its
name, label (Table I), description, strategy, whether it is one of the paper's, the components it
needs from both images and its ``run``. Modules are found on first use of the registry (every
module here whose name does not start with ``_``, except this one and ``options``), so adding a
method is adding one module. Exactly one registered method is the default.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.components.config import ComponentConfig
from objchange.core.boxes import Boxes
from objchange.core.grid import CELL_SIZE, Grid, grid_shape_for
from objchange.core.prepare import PreparedImage
from objchange.core.registry import Registry
from objchange.methods.options import LocOptions

T = TypeVar("T")


@dataclass(frozen=True, eq=False)
class MethodOutput:
    """What a method returns, in the query's working-image pixels.

    Attributes:
        loc: (h, w) float32 LOC grid over the working image (32 px cells).
        objects: the query objects compared (proposals, cells or keypoint patches) with their
            LOC in ``data["loc"]`` ((N,) float32), in any order.
        info: JSON-ready facts about what the method did (e.g. whether an alignment was found).
    """

    loc: NDArray[np.float32]
    objects: Boxes
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if "loc" not in self.objects.data:
            raise ValueError("objects: expected a data['loc'] column with each object's LOC")


class MethodInputs:
    """The two prepared images of a pair and their components, restricted to the components the
    method declared (asking for another one is an error, so declarations cannot drift)."""

    def __init__(self, method: Method, components: ComponentSet, cache: ComponentCache,
                 reference: PreparedImage, query: PreparedImage) -> None:
        self.method = method
        self.reference_image = reference
        self.query_image = query
        self._components = components
        self._cache = cache
        w, h = query.working_size
        self.grid = Grid((float(w), float(h)), grid_shape_for(w, h, cell_size=CELL_SIZE))

    @property
    def config(self) -> ComponentConfig:
        """The options of the components."""
        return self._components.config

    def _declared(self, name: str, *, use: str) -> None:
        if name not in self.method.components:
            raise ValueError(f"method {self.method.name!r} {use} component {name!r}, which it "
                             f"does not declare (it declares {list(self.method.components)})")

    def _get(self, image: PreparedImage, name: str, *, persist: bool) -> Any:
        self._declared(name, use="asked for")
        return self._cache.get(image, self._components[name], persist=persist)

    def query(self, name: str) -> Any:
        """Component ``name`` of the query image (the online side: read from the store when
        there, else computed and not stored)."""
        return self._get(self.query_image, name, persist=False)

    def reference(self, name: str) -> Any:
        """Component ``name`` of the reference image (computed ones are stored)."""
        return self._get(self.reference_image, name, persist=True)

    def remember(self, of: Literal["reference", "pair"], components: tuple[str, ...],
                 what: Hashable, compute: Callable[[], T]) -> T:
        """A value derived from ``components`` of the reference (``of="reference"``) or of both
        images (``"pair"``), computed once per cache (:meth:`ComponentCache.remember`): the
        methods of a pair and the queries of a detector share it. ``what`` names the derivation
        and the options it depends on."""
        for name in components:
            self._declared(name, use="derives from")
        images = ((self.reference_image,) if of == "reference"
                  else (self.reference_image, self.query_image))
        return self._cache.remember(images, [self._components[n] for n in components], what,
                                    compute)


RunMethod = Callable[[MethodInputs, LocOptions], MethodOutput]


@dataclass(frozen=True)
class Method:
    """A registered change-detection method (see the module docstring).

    ``rank`` orders listings and Table I (the paper's seven first, in the paper's order).
    """

    name: str
    label: str
    description: str
    strategy: str
    paper: bool
    components: tuple[str, ...]
    run: RunMethod
    rank: int
    default: bool = False

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "label": self.label, "description": self.description,
                "strategy": self.strategy, "components": list(self.components),
                "paper": self.paper, "default": self.default}


#: Every method, listed by rank; its modules load on first lookup.
METHODS: Registry[Method] = Registry("method", package="objchange.methods",
                                     skip=frozenset({"registry", "options"}),
                                     order=lambda m: (m.rank, m.name))


def register(method: Method) -> Method:
    """Add ``method`` to the registry under its name (called once by its module)."""
    return METHODS.register(method.name, method)


def all_methods() -> tuple[Method, ...]:
    """Every registered method, by rank.

    Raises:
        RuntimeError: not exactly one of them is the default.
    """
    methods = tuple(method for _, method in METHODS.items())
    defaults = [m.name for m in methods if m.default]
    if len(defaults) != 1:
        raise RuntimeError(f"expected exactly one default method, got {defaults}")
    return methods


def method_names() -> tuple[str, ...]:
    """Every registered method's name, by rank."""
    return tuple(m.name for m in all_methods())


def get_method(name: str) -> Method:
    """The method called ``name``; InputError (a ValueError) listing the valid names otherwise."""
    return METHODS.get(name)


def default_method() -> Method:
    """The default method of detect, evaluate, index and demo."""
    return next(m for m in all_methods() if m.default)


def components_of(names: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The distinct components the named methods need, in order."""
    return tuple(dict.fromkeys(c for n in names for c in get_method(n).components))
