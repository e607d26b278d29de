"""One self-contained HTML report: tables, figures (embedded), configuration and provenance.

`render` is pure: it takes already-read contents and returns the HTML text;
`campaign_report` reads a campaign's tables and figures and writes the report.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from spinsail.core.atomic import write_text
from spinsail.pipeline import tables
from spinsail.sim import fmm
from spinsail.sim.config import load_config
from spinsail.sim.mass import mass_properties

if TYPE_CHECKING:
    from spinsail.pipeline.campaign import Campaign
    from spinsail.pipeline.validate import EventProducts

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


def campaign_report(c: Campaign, products: Sequence[EventProducts], fmm_table: Path | None,
                 extra_figures: Sequence[Path], dest: Path, notes: Sequence[str] = ()) -> Path:
    """The campaign's self-contained HTML report."""
    craft = load_config(c.craft)
    mp = mass_properties(craft)
    m = fmm.craft_modes(craft)
    sections: list = []
    sources: set[str] = set()
    for p in products:
        frame, caption = tables.read_table(p.table)
        sources |= set(frame["source"])
        sections.append(Table(f"{p.event.title}: comparison table", caption, frame))
    if fmm_table is not None:
        t2 = pd.read_csv(fmm_table)
        fit = (f"Fitted body-inertia pair (least squares over all entries): Nsc = Iz/Ix = {t2['nsc'].iloc[0]:.6g}, "
               f"I1/Ix = {t2['i1_over_ix'].iloc[0]:.6g}; worst relative error {t2['rel_err'].abs().max():.3g}; "
               f"all entries within printed digits: {bool(t2['within_printed_digits'].all())}.")
        sections.append(Table(f"Published FMM modes reproduced ({c.fmm_table_citation})", fit,
                                  t2.drop(columns=["nsc", "i1_over_ix"])))
    captions = {"rates": "Body rates through the event", "spectra": "Amplitude spectra of wx, FMM modes marked",
                "sail_mesh": "The MPM sail mesh at a few instants, coloured by out-of-plane deflection"}
    for p in products:
        for png in p.figures:
            kind = next(k for k in captions if png.stem.startswith(k))
            sections.append(Figure(f"{p.event.title}: {captions[kind].split(',')[0].lower()}",
                                       f"{captions[kind]} ({p.event.title}).", png.read_bytes()))
    for png in extra_figures:
        sections.append(Figure("FMM modes against I2/I1", "FMM modes B0, B1, B2 against I2/I1, published "
                                   "values as crosses.", png.read_bytes()))
    summary = "\n".join([
        f"config: {c.craft.name}",
        f"I1 = {mp.i1:.6g} kg m^2, I2 = {mp.i2:.6g} kg m^2, I3 = {mp.i3:.6g} kg m^2, ra = {mp.ra_m:.6g} m",
        f"Ix = {mp.ix:.6g} kg m^2, Iz = {mp.iz:.6g} kg m^2 (hub: body and tethers); "
        f"I = {mp.i:.6g}, J = {mp.j:.6g} kg m^2",
        f"I2/I1 = {mp.i2_over_i1:.6g}, Nsc = {mp.nsc:.6g}, I1/Ix = {mp.i1_over_ix:.6g}",
        (f"FMM (paper's form): B0 = {m.b0:.5g}, B1 = {m.b1:.5g}, B2 = {m.b2:.5g} f_spin" if m.stable
         else f"FMM: unstable ({m.reason})"),
        f"masses: sail {mp.sail_mass_kg:.4g} kg, body {mp.body_mass_kg:.4g} kg, tethers {mp.tether_mass_kg:.4g} kg",
    ])
    sections.append(Text("Mass model and FMM parameters", summary))
    sections.append(Text("Configuration and its assumptions (as written, with their comments)",
                             c.craft.read_text(encoding="utf-8")))
    surrogate = "surrogate" in sources
    provenance = (
        f"Campaign {c.name} ({c.path.name}{', preset ' + c.preset if c.preset else ''}). "
        + ("The telemetry is a SURROGATE, flight-like data set generated by spinsail's surrogate generator, "
           "NOT flight data. " if surrogate else "Telemetry as ingested. ")
        + "MPM rows come from spinsail's own Multi Particle Model runs of the same events. "
        + (f"paper_* columns are published values ({c.citation}). " if c.citation else "")
        + " ".join(notes))
    html_text = render(f"spinsail validation report: {c.name}", provenance, sections)
    write_text(dest, html_text)
    return dest
