"""One self-contained HTML report that leads with the answer.

The page has three parts: **the answer** (per event, a sentence and the verdict table:
does each model explain the telemetry's peak of each mode, with numbers rounded to their
uncertainty), **figures** (with titles and captions in words), and **details** (the full
peak tables, the published FMM table, the mass model, the configuration with its
assumptions, the provenance of every input with its SHA-256, and the software versions, run
day, machine and preset the report was made with).

`render` is pure: it takes already-made sections and returns the HTML text;
`campaign_report` reads a campaign's products and writes the report.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from spinsail.core.atomic import sha256_of
from spinsail.core.products import write_html
from spinsail.core.provenance import provenance, provenance_lines
from spinsail.core.telemetry import source_label
from spinsail.pipeline.campaign.ensemble_table import read_ensemble
from spinsail.pipeline.orchestration.runner import code_hash
from spinsail.pipeline.compare import tables
from spinsail.pipeline.report import bands, figures
from spinsail.pipeline.compare.verdict import (CONSISTENT, INCONSISTENT, MODELS, MODEL_SOURCES, NOT_ENOUGH_DATA,
                                               NO_PEAK, N_SIGMA, VERDICTS, read_verdict)
from spinsail.sim import fmm
from spinsail.sim.config import load_config
from spinsail.sim.mass import mass_properties

if TYPE_CHECKING:
    from spinsail.pipeline.campaign.campaign import Campaign
    from spinsail.pipeline.campaign.event_products import EventProducts

# The page is at most 1100 px wide, so that it reads at 1280 px without horizontal scrolling;
# tables may wrap their cells' text but not exceed the page (tests/test_report.py measures it).
STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 1em auto; padding: 0 1em; color: #222;
       line-height: 1.35; }
h1 { font-size: 1.6em; margin: 0.3em 0; border-bottom: 2px solid #444; }
h2 { margin-top: 1.6em; border-bottom: 1px solid #aaa; } h3 { margin: 1.2em 0 0.3em; }
nav.contents { font-size: 0.9em; } nav.contents h2 { margin-top: 0.8em; } nav.contents ol { margin: 0.2em 0; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; max-width: 100%; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: right; vertical-align: top; }
td { white-space: nowrap; } td.text { white-space: normal; }
th { background: #eee; text-align: center; } td.text { text-align: left; }
table.verdict { font-size: 0.88em; width: 100%; } table.verdict td { white-space: nowrap; }
.basis { color: #555; font-weight: normal; }
.consistent { color: #116622; font-weight: 600; } .inconsistent { color: #aa1111; font-weight: 600; }
.no-peak, .not-enough-data { color: #885500; font-weight: 600; }
.banner { background: #fff3cd; border: 1px solid #e0b400; padding: 0.4em 0.8em; margin: 0.5em 0; font-size: 0.9em; }
p.summary { margin: 0.3em 0; } p.rule { font-size: 0.85em; color: #444; }
pre { background: #f6f6f6; padding: 0.8em; font-size: 0.8em; white-space: pre-wrap; overflow-wrap: anywhere; }
figure { margin: 0.5em 0 1.5em; } figcaption { font-size: 0.9em; color: #444; }
img { max-width: 100%; } code, .hash { font-family: ui-monospace, monospace; font-size: 0.9em; }
td.hash { overflow-wrap: anywhere; text-align: left; }
"""


@dataclass(frozen=True)
class Table:
    """A table section: its title, a caption (text above it) and the frame (cells as shown)."""

    title: str
    caption: str
    frame: pd.DataFrame
    css: str = ""  # the table's class: "verdict" for the answer's tables
    summary: str = ""  # a sentence above the caption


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


@dataclass(frozen=True)
class Part:
    """A part of the page (the answer, figures, details): a heading and its sections."""

    title: str
    sections: Sequence[Table | Figure | Text] = field(default_factory=tuple)
    note: str = ""  # a paragraph after the sections


# ---- numbers rounded to their uncertainty --------------------------------------------------------

def _decimals(sigma: float) -> int:
    """Decimal places that show ``sigma`` with one significant digit (two when it starts with 1)."""
    exp = math.floor(math.log10(sigma))
    lead = sigma / 10.0**exp
    return max(0, -exp + (1 if lead < 1.95 else 0))


def with_uncertainty(value: float, sigma: float) -> str:
    """``value ± sigma`` rounded to sigma's digits; ``value`` to 4 significant digits where sigma is unknown."""
    if not math.isfinite(value):
        return "—"
    if math.isfinite(sigma) and sigma > 0:
        d = _decimals(sigma)
        return f"{value:.{d}f} ± {sigma:.{d}f}"
    return significant(value, 4)


def significant(value: float, digits: int) -> str:
    """``value`` with ``digits`` significant digits, trailing zeros kept, no exponent."""
    if not math.isfinite(value):
        return "—"
    if value == 0:
        return "0"
    d = max(0, digits - 1 - math.floor(math.log10(abs(value))))
    return f"{value:.{d}f}"


def deviation(pct: float, sigma_pct: float) -> str:
    """A deviation [%] with its sign, rounded to its uncertainty (at most 2, unknown: 1 decimal)."""
    if not math.isfinite(pct):
        return "—"
    d = min(2, _decimals(sigma_pct)) if math.isfinite(sigma_pct) and sigma_pct > 0 else 1
    if round(pct, d) == 0:
        return f"{0.0:.{d}f}"
    return f"{pct:+.{d}f}".replace("-", "−")


def _sigma_text(n_sigma: float) -> str:
    a = abs(n_sigma)
    return f"{a:,.0f} σ" if a >= 10 else f"{a:.1f} σ"


# ---- the answer: verdict tables in words ---------------------------------------------------------

MODEL_WORDS = {"mpm": "MPM", "fmm": "FMM", "fmm_exact": "FMM exact"}


def _basis(row: pd.Series, model: str) -> str:
    """Why the verdict is what it is, in a few words."""
    v = row[f"{model}_verdict"]
    tol = f"{100 * float(row['model_tolerance']):g} %"
    if v == NO_PEAK:
        return "telemetry" if not math.isfinite(row["telemetry_f_norm"]) else "MPM"
    if v == NOT_ENOUGH_DATA:
        if model == "mpm" and int(row["mpm_n"]) < 2:
            return f"> {tol}, n = {int(row['mpm_n'])}"
        return f"> {tol}, σ unknown"
    if abs(row[f"{model}_dev_pct"]) <= 100 * float(row["model_tolerance"]):
        return f"≤ {tol}"
    return _sigma_text(row[f"{model}_dev_sigma"])


def _mpm_cell(row: pd.Series, has_mpm: bool) -> str:
    n = int(row["mpm_n"])
    if not has_mpm:
        return "no run"
    if n == 0:
        return "no peak"
    if n == 1:
        return f"{significant(row['mpm_f_norm'], 4)}\nn = 1, spread unknown"
    return f"{with_uncertainty(row['mpm_f_norm'], row['mpm_sigma'])}\nn = {n}"


def verdict_display(frame: pd.DataFrame, has_mpm: bool = True) -> pd.DataFrame:
    """The verdict table as the report shows it: words, units, numbers rounded to their uncertainty.

    Multi-line cells hold one line per model (MPM, FMM in the paper's form, FMM exact); the
    Verdict column's lines are beside the Deviation column's, which name the model.
    """
    models = [m for m in MODELS if has_mpm or m != "mpm"]
    sources = list(dict.fromkeys(frame["telemetry_source"])) if len(frame) else []
    telemetry_head = f"Telemetry ({', '.join(sources) or 'none'}) [f/f_spin]"
    rows = []
    for _, r in frame.iterrows():
        f_t = r["telemetry_f_norm"]
        telemetry = with_uncertainty(f_t, r["telemetry_sigma"]) if math.isfinite(f_t) else "no peak"
        paper = [f"paper's {w} {significant(r[c], 3)}" for w, c in (("flight", "paper_flight_f_norm"),
                                                                    ("MPM", "paper_mpm_f_norm"),
                                                                    ("FMM", "paper_fmm_f_norm"))
                 if math.isfinite(r[c])]
        sig_t = 100 * r["telemetry_sigma"] / f_t if math.isfinite(f_t) else math.nan
        devs, verdicts = [], []
        for m in models:
            sig_m = (100 * r["mpm_sigma"] / f_t if int(r["mpm_n"]) > 1 else math.nan) \
                if m == "mpm" else 0.0
            devs.append(f"{MODEL_WORDS[m]} {deviation(r[f'{m}_dev_pct'], math.hypot(sig_t, sig_m))}")
            verdicts.append(f"{r[f'{m}_verdict']} ({_basis(r, m)})")
        rows.append({
            "Mode": r["mode"],
            telemetry_head: telemetry,
            "MPM [f/f_spin]": _mpm_cell(r, has_mpm),
            "FMM [f/f_spin]": f"{significant(r['fmm_f_norm'], 4)} paper form\n"
                              f"{significant(r['fmm_exact_f_norm'], 4)} exact",
            "Paper [f/f_spin]": "\n".join(paper) or "none",
            "Deviation from telemetry [%]": "\n".join(devs),
            "Verdict": "\n".join(verdicts),
        })
    return pd.DataFrame(rows)


def verdict_summary(frame: pd.DataFrame, has_mpm: bool = True) -> str:
    """One or two sentences: which model agrees with the telemetry in which mode."""
    parts = []
    for word, verdicts in (("Consistent", (CONSISTENT,)), ("Inconsistent", (INCONSISTENT,)),
                           ("Not enough data", (NOT_ENOUGH_DATA,)), ("No peak", (NO_PEAK,))):
        items = []
        for m in MODELS:
            if m == "mpm" and not has_mpm:
                continue
            modes = [r["mode"] for _, r in frame.iterrows() if r[f"{m}_verdict"] in verdicts]
            if modes:
                items.append(f"{MODEL_WORDS[m]} {', '.join(modes)}")
        if items:
            parts.append(f"{word}: {'; '.join(items)}.")
    return " ".join(parts)


def ensemble_section(title: str, frame: pd.DataFrame, spec) -> Table:
    """An event's MPM ensemble: each mode's mean and sigma, the members' spread and the stiffness shift."""
    if spec.real_stiffness:
        caption = (f"{spec.members} MPM run(s). Member 0, the run the tables show, is at the real stiffness of the "
                   "membrane and tethers; the perturbed members run at the scenario's stiffness, and so does a "
                   "reference run of member 0. The stiffness shift of a mode (member 0 minus its reference) is "
                   "added to the members' mean, and in quadrature to their spread: sigma is both.")
    else:
        caption = f"{spec.members} MPM run(s), all at the scenario's stiffness; sigma is the members' spread."
    shown = pd.DataFrame({
        "Mode": frame["mode"], "Runs with a peak": frame["n"].astype(int),
        "Mean ± sigma [f/f_spin]": [with_uncertainty(m, s) for m, s in zip(frame["f_norm_mean"], frame["f_norm_std"])],
        "Members' spread [f/f_spin]": frame["f_norm_spread"].map(lambda x: significant(x, 2)),
        "Stiffness shift [f/f_spin]": frame["f_norm_stiffness_shift"].map(lambda x: significant(x, 2)),
        "Member 0 [f/f_spin]": frame["f_norm_nominal"].map(lambda x: significant(x, 5))})
    return Table(f"{title}: the MPM ensemble", caption, shown)


def rule_text(tolerance: float) -> str:
    return (f"Rule: a model is consistent with the telemetry's peak of a mode if they differ by at most "
            f"{100 * tolerance:g} % (the campaign's model tolerance) or by at most {N_SIGMA:g} sigma combined "
            "(the telemetry's one sigma, its spectral and window-start terms in quadrature, and the MPM "
            "ensemble's standard deviation, with the measured shift from the members' stiffness to member 0's "
            "real one in quadrature; the FMM, a formula of the mass "
            "model, has none); inconsistent if beyond both; not enough data if beyond the tolerance while a "
            "sigma is unknown (an MPM of one run has no spread); no peak if the telemetry or the MPM has none "
            "assigned to the mode among its highest peaks. Telemetry (its source in brackets): its peak ± 1 "
            "sigma. Paper: the paper's published values (the paper's flight, MPM and FMM values).")


# ---- the details: full peak tables in words ------------------------------------------------------

PEAK_HEADERS = {
    "source": "Source", "rank": "Rank", "f_hz": "f [Hz]", "f_norm": "f [f/f_spin]", "f_unc_hz": "σf [Hz]",
    "f_start_unc_hz": "σf start [Hz]", "amplitude": "Amplitude [rad/s]", "spin_rate_hz": "Spin [Hz]", "mode": "Mode", "mode_f_norm": "Mode [f/f_spin]",
    "dev_from_mode_pct": "From mode [%]", "paper_f_hz": "Paper [Hz]", "paper_f_norm": "Paper [f/f_spin]",
    "dev_from_paper_pct": "From paper [%]",
}


def peak_display(frame: pd.DataFrame) -> pd.DataFrame:
    """An event's comparison table with its columns in words and units and its numbers readable."""
    out = {}
    for col, head in PEAK_HEADERS.items():
        v = frame[col] if col in frame else pd.Series(float("nan"), index=frame.index)
        if col in ("source", "mode"):
            out[head] = v.astype(str)
        elif col == "rank":
            out[head] = [("" if pd.isna(x) else str(int(x))) for x in v]
        elif col.endswith("_pct"):
            out[head] = [("" if pd.isna(x) else deviation(float(x), 0.01)) for x in v]
        elif col in ("f_unc_hz", "f_start_unc_hz"):
            out[head] = [("" if pd.isna(x) else f"{float(x):.1e}".replace("e-0", "e-")) for x in v]
        else:
            digits = 3 if col in ("amplitude", "paper_f_hz", "paper_f_norm") else 5  # published: 3 printed digits
            out[head] = [("" if pd.isna(x) else significant(float(x), digits)) for x in v]
    return pd.DataFrame(out)


# ---- rendering -----------------------------------------------------------------------------------

def _css_class(text: str) -> str:
    for v in VERDICTS:
        if text == v or text.startswith(f"{v} ("):
            return v.replace(" ", "-")
    return ""


def _cell_html(value, column: str) -> str:
    text = "" if value is None or (not isinstance(value, str) and pd.isna(value)) else str(value)
    lines = text.split("\n")
    if column == "Verdict":
        out = []
        for line in lines:
            word, _, basis = line.partition(" (")
            basis = f' <span class="basis">({html.escape(basis)}</span>' if basis else ""
            out.append(f'<span class="{_css_class(line)}">{html.escape(word)}{basis}</span>')
        return "<br>".join(out)
    return "<br>".join(html.escape(line) for line in lines)


# Columns of the verdict table whose lines mix numbers and words: aligned left like text.
LEFT_COLUMNS = ("MPM [f/f_spin]", "FMM [f/f_spin]", "Paper [f/f_spin]", "Verdict")


def _is_number(v) -> bool:
    """Whether a cell reads as a number (aligned right): not text, or text starting with a digit or sign."""
    return not isinstance(v, str) or (v[:1].isdigit() or v[:1] in ("−", "-", "+"))


def _table_html(frame: pd.DataFrame, css: str = "") -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    rows = []
    for _, row in frame.iterrows():
        cells = []
        for col, v in row.items():
            cls = ' class="text"' if col in LEFT_COLUMNS or not _is_number(v) else ""
            if col == "SHA-256":
                cls = ' class="hash"'
            cells.append(f"<td{cls}>{_cell_html(v, col)}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    klass = f' class="{css}"' if css else ""
    return f"<table{klass}><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _anchor(*words: str) -> str:
    """An id for an HTML heading: the words, lower case, anything but letters and digits as dashes."""
    return re.sub(r"[^a-z0-9]+", "-", " ".join(words).lower()).strip("-") or "section"


def _section_html(s: Table | Figure | Text, anchor: str = "") -> list[str]:
    out = [f'<h3 id="{html.escape(anchor)}">{html.escape(s.title)}</h3>' if anchor else f"<h3>{html.escape(s.title)}</h3>"]
    if isinstance(s, Table):
        if s.summary:
            out.append(f'<p class="summary">{html.escape(s.summary)}</p>')
        if s.caption:
            out.append(f'<p class="caption">{html.escape(s.caption)}</p>')
        out.append(_table_html(s.frame, s.css))
    elif isinstance(s, Figure):
        data = base64.b64encode(s.png).decode()
        out.append(f'<figure><img alt="{html.escape(s.title)}" src="data:image/png;base64,{data}">'
                   f"<figcaption>{html.escape(s.caption)}</figcaption></figure>")
    else:
        body = html.escape(s.body)
        out.append(f"<pre>{body}</pre>" if s.preformatted else f"<p>{body}</p>")
    return out


def _contents(parts: Sequence[Part], anchors: Sequence[Sequence[str]]) -> str:
    """The table of contents: each part and its sections, linked to their headings."""
    items = []
    for part, ids in zip(parts, anchors):
        subs = "".join(f'<li><a href="#{html.escape(a)}">{html.escape(s.title)}</a></li>'
                       for s, a in zip(part.sections, ids))
        items.append(f'<li><a href="#{html.escape(_anchor(part.title))}">{html.escape(part.title)}</a>'
                     + (f"<ol>{subs}</ol>" if subs else "") + "</li>")
    return f'<nav class="contents"><h2>Contents</h2><ol>{"".join(items)}</ol></nav>'


def render(title: str, banner: str, parts: Sequence[Part]) -> str:
    """The report as one HTML document (images inlined as data URIs), parts in the order given,
    after a table of contents linking every part and section."""
    anchors: list[list[str]] = []
    used: set[str] = set()
    for part in parts:
        ids = []
        for k, s in enumerate(part.sections):
            a = _anchor(part.title, s.title)
            a = a if a not in used else f"{a}-{k + 1}"
            used.add(a)
            ids.append(a)
        anchors.append(ids)
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<div class="banner">{html.escape(banner)}</div>',
        _contents(parts, anchors),
    ]
    for part, ids in zip(parts, anchors):
        pid = _anchor(part.title)
        out.append(f'<section id="{html.escape(pid)}"><h2>{html.escape(part.title)}</h2>')
        for s, a in zip(part.sections, ids):
            out.extend(_section_html(s, a))
        if part.note:
            out.append(f'<p class="rule">{html.escape(part.note)}</p>')
        out.append("</section>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


# ---- the campaign's report -----------------------------------------------------------------------

def figure_words(rate_unit: str = figures.DEFAULT_RATE_UNIT) -> dict[str, tuple[str, str]]:
    """Each event figure's title and caption, its rates and amplitudes in ``rate_unit``."""
    return {
        "rates": ("Body rates", f"Body rates ωz (top: its mean over each spin period, the samples' range shaded) and "
                                f"ωx, ωy [{rate_unit}] against time since the event [s] (t = 0 at the event, for the "
                                "telemetry and the MPM run alike), the analysis window shaded green, thruster firings "
                                "orange (shaded, and ticked along the top); ωx, ωy as their envelope (lowest and highest per bin) over the whole span, "
                                "and beside it a zoom of a few spin periods from the window's start. Lines break at "
                                "data gaps."),
        "spectrogram": ("Spectrograms of wx", "Spectrograms of wx: frequency / spin rate [f/f_spin] (each segment "
                                              "normalised by its own spin rate) against time since the event [s], "
                                              f"colour the amplitude [dB re 1 {rate_unit}], the FMM modes "
                                              f"{', '.join(fmm.MODE_NAMES)} as dashed lines, the analysis window's "
                                              "edges dotted, thruster firings as orange ticks along the top; a "
                                              "segment holding a data gap longer than a tenth of a spin period is left blank (grey)."),
        "spectra": ("Spectra of wx", f"Amplitude spectra of wx [{rate_unit}] in the analysis window against "
                                     "frequency [Hz], with frequency / spin rate [f/f_spin] on the top axis; the band "
                                     f"shown runs from {bands.band_words()}. The FMM modes "
                                     f"{', '.join(fmm.MODE_NAMES)} dashed, the detected peaks marked "
                                     "with their rank, and the MPM ensemble's lowest to highest amplitude shaded."),
        "sail_mesh": ("The MPM sail", "The MPM sail mesh at a few instants of the run, in the inertial plane x, y [m], "
                                      "coloured by out-of-plane deflection z [m]."),
    }


FIGURE_WORDS = figure_words()
MODE_DIAGRAM_WORDS = ("FMM modes against the flap inertia ratio",
                      f"FMM modes {', '.join(fmm.MODE_NAMES)} [f/f_spin] against the flap inertia ratio I2/I1 [1] for "
                      "the craft's body ratios; the published values as crosses where the campaign has them.")


def _provenance(c: Campaign, products: Sequence[EventProducts], fmm_table: Path | None) -> pd.DataFrame:
    files: list[tuple[str, Path]] = [("campaign", c.path), ("craft config", c.craft), ("MPM scenarios", c.scenarios)]
    for src in c.telemetry.values():
        files += [(f"telemetry {src.name}", p) for p in (src.raw, src.mapping, src.canonical) if p is not None]
    for p in products:
        files += [(f"verdict {p.event.name}", p.verdict), (f"comparison table {p.event.name}", p.table)]
        if p.mpm is not None:
            files.append((f"MPM run {p.event.name}", p.mpm))
    if fmm_table is not None:
        files.append(("published FMM table reproduced", fmm_table))
    rows = [{"Role": role, "File": path.name, "SHA-256": sha256_of(path)}
            for role, path in files if path is not None and Path(path).is_file()]
    rows.append({"Role": "code of the report stage", "File": "report.py and its imports",
                 "SHA-256": code_hash(__name__)})
    return pd.DataFrame(rows, columns=["Role", "File", "SHA-256"])


def _mode_values(m: fmm.Modes) -> str:
    """``B0 = 0.88431, B1 = ...``: a stable craft's modes as the report's summary prints them."""
    return ", ".join(f"{mode.name} = {mode.f_norm:.5g}" for mode in m.modes)


def _models_text(c: Campaign, products: Sequence[EventProducts], pending: Mapping[str, Sequence[str]]) -> str:
    """The banner's words on which models ran: the FMM always; the MPM for the events that have runs."""
    with_mpm = [p.event.name for p in products if p.mpm is not None]
    if not with_mpm:
        return "Models: the First Mode Model (FMM) only; this campaign runs no MPM. "
    done = [e for e in with_mpm if e not in pending]
    which = "every event" if len(with_mpm) == len(products) else ", ".join(with_mpm)
    state = "" if len(done) == len(with_mpm) else f" (finished so far: {', '.join(done) or 'none'})"
    return (f"Models: the First Mode Model (FMM), and spinsail's own Multi Particle Model (MPM) runs of "
            f"{which}{state}. ")


def pending_text(pending: Mapping[str, Sequence[str]]) -> str:
    """The banner's words on MPM members still running (a first report), or none."""
    if not pending:
        return ""
    runs = "; ".join(f"{event}: {', '.join(labels)}" for event, labels in pending.items())
    return (f"FIRST REPORT: the MPM members of {', '.join(pending)} are still running ({runs}); those events' "
            "tables and verdicts compare the telemetry with the FMM only, and this page is written again when "
            "the members finish. ")


TRACKS_NOTE = ("Each mode followed window by window through the whole record (docs/tracking.md): grey, windows "
               "kept out (thruster pulse, gap, spin change); black lines, change points. A change point is a step (a run of "
               "windows beyond its threshold in sigma from the windows just before it) or a drift (beyond the reference "
               "since the start or the last change), each confirmed by the means before and after it.")


def track_summary(tracks: pd.DataFrame) -> pd.DataFrame:
    """Per mode of a tracks table: tracked windows, median f/f_spin and its windows' spread, and the
    spans' damping (median of the spans, with the median of their sigmas)."""
    rows = []
    for mode, g in tracks.groupby("mode", sort=False):
        tracked = g[g["flags"] == ""]
        spans = tracked.drop_duplicates(["damping_span"])
        spans = spans[spans["damping_span"].notna()]
        rows.append({
            "Mode": mode, "Tracked windows": f"{len(tracked)} of {len(g)}",
            "f/f_spin (median ± spread)": (with_uncertainty(tracked["f_norm"].median(), tracked["f_norm"].std())
                                           if len(tracked) > 1 else "—"),
            "Damping ratio, span (median ± 1 sigma)": (with_uncertainty(spans["damping_span"].median(),
                                                                        spans["damping_span_unc"].median())
                                                       if len(spans) else "—"),
            "Spans": str(len(spans))})
    return pd.DataFrame(rows)


def tracks_part(tracks: Sequence[tuple[str, Path, Path, Path]]) -> Part:
    """The report's part of the mode tracks: per telemetry source its figure, its modes' summary and its
    change-point table."""
    from spinsail.pipeline.compare.track import read_tracks

    sections: list = []
    for source, parquet, changes, png in tracks:
        frame = pd.read_csv(changes, comment="#")
        sections.append(Figure(f"Mode tracks: {source}", f"f / f_spin of each mode through {source}, over the FMM's "
                                                          "lines (dashed).", png.read_bytes()))
        sections.append(Table(f"Modes through {source}", "Spread: the standard deviation of the tracked windows' "
                              "f/f_spin. Damping: the matrix pencil on the mean autocorrelation of each span of "
                              "windows (docs/tracking.md); the median over the spans, with their median 1 sigma.",
                              track_summary(read_tracks(parquet)[0])))
        shown = pd.DataFrame({
            "Mode": frame["mode"], "Kind": frame["kind"], "Time [s]": frame["time_s"].map(lambda x: f"{x:.0f}"),
            "Before [f/f_spin]": [with_uncertainty(v, u) for v, u in zip(frame["before_f_norm"],
                                                                       frame["before_f_norm_unc"], strict=True)],
            "After [f/f_spin]": [with_uncertainty(v, u) for v, u in zip(frame["after_f_norm"],
                                                                      frame["after_f_norm_unc"], strict=True)],
            "Size [sigma]": frame["size_sigma"].map(lambda x: f"{x:+.1f}")})
        caption = "No change point." if frame.empty else "Before and after: mean ± 1 sigma of the windows either side."
        sections.append(Table(f"Change points: {source}", caption, shown))
    return Part("Mode tracks", sections, TRACKS_NOTE)


def campaign_report(c: Campaign, products: Sequence[EventProducts], fmm_table: Path | None,
                    extra_figures: Sequence[Path], dest: Path, notes: Sequence[str] = (),
                    pending: Mapping[str, Sequence[str]] | None = None,
                    tracks: Sequence[tuple[str, Path, Path, Path]] = ()) -> Path:
    """The campaign's self-contained HTML report: the answer, the figures, the mode tracks, the details.

    ``pending``: event -> the labels of its MPM members still running (a first report): those events'
    verdicts are shown without an MPM column, and the banner names the members. ``tracks``: per
    telemetry source of the campaign's ``[track]``, (source, tracks Parquet, change-point CSV, tracks figure PNG).
    """
    pending = dict(pending or {})
    craft = load_config(c.craft)
    mp = mass_properties(craft)
    m = fmm.craft_modes(craft)
    mx = fmm.craft_modes(craft, exact=True)

    answer: list = []
    details: list = []
    sources: set[str] = set()
    telemetry_of: dict[str, str] = {}  # event -> its telemetry's source in words
    for p in products:
        frame, caption = tables.read_table(p.table)
        sources |= set(frame["source"])
        telemetry_of[p.event.name] = "; ".join(source_label(s) for s in dict.fromkeys(frame["source"])
                                               if s not in MODEL_SOURCES) or "none"
        has_mpm = p.mpm is not None and p.event.name not in pending
        if p.verdict is not None and p.verdict.is_file():
            v, _ = read_verdict(p.verdict)
            answer.append(Table(p.event.title, "", verdict_display(v, has_mpm), css="verdict",
                                summary=verdict_summary(v, has_mpm)))
        details.append(Table(f"{p.event.title}: all peaks compared", caption, peak_display(frame)))
        if p.ensemble is not None and p.ensemble.is_file():
            details.append(ensemble_section(p.event.title, read_ensemble(p.ensemble), p.event.mpm.ensemble))
    tolerance = c.matching.model_tolerance

    figures: list = []
    words_of = figure_words(c.figure_rate_unit)
    for p in products:
        order = list(words_of)
        for png in sorted(p.figures, key=lambda f: order.index(next(k for k in order if f.stem.startswith(k)))):
            kind = next(k for k in words_of if png.stem.startswith(k))
            words, caption = words_of[kind]
            telemetry = f" Telemetry: {telemetry_of[p.event.name]}." if kind != "sail_mesh" else ""
            figures.append(Figure(f"{p.event.title}: {words.lower() if kind != 'sail_mesh' else words}",
                                  f"{caption} Event: {p.event.title.lower()}.{telemetry}", png.read_bytes()))
    for png in extra_figures:
        figures.append(Figure(*MODE_DIAGRAM_WORDS, png.read_bytes()))

    if fmm_table is not None:
        t2 = pd.read_csv(fmm_table)
        fit = (f"One fitted body-inertia pair (least squares over all entries), Nsc = Iz/Ix = "
               f"{t2['nsc'].iloc[0]:.6g} and I1/Ix = {t2['i1_over_ix'].iloc[0]:.6g}, reproduces the published "
               f"table: worst relative error {t2['rel_err'].abs().max():.2g}; every entry within its printed "
               f"digits: {'yes' if bool(t2['within_printed_digits'].all()) else 'no'}.")
        shown = pd.DataFrame({
            "I2/I1": t2["i2_over_i1"].map(lambda x: f"{x:g}"), "Mode": t2["mode"],
            "Published [f/f_spin]": t2["printed_over_fspin"].map(lambda x: f"{x:g}"),
            "Reproduced [f/f_spin]": t2["reproduced_over_fspin"].map(lambda x: significant(x, 4)),
            "Relative error [%]": t2["rel_err"].map(lambda x: f"{100 * x:+.2f}".replace("-", "−")),
            "Within printed digits": t2["within_printed_digits"].map(lambda x: "yes" if x else "no")})
        details.append(Table(f"Published FMM modes reproduced ({c.fmm_table_citation})", fit, shown))
    summary = "\n".join([
        f"config: {c.craft.name}",
        f"I1 = {mp.i1:.6g} kg m^2, I2 = {mp.i2:.6g} kg m^2, I3 = {mp.i3:.6g} kg m^2, ra = {mp.ra_m:.6g} m",
        f"Ix = {mp.ix:.6g} kg m^2, Iz = {mp.iz:.6g} kg m^2 (hub: body and tethers); "
        f"I = {mp.i:.6g}, J = {mp.j:.6g} kg m^2",
        f"I2/I1 = {mp.i2_over_i1:.6g}, Nsc = {mp.nsc:.6g}, I1/Ix = {mp.i1_over_ix:.6g}",
        (f"FMM (paper's form): {_mode_values(m)} f_spin" if m.stable else f"FMM: unstable ({m.reason})"),
        (f"FMM (exact hinged line): {_mode_values(mx)} f_spin" if mx.stable
         else f"FMM (exact hinged line): unstable ({mx.reason})"),
        f"masses: sail {mp.sail_mass_kg:.4g} kg, body {mp.body_mass_kg:.4g} kg, tethers {mp.tether_mass_kg:.4g} kg",
    ])
    details.append(Text("Mass model and FMM parameters", summary))
    details.append(Text("Configuration and its assumptions (as written, with their comments)",
                        c.craft.read_text(encoding="utf-8")))
    details.append(Table("Provenance", "Every input and product the answer rests on, with its SHA-256.",
                         _provenance(c, products, fmm_table)))
    details.append(Table("How this report was made",
                         "The software, the day (UTC), the machine and the preset of this report; every Parquet "
                         "product and peaks file carries the same block of its own stage under 'provenance' in "
                         "its metadata.",
                         pd.DataFrame(provenance_lines(provenance(c.preset)), columns=["What", "Value"])))

    telemetry = [s for s in sorted(sources) if s not in MODEL_SOURCES]
    surrogate = "surrogate" in telemetry
    banner = (
        pending_text(pending)
        + f"Campaign {c.name} ({c.path.name}{', preset ' + c.preset if c.preset else ''}). "
        + f"Telemetry: {'; '.join(source_label(s) for s in telemetry) or 'none'}. "
        + ("It is a SURROGATE data set made by spinsail's surrogate generator: no craft measured it. "
           if surrogate else "Telemetry as ingested. ")
        + _models_text(c, products, pending)
        + (f"Paper: {c.citation}. " if c.citation else "")
        + " ".join(notes))
    parts = [Part("The answer", answer, rule_text(tolerance)), Part("Figures", figures)]
    if tracks:
        parts.append(tracks_part(tracks))
    parts.append(Part("Details", details))
    write_html(dest, render(f"spinsail validation report: {c.name}", banner, parts))
    return dest
