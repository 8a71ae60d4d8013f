"""Component values of images, computed once: memory, then the reference store, then compute.

Each value is keyed by the image's content (:attr:`PreparedImage.key`, a hash of its decoded
pixels) and the component's fingerprint digest (:func:`component_fingerprint`), so a changed model
or option never serves stale values. The cache knows no model: it only calls the
:class:`objchange.components.base.Component` interface.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Hashable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

from objchange.components.base import Component, ComponentSet
from objchange.core.prepare import PreparedImage
from objchange.core.timings import TimingLog, TimingLogs
from objchange.io.store import DamagedEntryError, ReferenceStore, StoreWarning, fingerprint

T = TypeVar("T")

#: Part of every fingerprint: bump it when a component's values or serialisation change, so the
#: entries of older stores are ignored (never served as current).
FINGERPRINT_VERSION = 3


def component_fingerprint(component: Component[Any], *, long_side: int) -> str:
    """The digest of everything that determines ``component``'s values at ``long_side``."""
    return fingerprint({"component": component.name, "long_side": long_side,
                        "version": FINGERPRINT_VERSION, **component.fingerprint()})


class ComponentCache:
    """Values of components per image: in memory, in the optional store, else computed (and
    stored). ``components`` is the component set whose values it keeps; its configuration's
    ``long_side`` (:attr:`long_side`) is the working size the prepared images are made with.

    Inside :meth:`timed`, every value computed or read from the store is logged (image key, the
    component's stage, seconds; memory hits cost nothing and are not logged).
    Values derived from components (:meth:`remember`) are kept beside them, in memory only.
    """

    def __init__(self, components: ComponentSet, store: ReferenceStore | None = None) -> None:
        self.components = components
        self.store = store
        self._memory: dict[tuple[str, str], Any] = {}
        self._derived: dict[tuple[tuple[str, ...], tuple[str, ...], Hashable], Any] = {}
        self._digests: dict[int, str] = {}
        self._timings = TimingLogs()

    @contextmanager
    def timed(self) -> Iterator[TimingLog]:
        """A timing log of what this cache spends until the ``with`` block ends (scopes nest:
        each open one sees every entry)."""
        with self._timings.scope() as log:
            yield log

    def _record(self, image: PreparedImage, component: Component[Any], seconds: float) -> None:
        self._timings.record(image.key, component.stage, seconds)

    @property
    def long_side(self) -> int:
        """The working size's longer side (the component set's configuration's)."""
        return self.components.config.long_side

    def digest(self, component: Component[Any]) -> str:
        """``component``'s fingerprint digest at this cache's working size (computed once)."""
        ident = id(component)
        if ident not in self._digests:
            self._digests[ident] = component_fingerprint(component, long_side=self.long_side)
        return self._digests[ident]

    def key(self, image: PreparedImage, component: Component[Any]) -> tuple[str, str]:
        """(image hash, fingerprint digest) of ``component``'s value for ``image``."""
        return image.key, self.digest(component)

    def add(self, image: PreparedImage, component: Component[Any], arrays: dict[str, Any], *,
            seconds: float = 0.0) -> None:
        """Keep ``component``'s value for ``image`` given as its arrays (``to_arrays``; e.g. read
        from a store by the process that owns it, ``seconds`` being that read's time, logged
        with the decoding's)."""
        start = time.perf_counter()
        self._memory[self.key(image, component)] = component.from_arrays(arrays)
        self._record(image, component, seconds + time.perf_counter() - start)

    def get(self, image: PreparedImage, component: Component[T], *, persist: bool = True) -> T:
        """``component``'s value for ``image``: from memory, the store, or computed (and stored,
        unless ``persist`` is False: e.g. a query image, that is no reference; a damaged store
        entry is recomputed and replaced, with a :class:`StoreWarning`)."""
        key = self.key(image, component)
        if key in self._memory:
            value: T = self._memory[key]
            return value
        start = time.perf_counter()
        arrays, damaged = self._stored(key, component)
        if arrays is None:
            value = self._compute(image, component, replace=damaged, persist=persist)[0]
        else:
            value = component.from_arrays(arrays)
        self._memory[key] = value
        self._record(image, component, time.perf_counter() - start)
        return value

    def ensure(self, image: PreparedImage, components: list[Component[Any]]) -> int:
        """Compute each of ``components`` of ``image`` that is neither in memory nor intact in
        the store, and store it; returns how many entries this call added to the store (how
        many it computed when there is no store). Entries another process stored meanwhile,
        and those a read-only store cannot take, are not counted."""
        return self.ensure_many([image], components)

    def ensure_many(self, images: Sequence[PreparedImage], components: list[Component[Any]]
                    ) -> int:
        """:meth:`ensure` for many images: each component computes the images whose value is
        neither in memory nor intact in the store in one :meth:`Component.compute_many` call
        (a CNN batch); each image's logged time is an equal share of the batch's."""
        added = 0
        distinct = list(dict((im.key, im) for im in images).values())
        for component in components:
            todo: list[tuple[PreparedImage, bool]] = []  # (image, its stored entry is damaged)
            for image in distinct:
                key = self.key(image, component)
                if key in self._memory:
                    continue
                damaged = False
                if self.store is not None and key in self.store:
                    arrays, damaged = self._stored(key, component)
                    if arrays is not None:
                        continue
                todo.append((image, damaged))
            if not todo:
                continue
            start = time.perf_counter()
            values = component.compute_many([image for image, _ in todo])
            for (image, damaged), value in zip(todo, values, strict=True):
                key = self.key(image, component)
                self._memory[key] = value
                if self.store is None:
                    added += 1
                else:
                    added += self.store.put(*key, component.to_arrays(value), replace=damaged)
            share = (time.perf_counter() - start) / len(todo)
            for image, _ in todo:
                self._record(image, component, share)
        return added

    def _stored(self, key: tuple[str, str], component: Component[Any]
                ) -> tuple[dict[str, Any] | None, bool]:
        """(arrays stored for ``key`` or None, whether the stored entry is damaged)."""
        if self.store is None:
            return None, False
        try:
            return self.store.get(*key), False
        except DamagedEntryError as exc:
            warnings.warn(f"{exc} ({component.name} of image {key[0][:12]}); recomputing and "
                          "replacing it", StoreWarning, stacklevel=3)
            return None, True

    def _compute(self, image: PreparedImage, component: Component[T], *,
                 replace: bool, persist: bool = True) -> tuple[T, bool]:
        """(``component``'s value for ``image``, whether this call stored it: never unless
        ``persist``)."""
        value = component.compute(image)
        stored = False
        if self.store is not None and persist:
            stored = self.store.put(*self.key(image, component), component.to_arrays(value),
                                    replace=replace)
        return value, stored

    def remember(self, images: Sequence[PreparedImage], components: Sequence[Component[Any]],
                 what: Hashable, compute: Callable[[], T]) -> T:
        """A value derived from ``components`` of ``images`` (e.g. a reference's selected BING
        boxes and their mean LCFs, or a pair's LOC of the query's YOLO boxes), computed by
        ``compute`` once and kept in memory (never stored) under the images' keys, the
        components' digests and ``what``, which names the derivation and every option it
        depends on; :meth:`forget` of any of the images drops it."""
        key = (tuple(image.key for image in images), tuple(self.digest(c) for c in components),
               what)
        if key not in self._derived:
            self._derived[key] = compute()
        value: T = self._derived[key]
        return value

    def __len__(self) -> int:
        """How many values (components and derived ones) are held in memory."""
        return len(self._memory) + len(self._derived)

    def forget(self, image: PreparedImage) -> None:
        """Drop ``image``'s values and those derived from them from memory (the components stay
        in the store)."""
        for key in [k for k in self._memory if k[0] == image.key]:
            del self._memory[key]
        for derived in [k for k in self._derived if image.key in k[0]]:
            del self._derived[derived]
