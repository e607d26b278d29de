"""One self-contained HTML report: tables, figures (embedded), configuration and provenance.

`render` is pure: it takes already-read contents and returns the HTML text.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass

import pandas as pd

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
h1 { border-bottom: 2px solid #444; } h2 { margin-top: 2em; border-bottom: 1px solid #aaa; }
table { border-collapse: collapse; font-size: 0.85em; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: right; }
th { background: #eee; } td.text { text-align: left; }
.surrogate { background: #fff3cd; border: 1px solid #e0b400; padding: 0.8em; margin: 1em 0; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
figure { margin: 1.5em 0; } figcaption { font-size: 0.9em; color: #444; }
img { max-width: 100%; }
"""


@dataclass(frozen=True)
class Table:
    title: str
    caption: str
    frame: pd.DataFrame


@dataclass(frozen=True)
class Figure:
    title: str
    caption: str
    png: bytes


@dataclass(frozen=True)
class Text:
    title: str
    body: str  # plain text, shown as preformatted
    preformatted: bool = True


def _table_html(frame: pd.DataFrame) -> str:
    def fmt(v):
        if isinstance(v, float):
            return "" if pd.isna(v) else f"{v:.5g}"
        return "" if v is None or (not isinstance(v, str) and pd.isna(v)) else str(v)

    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    rows = []
    for _, row in frame.iterrows():
        cells = []
        for v in row:
            cls = ' class="text"' if isinstance(v, str) else ""
            cells.append(f"<td{cls}>{html.escape(fmt(v))}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def render(title: str, provenance: str, sections: Sequence[Table | Figure | Text]) -> str:
    """The report as one HTML document (images inlined as data URIs)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<div class="surrogate">{html.escape(provenance)}</div>',
    ]
    for s in sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        if isinstance(s, Table):
            parts.append(f"<p>{html.escape(s.caption)}</p>{_table_html(s.frame)}")
        elif isinstance(s, Figure):
            data = base64.b64encode(s.png).decode()
            parts.append(
                f'<figure><img alt="{html.escape(s.title)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{html.escape(s.caption)}</figcaption></figure>"
            )
        else:
            body = html.escape(s.body)
            parts.append(f"<pre>{body}</pre>" if s.preformatted else f"<p>{body}</p>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
