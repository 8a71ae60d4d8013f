"""What every component's options class is made of: fields with a help line and a library
parameter name, and the checks that raise :class:`objchange.core.errors.InputError`.

An options class is a frozen dataclass whose fields are made with :func:`option` and whose
``__post_init__`` checks every field. Each field's *parameter* is the name the library's errors
and :meth:`objchange.components.config.ComponentConfig.from_flat` use: the class's ``prefix``
and the field's name (``yolo_`` + ``confidence``), or the name the field gives itself.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, get_type_hints

from objchange.core.errors import InputError


def option(default: Any, help: str, *, parameter: str | None = None) -> Any:
    """A field of an options class: its ``default``, a one-line ``help`` (what the value means,
    without the default) and, where it is not the class's prefix + the field's name, its
    library ``parameter``."""
    return field(default=default, metadata={"help": help, "parameter": parameter})


@dataclass(frozen=True)
class OptionField:
    """One field of an options class: its ``name`` in the class, its library ``parameter``,
    ``default``, ``help`` and resolved type ``hint`` (e.g. ``Literal["auto", "cpu"]``)."""

    name: str
    parameter: str
    default: Any
    help: str
    hint: Any


def option_fields(cls: type[Any]) -> tuple[OptionField, ...]:
    """The :func:`option` fields of the options dataclass ``cls``, in order."""
    if cls not in _FIELDS:
        prefix: str = getattr(cls, "prefix", "")
        hints = get_type_hints(cls)
        _FIELDS[cls] = tuple(
            OptionField(f.name, f.metadata.get("parameter") or prefix + f.name, f.default,
                        f.metadata["help"], hints[f.name])
            for f in fields(cls) if "help" in f.metadata)
    return _FIELDS[cls]


_FIELDS: dict[type[Any], tuple[OptionField, ...]] = {}


def parameter_of(options: Any, name: str) -> str:
    """The library parameter of field ``name`` of the options dataclass ``options``."""
    return next(f.parameter for f in option_fields(type(options)) if f.name == name)


def shown(value: Any) -> str:
    """``value`` as an error message shows it: numbers as ``%g``, others as ``repr``."""
    if is_number(value):
        return f"{value:g}"
    return repr(value)


def is_number(value: Any) -> bool:
    """Whether ``value`` is an int or a float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def check(options: Any, name: str, ok: bool, expected: str) -> None:
    """InputError ``"<parameter>: expected <expected>, got <value>"`` for field ``name`` of
    ``options`` unless ``ok``."""
    if not ok:
        raise InputError(parameter_of(options, name),
                         f"expected {expected}, got {shown(getattr(options, name))}")


def check_choice(options: Any, name: str, choices: Collection[Any]) -> None:
    """Field ``name`` of ``options`` is one of ``choices``."""
    check(options, name, getattr(options, name) in choices, f"one of {list(choices)}")


def check_path(options: Any, name: str) -> None:
    """Field ``name`` of ``options`` is a path (a str or a Path) or None."""
    check(options, name, getattr(options, name) is None
          or isinstance(getattr(options, name), str | Path), "a file or folder path or None")


def check_positive(options: Any, name: str) -> None:
    """Field ``name`` of ``options`` is a finite number > 0."""
    value = getattr(options, name)
    check(options, name, is_number(value) and math.isfinite(value) and value > 0,
          "a finite number > 0")
