"""Plain-text tables of metrics for the terminal."""

from __future__ import annotations

from collections.abc import Mapping

from objchange.evaluate import METRIC_NAMES


def _percent(value: object) -> str:
    return "-" if value is None else f"{100.0 * float(value):.1f}"  # type: ignore[arg-type]


def metrics_table(methods: Mapping[str, Mapping[str, object]]) -> str:
    """One row per method: mAP and mAP@10/20/50/100 in percent ("-" where undefined)."""
    width = max([len("method"), *(len(m) for m in methods)])
    header = "  ".join([f"{'method':<{width}}", *(f"{n:>7}" for n in METRIC_NAMES)])
    rows = [
        "  ".join([f"{name:<{width}}", *(f"{_percent(m.get(n)):>7}" for n in METRIC_NAMES)])
        for name, m in methods.items()
    ]
    return "\n".join([header, "-" * len(header), *rows])
