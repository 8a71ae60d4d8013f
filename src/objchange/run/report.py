"""The experiment's report: ``pr_curves.png`` (the paper's Fig. 6) and ``report.html`` (Table I,
the plot, and every pair's APs, each method's alignment and change objects and, unless the run
drew none, its query, reference, ground truth and per-method overlays at their own size, best and
worst pairs first, like Fig. 5)."""

from __future__ import annotations

import html
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

from objchange.eval.metrics import TABLE_COLUMNS, Metrics
from objchange.eval.protocol import RECALL_LEVELS
from objchange.eval.tables import label_and_strategy, percent
from objchange.io import atomic
from objchange.io.jsonfile import read_json
from objchange.io.manifest import Manifest, Pair
from objchange.render.changes_list import changes_html, changes_or_none
from objchange.render.chart import Series, line_chart_png
from objchange.render.info import alignment_line
from objchange.run.spec import PAIR_INFO

if TYPE_CHECKING:
    from objchange.run.spec import ExperimentSpec

#: Pairs shown in each of the "best" and "worst" sections.
SHOWCASE = 5


def pr_curves_png(metrics: Mapping[str, Metrics]) -> bytes:
    """PNG of mAP@X%recall against X (10, 20, 50, 100) for each method."""
    series = [Series(label_and_strategy(name)[0],
                     tuple(None if v is None else 100 * v
                           for v in (m.mean_ap_at[x] for x in RECALL_LEVELS)))
              for name, m in metrics.items()]
    return line_chart_png(RECALL_LEVELS, [s for s in series if any(v is not None for v in s.ys)],
                          x_label="X [% recall]", y_label="mAP@X%recall [%]",
                          title="mAP@X%recall of each method")


def _percent(value: float | None) -> str:
    return html.escape(percent(value))


def _img(src: str, title: str) -> str:
    return (f'<figure><img src="{html.escape(src)}" alt="{html.escape(title)}" '
            f'loading="lazy"><figcaption>{html.escape(title)}</figcaption></figure>')


def _pair_info(spec: ExperimentSpec, pair: Pair) -> dict[str, Any]:
    """The pair's info file (``{method: result info}``); empty when it is missing (an older
    run)."""
    path = spec.picture_path(pair, PAIR_INFO)
    if not path.is_file():
        return {}
    info = read_json(path, name=f"pair {pair.id!r} info")
    return info if isinstance(info, dict) else {}


def _did_html(info: Mapping[str, Any], methods: list[str], labels: Mapping[str, str]) -> str:
    """Per method: the alignment it used and its change objects (where the info has them)."""
    parts = []
    for m in methods:
        entry = info.get(m)
        entry = entry if isinstance(entry, dict) else {}
        line = alignment_line(entry)
        if line is not None:
            parts.append(f"<p>{html.escape(labels[m])}: {html.escape(line)}</p>")
        changes = changes_or_none(entry.get("changes"))
        if changes is not None:
            parts.append(changes_html(changes, title=labels[m]))
    return "".join(parts)


def report_html(spec: ExperimentSpec, manifest: Manifest,
                metrics: Mapping[str, Metrics]) -> str:
    """The HTML text of the report (pictures referenced relative to ``spec.out``)."""
    methods = list(spec.methods)
    first = methods[0]
    per_pair = metrics[first].per_pair
    scored = sorted((p for p in manifest.pairs if per_pair.get(p.id) is not None),
                    key=lambda p: (-(per_pair[p.id] or 0.0), p.id))
    best = scored[:SHOWCASE]
    worst = scored[max(SHOWCASE, len(scored) - SHOWCASE):][::-1]
    shown = {p.id for p in best + worst}
    rest = [p for p in manifest.pairs if p.id not in shown]
    head = "".join(f"<th>{html.escape(n)}</th>" for n in TABLE_COLUMNS)
    labels = {m: label_and_strategy(m) for m in methods}
    rows = "".join(
        f"<tr><td>{html.escape(labels[m][1])}</td><td>{html.escape(labels[m][0])}</td>"
        + "".join(f"<td>{_percent(v)}</td>" for v in metrics[m].table_row().values()) + "</tr>"
        for m in methods
    )

    def pair_block(pair: Pair) -> str:
        folder = spec.picture_path(pair, "panel.jpg").parent.relative_to(spec.out)
        base = quote(folder.as_posix()) + "/"
        aps = ", ".join(
            f"{labels[m][0]} {_percent(metrics[m].per_pair.get(pair.id))}"
            for m in methods)
        figures = []
        if spec.pictures:
            figures += [_img(base + "panel.jpg", f"reference | query | {labels[methods[0]][0]}"),
                        _img(base + "truth.jpg", "ground truth (boxes over the query)")]
            figures += [_img(base + f"{m}.jpg", labels[m][0]) for m in methods[1:]]
        did = _did_html(_pair_info(spec, pair), methods, {m: labels[m][0] for m in methods})
        return (f'<section class="pair"><h3>{html.escape(pair.id)}</h3>'
                f"<p>AP: {aps}</p>{did}<div class=\"row\">{''.join(figures)}</div></section>")

    sections = [("Best pairs", best), ("Worst pairs", worst), ("All other pairs", rest)]
    body = "".join(
        f"<h2>{title} (by {html.escape(labels[first][0])} AP)</h2>"
        + "".join(pair_block(p) for p in pairs)
        for title, pairs in sections if pairs
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>objchange report</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }}
table {{ border-collapse: collapse; }} td, th {{ border: 1px solid #bbb; padding: 3px 8px; }}
td:nth-child(n+3) {{ text-align: right; }}
.row {{ display: flex; flex-wrap: wrap; gap: 6px; }}
figure {{ margin: 0; max-width: 100%; }} figure img {{ max-width: 100%; display: block; }}
figcaption {{ font-size: 13px; text-align: center; }}
.changes p {{ margin: 0.3em 0; }} .changes ul {{ margin: 0 0 0.5em; }}
</style></head><body>
<h1>objchange: object-level change detection</h1>
<p>{len(manifest)} pairs from {html.escape(str(manifest.path))}. mAP in % (11-point interpolated
AP per query image, mean over images with a change cell). F1: pixel-level F1 in % over all pairs
at the one threshold that maximises it (each pixel's value in the method's pixel-level map, its
LOC grid refined along the query's edges, where it has one, else its cell's LOC; don't-care
pixels skipped); F1/img: the mean of each image's best F1.</p>
<table><tr><th>Strategy</th><th>Method</th>{head}</tr>{rows}</table>
<p><img src="pr_curves.png" alt="mAP@X%recall per method"></p>
{body}
</body></html>
"""


def write_report(spec: ExperimentSpec, manifest: Manifest,
                 metrics: Mapping[str, Metrics]) -> dict[str, Path]:
    """Write ``pr_curves.png`` and ``report.html`` atomically into ``spec.out``."""
    png = atomic.write_bytes(spec.out / "pr_curves.png", pr_curves_png(metrics))
    page = atomic.write_text(spec.out / "report.html", report_html(spec, manifest, metrics))
    return {"pr_curves.png": png, "report.html": page}
