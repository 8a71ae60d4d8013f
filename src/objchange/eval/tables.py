"""Plain-text tables of metrics for the terminal."""

from __future__ import annotations

from collections.abc import Mapping

from objchange.eval.protocol import METRIC_NAMES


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


#: The paper's Table I grouping of methods.
STRATEGIES: dict[str, str] = {
    "hybrid": "Object feature-based", "supervised": "Object feature-based",
    "unsupervised": "Object feature-based", "pointwise": "Object feature-based",
    "sift": "Keypoint feature-based", "opponentsift": "Keypoint feature-based",
    "huesift": "Keypoint feature-based",
}
METHOD_LABELS: dict[str, str] = {
    "hybrid": "Proposed (H)", "supervised": "Supervised (S)", "unsupervised": "Unsupervised (US)",
    "pointwise": "Point-wise", "sift": "sift", "opponentsift": "opponentsift",
    "huesift": "huesift",
}


def table_one(methods: Mapping[str, Mapping[str, object]]) -> str:
    """The paper's Table I layout (strategy, method, mAP %) plus mAP@10/20/50/100."""
    rows = []
    last = None
    for name, m in methods.items():
        strategy = STRATEGIES.get(name, "Other")
        rows.append([strategy if strategy != last else "", METHOD_LABELS.get(name, name),
                     *(_percent(m.get(n)) for n in METRIC_NAMES)])
        last = strategy
    header = ["Strategy", "Method", *METRIC_NAMES]
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    lines = ["  ".join(c.ljust(widths[k]) if k < 2 else c.rjust(widths[k])
                       for k, c in enumerate(r)) for r in [header, *rows]]
    return "\n".join([lines[0], "-" * len(lines[0]), *lines[1:]])
