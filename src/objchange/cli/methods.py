"""``objchange methods``: every registered change-detection method."""

from __future__ import annotations

import argparse
import json
import textwrap
from typing import Any

from objchange.methods.registry import all_methods

#: Width of the plain-text listing (descriptions are wrapped to it, never inside a word).
WIDTH = 100


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "methods", help="list the change-detection methods",
        description="Every registered method: name, label, strategy, components, whether it is "
        "one of the paper's, and which one is the default.")
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    methods = all_methods()
    if args.json:
        print(json.dumps({"methods": [m.to_json() for m in methods]}, indent=2))
        return 0
    width = max(len(m.name) for m in methods)
    for m in methods:
        flags = ", ".join(f for f, on in (("default", m.default), ("paper", m.paper)) if on)
        print(f"{m.name:<{width}}  {m.label} [{', '.join(m.components)}]"
              f"{f' ({flags})' if flags else ''}")
        indent = " " * (width + 2)
        print(textwrap.fill(m.description, WIDTH, initial_indent=indent, subsequent_indent=indent,
                            break_on_hyphens=False, break_long_words=False))
    return 0
