"""The drive's ``index.html``: every frame ranked by change, with its reference | query | change
panel, its change objects (where its record has them), the chosen reference and why a frame was
skipped."""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any
from urllib.parse import quote

from objchange.render.changes_list import changes_html, changes_or_none


def _number(value: float | None, fmt: str) -> str:
    return "" if value is None else format(value, fmt)


def _frame_block(r: Mapping[str, Any]) -> str:
    e = html.escape
    top = r["objects"][0] if r["objects"] else None
    facts = [f"reference {e(str(r['reference']))}",
             f"distance {_number(r['distance_m'], '.2f')} m" if r["distance_m"] is not None
             else "matched by descriptor only",
             f"similarity {_number(r['similarity'], '.4f')}",
             f"max LOC {_number(r['max_loc'], '.3f')}"]
    if top is not None:
        facts.append(f"top object {e(top['label'] or top['source'])} LOC {top['loc']:.3f}")
    src = f"{quote(r['frame'])}/panel.png"
    changes = changes_or_none(r.get("changes"))
    listed = "" if changes is None else changes_html(changes)
    return (f'<section><h3>#{r["rank"]} {e(r["query"])}</h3><p>{" &middot; ".join(facts)}</p>'
            f'{listed}<a href="{e(src)}"><img src="{e(src)}" alt="reference, query and change of '
            f'{e(r["query"])}" loading="lazy"></a></section>')


def drive_index_html(records: Sequence[Mapping[str, Any]], settings: Mapping[str, Any]) -> str:
    """The page's HTML (pictures referenced relative to the drive's output folder)."""
    e = html.escape
    matched = [r for r in records if r["skipped"] is None]
    skipped = [r for r in records if r["skipped"] is not None]
    rows = "".join(
        f"<tr><td>{r['rank']}</td><td>{e(r['query'])}</td><td>{e(str(r['reference']))}</td>"
        f"<td>{_number(r['distance_m'], '.2f')}</td><td>{_number(r['similarity'], '.4f')}</td>"
        f"<td>{_number(r['max_loc'], '.3f')}</td><td>{e(r['skipped'] or '')}</td></tr>"
        for r in records)
    skipped_list = "".join(f"<li>{e(r['query'])}: {e(r['skipped'])}</li>" for r in skipped)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>objchange drive</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }}
table {{ border-collapse: collapse; }} td, th {{ border: 1px solid #bbb; padding: 3px 8px; }}
section img {{ max-width: 100%; display: block; }}
</style></head><body>
<h1>objchange drive</h1>
<p>{len(records)} frames, {len(matched)} matched, {len(skipped)} skipped; method
{e(str(settings.get("method")))}, radius {e(str(settings.get("radius_m")))} m. Frames ranked by
their highest likelihood of change (max LOC).</p>
<table><tr><th>rank</th><th>query</th><th>reference</th><th>distance [m]</th>
<th>similarity</th><th>max LOC</th><th>skipped</th></tr>{rows}</table>
{"<h2>Skipped frames</h2><ul>" + skipped_list + "</ul>" if skipped else ""}
<h2>Frames by change</h2>
{"".join(_frame_block(r) for r in matched)}
</body></html>
"""
