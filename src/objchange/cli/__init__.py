"""Command-line interface: ``objchange COMMAND ...``; one module per command in this package.

Each command module defines ``register(subparsers)`` (adds its parser, with ``func=run``) and
``run(args) -> int``. Input errors (ValueError, TypeError, FileNotFoundError) end with exit code 2
and one line on stderr; nothing deep inside calls ``sys.exit``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from objchange import __version__

# Command modules, in the order ``objchange --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "demo", "detect", "index", "evaluate", "methods", "models", "proposals", "dataset", "bing",
    "synth",
)

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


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
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"objchange {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        # The reader went away (e.g. piped into head): stop quietly, as Unix tools do.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        print(f"objchange {args.command}: interrupted", file=sys.stderr)
        return 130
    return code
