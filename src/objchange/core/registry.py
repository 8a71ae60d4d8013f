"""A generic registry of named plug-ins: one per plug-in kind (methods, components, proposal
sources), in the style of detectron2's / fvcore's ``Registry``.

Example::

    SOURCES: Registry[Source] = Registry("proposal source")

    @SOURCES.register("yolo")
    def yolo_source(...): ...

    SOURCES.get("yolo")      # the object; InputError naming the valid names otherwise
    SOURCES.names()          # every name, in registration order (or by ``order``)

``modules`` (optional) are imported on first lookup, so the plug-ins register themselves without
the registry importing them at start-up; ``package`` (optional) does the same for every module of
a package whose name does not start with ``_``.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar, overload

from objchange.core.errors import InputError

T = TypeVar("T")


class Registry(Generic[T]):
    """Named objects of one kind (see the module docstring).

    Args:
        kind: what the objects are, as error messages name them (e.g. ``"method"``).
        modules: modules imported on first lookup (they register the objects).
        package: a package whose public modules (names not starting with ``_``) are imported on
            first lookup; ``skip`` names modules of it that are not plug-ins.
        order: the sort key of an object in listings (default: registration order).
    """

    def __init__(self, kind: str, *, modules: tuple[str, ...] = (), package: str | None = None,
                 skip: frozenset[str] = frozenset(),
                 order: Callable[[T], Any] | None = None) -> None:
        self.kind = kind
        self._modules = modules
        self._package = package
        self._skip = skip
        self._order = order
        self._objects: dict[str, T] = {}
        self._loaded = False

    @overload
    def register(self, name: str) -> Callable[[T], T]: ...

    @overload
    def register(self, name: str, obj: T) -> T: ...

    def register(self, name: str, obj: T | None = None) -> T | Callable[[T], T]:
        """Add ``obj`` under ``name``; without ``obj``, a decorator that adds what it decorates.

        Raises:
            ValueError: ``name`` is already registered.
        """
        def add(value: T) -> T:
            if name in self._objects:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self._objects[name] = value
            return value
        return add if obj is None else add(obj)

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for module in self._modules:
            importlib.import_module(module)
        if self._package is not None:
            package = importlib.import_module(self._package)
            for info in pkgutil.iter_modules(package.__path__):
                if not info.name.startswith("_") and info.name not in self._skip:
                    importlib.import_module(f"{self._package}.{info.name}")

    def get(self, name: str) -> T:
        """The object registered as ``name``.

        Raises:
            InputError: no object of this kind is called ``name`` (the message lists the names).
        """
        self._load()
        if name not in self._objects:
            raise InputError(self.kind, f"expected one of {list(self.names())}, got {name!r}")
        return self._objects[name]

    def names(self) -> tuple[str, ...]:
        """Every registered name, in listing order (``order``, else registration order)."""
        return tuple(name for name, _ in self.items())

    def items(self) -> tuple[tuple[str, T], ...]:
        """Every (name, object), in listing order."""
        self._load()
        items = list(self._objects.items())
        if self._order is not None:
            order = self._order
            items.sort(key=lambda item: order(item[1]))
        return tuple(items)

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._objects

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())
