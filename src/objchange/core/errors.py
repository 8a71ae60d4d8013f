"""The errors objchange raises on purpose: one base class and a kind per cause.

Library messages name the library's parameters (``long_side``, ``store``, ``method``), never a
command-line flag or a shell command; :mod:`objchange.cli` maps each kind to a flag, a file and
an exit code. Every kind also derives from the built-in exception Python code would expect
(``ValueError`` for a bad value, ``OSError`` for a full disk), so ``except ValueError`` keeps
working.

- :class:`InputError`: an argument or input file has a bad value (``parameter`` names it);
  :class:`InputFileMissing` when the file does not exist (also a ``FileNotFoundError``).
- :class:`StoreError`: the reference store cannot be used (damaged, another schema, read-only).
- :class:`ModelError`: a model file is missing, damaged or does not fit.
- :class:`DiskFullError`: no space left while writing; what was written before stays whole.

Each has ``parameter`` (the library's name of the argument at fault, or None) and ``message``
(the text after it): ``str(error)`` is ``"<parameter>: <message>"``, or the message alone.
"""

from __future__ import annotations

from typing import Any


class ObjchangeError(Exception):
    """Base of every error objchange raises on purpose (see the module docstring)."""

    def __init__(self, message: str, *, parameter: str | None = None) -> None:
        super().__init__(message if parameter is None else f"{parameter}: {message}")
        self.parameter = parameter
        self.message = message

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled whole (``args``, ``parameter``, ``message``), e.g. from a worker process."""
        return type(self), (self.message,), {**self.__dict__, "args": self.args}


class InputError(ObjchangeError, ValueError):
    """A bad argument or input value: ``str(error)`` is ``"<parameter>: <message>"``.

    Args:
        parameter: the library's name of the argument (e.g. ``"long_side"``, ``"reference"``).
        message: what was expected and what was given (e.g. ``"expected > 0, got -3"``).
    """

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(message, parameter=parameter)

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.parameter, self.message), {**self.__dict__, "args": self.args}


class InputFileMissing(InputError, FileNotFoundError):
    """An input file or folder (named by ``parameter``) does not exist."""


class StoreError(ObjchangeError, ValueError):
    """The reference store cannot be used as asked: ``str(error)`` is ``"store: <message>"``
    (``parameter`` is ``"store"`` unless given); the message names the file and says why."""

    def __init__(self, message: str, *, parameter: str = "store") -> None:
        super().__init__(message, parameter=parameter)


class ModelError(ObjchangeError, ValueError):
    """A model file is missing, damaged or does not fit its component (``parameter``, when
    given, names the argument that chose the file)."""


class DiskFullError(ObjchangeError, OSError):
    """No space left on the device while writing: an ``OSError(errno, message)`` whose
    ``errno`` is ENOSPC or EDQUOT; ``parameter``, when given, names the output's argument.

    Args:
        errno: the operating system's error number.
        message: what could not be written and what was kept (also ``strerror``).
        parameter: the library's name of the output (e.g. ``"store"``), or None.
    """

    def __init__(self, errno: int, message: str, *, parameter: str | None = None) -> None:
        OSError.__init__(self, errno, message)
        self.parameter = parameter
        self.message = message

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.errno, self.message), {**self.__dict__, "args": self.args}
