"""What a component is and the one registry of components (their configuration:
:mod:`objchange.components.config`).

A *component* is one kind of per-image result that methods compare: an LCF map, YOLO or BING
proposals, dense keypoints of one descriptor type. Each component module declares a class with a
``name``, a ``fingerprint`` (everything that determines its values: model files' sha256, options),
``compute`` (a prepared image -> the value, in working-image pixels), ``compute_many`` (the same
for a batch of images) and ``to_arrays`` /
``from_arrays`` (its (de)serialisation for the reference store), a ``stage`` (what its time
counts as, :mod:`objchange.core.timings`), and registers it with :func:`register_component` in
:data:`COMPONENTS`. :class:`ComponentSet` builds the registered components of a
configuration on first use; :mod:`objchange.components.cache` keeps their values.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

from numpy.typing import NDArray

from objchange.components.config import ComponentConfig
from objchange.core.prepare import PreparedImage
from objchange.core.registry import Registry

T = TypeVar("T")

#: Modules that register components (imported on first use of the registry).
COMPONENT_MODULES = ("objchange.components.lcf", "objchange.components.yolo.component",
                     "objchange.components.bing.component", "objchange.components.keypoints",
                     "objchange.components.thumbnail")


class Component(Protocol[T]):
    """One kind of per-image result (see the module docstring)."""

    @property
    def name(self) -> str: ...

    @property
    def stage(self) -> str:
        """The timing stage its time counts under (:mod:`objchange.core.timings`), e.g.
        ``"lcf"``."""
        ...

    def fingerprint(self) -> dict[str, Any]:
        """JSON-ready settings that determine the values (model file hashes, options)."""
        ...

    def compute(self, image: PreparedImage) -> T:
        """The value for ``image``, in its working-image pixels."""
        ...

    def compute_many(self, images: Sequence[PreparedImage]) -> list[T]:
        """The values for many images, in order (the CNN components batch them)."""
        ...

    def to_arrays(self, value: T) -> dict[str, NDArray[Any]]: ...

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> T: ...


ComponentFactory = Callable[[ComponentConfig], Component[Any]]
F = TypeVar("F", bound=ComponentFactory)
#: Every component's factory (called with the ComponentConfig), by name; the modules of
#: :data:`COMPONENT_MODULES` load on first lookup.
COMPONENTS: Registry[ComponentFactory] = Registry("component", modules=COMPONENT_MODULES)


def register_component(name: str) -> Callable[[F], F]:
    """Class decorator: register a component factory (called with the ComponentConfig)."""
    def decorate(factory: F) -> F:
        COMPONENTS.register(name, factory)
        return factory
    return decorate


def component_names() -> tuple[str, ...]:
    """Every registered component name."""
    return COMPONENTS.names()


class ComponentSet:
    """The components of one configuration, each built on first use (models load lazily)."""

    def __init__(self, config: ComponentConfig | None = None) -> None:
        self.config = ComponentConfig() if config is None else config
        self._built: dict[str, Component[Any]] = {}

    def __getitem__(self, name: str) -> Component[Any]:
        if name not in self._built:
            self._built[name] = COMPONENTS.get(name)(self.config)
        return self._built[name]
