"""``objchange models [--json]``: every model file, where it comes from and whether it is usable.

Exit code 0 when every file is ok, 1 when any is missing or corrupt (each line says why and the
command that installs it).
"""

from __future__ import annotations

import argparse
import json

from objchange.cli import EXIT_FAILURE, EXIT_OK


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "models",
        help="list the model files (source, size, sha256, ok/missing/corrupt)",
        description="List every model file: where it was found (option, environment variable "
                    "or installed package), its size and sha256, and whether it is ok.",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from objchange.weights import report_all

    reports = report_all()
    if args.json:
        rows = [
            {
                "model": r.model, "kind": r.kind, "file": None if r.path is None else str(r.path),
                "size": r.size, "sha256": r.sha256, "pinned_sha256": r.pinned_sha256,
                "source": r.source, "status": r.status, "message": r.message,
            }
            for r in reports
        ]
        print(json.dumps({"models": rows}, indent=2))
    else:
        header = ("model", "kind", "status", "source", "size", "sha256", "file")
        table = [header] + [
            (r.model, r.kind, r.status, r.source, "-" if r.size is None else str(r.size),
             "-" if r.sha256 is None else r.sha256[:16], "-" if r.path is None else str(r.path))
            for r in reports
        ]
        widths = [max(len(row[i]) for row in table) for i in range(len(header) - 1)]
        for row in table:
            print("  ".join(c.ljust(w) for c, w in zip(row[:-1], widths, strict=True))
                  + "  " + row[-1])
        for r in reports:
            if r.status != "ok":
                print(f"\n{r.model} {r.kind} {r.status}: {r.message}")
    return EXIT_OK if all(r.status == "ok" for r in reports) else EXIT_FAILURE
