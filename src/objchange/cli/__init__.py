"""Command-line interface: ``objchange COMMAND ...``; one module per command in this package.

Each command module defines ``register(subparsers)`` (adds its parser, with ``func=run``) and
``run(args) -> int``; nothing deep inside calls ``sys.exit``. Exit codes: 0 done; 1 a failure
the command reports (e.g. ``models`` with a damaged file); 2 bad input (an input, store or model
error, ValueError, TypeError, FileNotFoundError: one line on stderr); 3 no space left on the
device (one line; what was stored or written before stays whole); 130 interrupted. Warnings (a
read-only store, a damaged store entry recomputed) are one ``objchange COMMAND: warning: ...``
line on stderr each. Messages name the flag a library parameter came from
(:mod:`objchange.cli.errors`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Sequence
from typing import TextIO

from objchange import __version__
from objchange.cli.errors import (
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_NO_SPACE,
    EXIT_OK,
    EXIT_USAGE,
    command_parser,
    describe,
    describe_warning,
    exit_code,
    flags_of,
)
from objchange.io.store import StoreWarning

__all__ = ["COMMANDS", "EXIT_FAILURE", "EXIT_INTERRUPTED", "EXIT_NO_SPACE", "EXIT_OK", "EXIT_USAGE",
           "build_parser", "main"]

# Command modules, in the order ``objchange --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "demo", "detect", "index", "drive", "evaluate", "methods", "models", "proposals", "dataset",
    "bing", "synth",
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = argparse.ArgumentParser(
        prog="objchange",
        description="Object-level change detection between a query and a reference image.",
    )
    parser.add_argument("--version", action="version", version=f"objchange {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"objchange.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    prefix = f"objchange {args.command}"
    flags = flags_of(command_parser(parser, args.command))

    def show_warning(message: Warning | str, category: type[Warning], filename: str,
                     lineno: int, file: TextIO | None = None, line: str | None = None) -> None:
        print(f"{prefix}: warning: {describe_warning(message, flags)}",
              file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show_warning
            warnings.simplefilter("always", StoreWarning)
            code: int = args.func(args)
    except BrokenPipeError:
        # The reader went away (e.g. piped into head): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except Exception as exc:
        failed = exit_code(exc)
        if failed is None:
            raise
        print(f"{prefix}: error: {describe(exc, flags)}", file=sys.stderr)
        return failed
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code
