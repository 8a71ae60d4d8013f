"""Plain-text tables of metrics for the terminal (labels and strategies from the registry)."""

from __future__ import annotations

from collections.abc import Mapping

from objchange.eval.metrics import TABLE_COLUMNS, Metrics
from objchange.methods.registry import get_method, method_names


def percent(value: float | None) -> str:
    """``value`` (a fraction) in percent with one decimal; "-" when undefined."""
    return "-" if value is None else f"{100.0 * value:.1f}"


def metrics_table(methods: Mapping[str, Metrics]) -> str:
    """One row per method: mAP, mAP@10/20/50/100, pixel F1 and F1/img in percent ("-" where
    undefined)."""
    width = max([len("method"), *(len(m) for m in methods)])
    header = "  ".join([f"{'method':<{width}}", *(f"{n:>7}" for n in TABLE_COLUMNS)])
    rows = [
        "  ".join([f"{name:<{width}}", *(f"{percent(v):>7}" for v in m.table_row().values())])
        for name, m in methods.items()
    ]
    return "\n".join([header, "-" * len(header), *rows])


def label_and_strategy(name: str) -> tuple[str, str]:
    """A method's Table I label and strategy; a name the registry does not know (scored
    predictions of another tool) is its own label, strategy "Other"."""
    if name not in method_names():
        return name, "Other"
    method = get_method(name)
    return method.label, method.strategy


def table_one(methods: Mapping[str, Metrics]) -> str:
    """The paper's Table I layout (strategy, method, mAP %) plus mAP@10/20/50/100 and the
    pixel-level F1 and F1/img."""
    rows = []
    last = None
    for name, m in methods.items():
        label, strategy = label_and_strategy(name)
        rows.append([strategy if strategy != last else "", label,
                     *(percent(v) for v in m.table_row().values())])
        last = strategy
    header = ["Strategy", "Method", *TABLE_COLUMNS]
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    lines = ["  ".join(c.ljust(widths[k]) if k < 2 else c.rjust(widths[k])
                       for k, c in enumerate(r)) for r in [header, *rows]]
    return "\n".join([lines[0], "-" * len(lines[0]), *lines[1:]])
