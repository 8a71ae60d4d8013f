"""The errors objchange raises on purpose: one base class and a kind per cause.

Library messages name the library's parameters (``long_side``, ``store``, ``method``), never a
command-line flag; :mod:`objchange.cli` maps each kind to a flag, a file and an exit code. Every
kind also derives from the built-in exception Python code would expect (``ValueError`` for a bad
value, ``OSError`` for a full disk), so ``except ValueError`` keeps working.

- :class:`InputError`: an argument or input file has a bad value (``parameter`` names it).
- :class:`StoreError`: the reference store cannot be used (damaged, another schema, read-only).
- :class:`ModelError`: a model file is missing, damaged or does not fit.
- :class:`DiskFullError`: no space left while writing; what was written before stays whole.
"""

from __future__ import annotations


class ObjchangeError(Exception):
    """Base of every error objchange raises on purpose."""


class InputError(ObjchangeError, ValueError):
    """A bad argument or input value: ``str(error)`` is ``"<parameter>: <message>"``.

    Args:
        parameter: the library's name of the argument (e.g. ``"long_side"``, ``"reference"``).
        message: what was expected and what was given (e.g. ``"expected > 0, got -3"``).
    """

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(f"{parameter}: {message}")
        self.parameter = parameter
        self.message = message


class StoreError(ObjchangeError, ValueError):
    """The reference store cannot be used as asked (the message says why and names the file)."""


class ModelError(ObjchangeError, ValueError):
    """A model file is missing, damaged or does not fit its component."""


class DiskFullError(ObjchangeError, OSError):
    """No space left on the device while writing (``errno`` is ENOSPC or EDQUOT)."""
