"""A verdict per event and mode: does each model explain the telemetry's peak?

One row per mode of one event (the FMM's modes, then any line the campaign expects), built from the event's comparison table
(:func:`spinsail.pipeline.compare.match.event_table`'s frame): the telemetry's peak with its
one-sigma uncertainty, the MPM's mean, standard deviation and number of runs, the FMM in
the paper's form and in the exact hinged-line form, the published values the campaign
gives, each model's deviation from the telemetry in per cent and in sigma, and a verdict.

The rule (also in ``docs/validation.md``), for a model value ``f_M`` against the
telemetry's peak ``f_T`` of the same mode, all in f / f_spin:

- ``no peak``: the telemetry, or the MPM, has no peak assigned to the mode.
- ``Delta = f_M - f_T``; ``sigma_c = sqrt(sigma_T^2 + sigma_M^2)``, with ``sigma_T`` the
  peak's ``sqrt(f_unc_hz^2 + f_start_unc_hz^2) / spin_rate_hz`` (:func:`telemetry_sigma`) and ``sigma_M`` the MPM ensemble's standard deviation
  (known only for n >= 2 runs) or 0 for the FMM (a closed-form function of the mass model).
- ``consistent``: ``|Delta| <= tau |f_T|`` (the campaign's model tolerance), or
  ``sigma_c`` is known and ``|Delta| <= 3 sigma_c``.
- ``inconsistent``: ``sigma_c`` is known and ``|Delta|`` exceeds both.
- ``not enough data``: beyond the tolerance but ``sigma_c`` unknown (an MPM of one run,
  ``n = 1, spread unknown``, or a peak without ``f_unc_hz``): a spread might explain it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core import products
from spinsail.core.errors import InputError
from spinsail.core.telemetry import source_label
from spinsail.pipeline.compare import match
from spinsail.pipeline.compare import tables

CONSISTENT = "consistent"
INCONSISTENT = "inconsistent"
NO_PEAK = "no peak"
NOT_ENOUGH_DATA = "not enough data"
VERDICTS = (CONSISTENT, INCONSISTENT, NO_PEAK, NOT_ENOUGH_DATA)
N_SIGMA = 3.0  # |Delta| within this many combined sigmas is consistent
DEFAULT_MODEL_TOLERANCE = 0.02  # [1] relative; see docs/validation.md for why 2 %
MODELS = ("mpm", "fmm", "fmm_exact")  # the compared models, as column prefixes
MODEL_SOURCES = ("mpm", "fmm", match.EXPECTED_SOURCE)  # event-table sources that are not telemetry

# Columns of a verdict table and their units ("" for text and counts).
VERDICT_COLUMNS = {
    "event": "",
    "mode": "",
    "telemetry_source": "",  # the telemetry's source: surrogate | flight | mpm (a mapping's [dataset] source)
    "spin_rate_hz": "Hz",  # the telemetry's spin rate in the window
    "telemetry_f_norm": "f/f_spin",  # the telemetry's peak assigned to the mode
    "telemetry_sigma": "f/f_spin",  # its one-sigma uncertainty
    "mpm_f_norm": "f/f_spin",  # mean over the MPM runs
    "mpm_sigma": "f/f_spin",  # standard deviation over the runs (empty for n < 2)
    "mpm_n": "",  # number of MPM runs with a peak for the mode
    "fmm_f_norm": "f/f_spin",  # FMM, the paper's form (an expected line: the campaign's value)
    "fmm_exact_f_norm": "f/f_spin",  # FMM, exact hinged-line flap inertia (an expected line: the same value)
    "paper_flight_f_norm": "f/f_spin",  # published values the campaign gives: the paper's flight, MPM, FMM
    "paper_mpm_f_norm": "f/f_spin",
    "paper_fmm_f_norm": "f/f_spin",
    "mpm_dev_pct": "%",  # 100 (model - telemetry) / telemetry
    "mpm_dev_sigma": "sigma",  # (model - telemetry) / sigma_c
    "mpm_verdict": "",
    "fmm_dev_pct": "%",
    "fmm_dev_sigma": "sigma",
    "fmm_verdict": "",
    "fmm_exact_dev_pct": "%",
    "fmm_exact_dev_sigma": "sigma",
    "fmm_exact_verdict": "",
    "telemetry_dev_paper_pct": "%",  # telemetry against the paper's published flight value
    "telemetry_dev_paper_sigma": "sigma",  # in the telemetry's sigma
    "mpm_dev_paper_pct": "%",  # MPM mean against the published MPM value
    "model_tolerance": "1",  # tau, relative
}


@dataclass(frozen=True)
class Estimate:
    """A value with its spread: mean [f/f_spin], standard deviation [f/f_spin] (NaN: unknown), count."""

    mean: float
    sigma: float
    n: int

    @classmethod
    def of(cls, values) -> Estimate:
        """Mean and sample standard deviation (ddof 1) of ``values``; NaN spread for fewer than two."""
        v = np.asarray([x for x in values if math.isfinite(x)], dtype=np.float64)
        if v.size == 0:
            return cls(math.nan, math.nan, 0)
        return cls(float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan, int(v.size))


@dataclass(frozen=True)
class Comparison:
    """A model value against the telemetry: deviation [%], deviation [sigma], verdict."""

    dev_pct: float
    dev_sigma: float
    verdict: str


def compare(model: float, model_sigma: float, telemetry: float, telemetry_sigma: float,
            tolerance: float) -> Comparison:
    """Apply the verdict rule to one model value against one telemetry peak.

    Parameters
    ----------
    model, telemetry : the two frequencies [f/f_spin]; NaN where there is no peak.
    model_sigma, telemetry_sigma : their one-sigma uncertainties [f/f_spin]; NaN where unknown.
    tolerance : the model tolerance tau, relative to the telemetry's value [1].
    """
    if not (math.isfinite(model) and math.isfinite(telemetry)):
        return Comparison(math.nan, math.nan, NO_PEAK)
    delta = model - telemetry
    sigma_c = math.hypot(telemetry_sigma, model_sigma)  # NaN if either is unknown
    known = math.isfinite(sigma_c) and sigma_c > 0
    dev_sigma = delta / sigma_c if known else math.nan
    if abs(delta) <= tolerance * abs(telemetry) or (known and abs(delta) <= N_SIGMA * sigma_c):
        verdict = CONSISTENT
    elif known:
        verdict = INCONSISTENT
    else:
        verdict = NOT_ENOUGH_DATA
    return Comparison(100.0 * delta / telemetry, dev_sigma, verdict)


def _chosen(rows: pd.DataFrame, mode: str, strategy: str) -> pd.Series | None:
    """The row that stands for ``mode`` among one source's rows, by the matching strategy."""
    cand = rows[rows["mode"] == mode]
    if cand.empty:
        return None
    if strategy == "highest":
        return cand.loc[cand["amplitude"].astype(float).idxmax()]
    return cand.loc[cand["dev_from_mode_pct"].astype(float).abs().idxmin()]


def telemetry_source(table: pd.DataFrame) -> str:
    """The name of the event table's telemetry source (the first source that is not a model)."""
    names = [s for s in dict.fromkeys(table["source"]) if s not in MODEL_SOURCES]
    if not names:
        raise InputError(f"the event table has no telemetry rows (only sources {', '.join(MODEL_SOURCES)})")
    return names[0]


def mpm_estimates(table: pd.DataFrame, modes: Sequence[str], strategy: str = match.DEFAULT_STRATEGY
                  ) -> dict[str, Estimate]:
    """Per mode, the MPM's mean, standard deviation and n from an event table's ``mpm`` rows.

    Rows of several runs carry a ``run`` column (one value per ensemble member); each run's
    chosen peak of a mode counts once. Without it the rows are one run (n = 1, spread unknown).
    """
    rows = table[table["source"] == "mpm"]
    runs = [rows[rows["run"] == r] for r in dict.fromkeys(rows["run"])] if "run" in rows.columns else [rows]
    out = {}
    for m in modes:
        values = []
        for run in runs:
            row = _chosen(run, m, strategy)
            if row is not None:
                values.append(float(row["f_norm"]))
        out[m] = Estimate.of(values)
    return out


def verdict_table(table: pd.DataFrame, modes: Mapping[str, float], exact_modes: Mapping[str, float], *,
                  strategy: str = match.DEFAULT_STRATEGY, tolerance: float = DEFAULT_MODEL_TOLERANCE,
                  references: Sequence[match.Reference] = (), mpm: Mapping[str, Estimate] | None = None,
                  lines: Mapping[str, float] | None = None) -> pd.DataFrame:
    """The verdict table of one event: one row per mode, then one per expected line.

    Parameters
    ----------
    table : the event's comparison table (columns of :data:`spinsail.core.schemas.MATCH_COLUMNS`).
    modes : FMM modes in the paper's form, name -> f/f_spin [1].
    exact_modes : FMM modes with the exact hinged-line flap inertia, name -> f/f_spin [1].
    strategy : the matching strategy that chose one peak per mode (``nearest`` or ``highest``).
    tolerance : the model tolerance tau [1], relative.
    references : published values; where empty, the table's ``paper_f_norm`` column is used.
    mpm : per mode, the MPM ensemble's estimate; default: from the table's ``mpm`` rows.
    lines : lines the event is expected to show, name -> f/f_spin [1] (:func:`match.event_table`'s ``lines``):
        judged like modes, the line's own value standing in both FMM columns.

    Returns
    -------
    pandas.DataFrame with the columns of :data:`VERDICT_COLUMNS`.
    """
    if not 0 < tolerance < 1:
        raise ValueError(f"model tolerance {tolerance!r}: a fraction between 0 and 1")
    events = list(dict.fromkeys(table["event"]))
    if len(events) != 1:
        raise InputError(f"a verdict table is of one event; the comparison table has {len(events)}")
    tel_name = telemetry_source(table)
    tel = table[table["source"] == tel_name]
    spin = float(tel["spin_rate_hz"].iloc[0]) if len(tel) else math.nan
    lines = match.expected_lines(modes, lines)
    model, exact = {**modes, **lines}, {**exact_modes, **lines}
    names = list(model)
    est = dict(mpm) if mpm is not None else mpm_estimates(table, names, strategy)
    rows = []
    for m in names:
        peak = _chosen(tel, m, strategy)
        f_t = float(peak["f_norm"]) if peak is not None else math.nan
        s_t = telemetry_sigma(peak) if peak is not None else math.nan
        e = est.get(m, Estimate(math.nan, math.nan, 0))
        paper = {src: _published(references, table, tel_name if src == "flight" else src, m)
                 for src in ("flight", "mpm", "fmm")}
        cmp = {"mpm": compare(e.mean, e.sigma if e.n > 1 else math.nan, f_t, s_t, tolerance),
               "fmm": compare(float(model[m]), 0.0, f_t, s_t, tolerance),
               "fmm_exact": compare(float(exact[m]), 0.0, f_t, s_t, tolerance)}
        row = {"event": events[0], "mode": m, "telemetry_source": tel_name, "spin_rate_hz": spin,
               "telemetry_f_norm": f_t, "telemetry_sigma": s_t, "mpm_f_norm": e.mean, "mpm_sigma": e.sigma,
               "mpm_n": e.n, "fmm_f_norm": float(model[m]), "fmm_exact_f_norm": float(exact[m]),
               "paper_flight_f_norm": paper["flight"], "paper_mpm_f_norm": paper["mpm"],
               "paper_fmm_f_norm": paper["fmm"]}
        for k, c in cmp.items():
            row.update({f"{k}_dev_pct": c.dev_pct, f"{k}_dev_sigma": c.dev_sigma, f"{k}_verdict": c.verdict})
        row["telemetry_dev_paper_pct"] = 100.0 * (f_t - paper["flight"]) / paper["flight"]
        row["telemetry_dev_paper_sigma"] = (f_t - paper["flight"]) / s_t if s_t > 0 else math.nan
        row["mpm_dev_paper_pct"] = 100.0 * (e.mean - paper["mpm"]) / paper["mpm"]
        row["model_tolerance"] = tolerance
        rows.append(row)
    frame = pd.DataFrame(rows, columns=list(VERDICT_COLUMNS))
    frame["mpm_n"] = frame["mpm_n"].astype(int)
    return frame


def telemetry_sigma(peak: Mapping) -> float:
    """A telemetry peak's one sigma [f/f_spin]: its spectral ``f_unc_hz`` and, where the peak has
    one, its window-start sensitivity ``f_start_unc_hz``, in quadrature, over the spin rate."""
    start = float(peak.get("f_start_unc_hz", math.nan))
    spectral = float(peak["f_unc_hz"])
    total = math.hypot(spectral, start) if math.isfinite(start) else spectral
    return total / float(peak["spin_rate_hz"])


def _published(references: Sequence[match.Reference], table: pd.DataFrame, source: str, mode: str) -> float:
    """The published f/f_spin of a source's mode: from the references, else the event table's column."""
    want = match.REFERENCE_SOURCE.get(source, source)
    for r in references:
        if r.source == want and r.mode == mode:
            return float(r.f_norm)
    if references:
        return math.nan
    rows = table[(table["source"] == source) & (table["mode"] == mode)]["paper_f_norm"].dropna()
    return float(rows.iloc[0]) if len(rows) else math.nan


# ---- writer and reader ---------------------------------------------------------------------------

def csv_header(frame: pd.DataFrame) -> str:
    """The comment above a verdict CSV (a ``#`` line): whose telemetry the table judges, what paper_flight_* is."""
    sources = list(dict.fromkeys(frame["telemetry_source"])) if len(frame) else []
    telemetry = "; ".join(f"{source_label(s)} (source {s})" for s in sources) or "none"
    return (f"spinsail verdict per mode; telemetry: {telemetry}; telemetry_*: its peaks; "
            "paper_flight_f_norm: the paper's published flight values")


def to_csv_text(frame: pd.DataFrame) -> str:
    """The verdict CSV as :func:`write_verdict` writes it."""
    return products.csv_text(frame[list(VERDICT_COLUMNS)], header_comment=csv_header(frame))


def _cell(v, col: str) -> str:
    if v is None or (not isinstance(v, str) and pd.isna(v)):
        return ""
    if isinstance(v, float | np.floating):
        if col.endswith("_pct"):
            return f"{v:+.2f}"
        if col.endswith("_sigma") and "dev" in col:
            return f"{v:+.3g}"
        return f"{v:.6g}"
    return str(v)


def to_markdown(frame: pd.DataFrame, caption: str) -> str:
    """A Markdown table with units in the header and a caption above."""
    headers = [f"{c} [{u}]" if u else c for c, u in VERDICT_COLUMNS.items()]
    lines = [caption, "", "| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for _, row in frame[list(VERDICT_COLUMNS)].iterrows():
        lines.append("| " + " | ".join(_cell(row[c], c) for c in VERDICT_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def write_verdict(frame: pd.DataFrame, out_stem: Path, caption: str) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` and ``<stem>.md`` atomically."""
    return tables.write_table(frame, out_stem, caption, columns=VERDICT_COLUMNS, header_comment=csv_header(frame),
                              markdown=to_markdown)


def read_verdict(path: Path) -> tuple[pd.DataFrame, str]:
    """A verdict table as :func:`write_verdict` wrote it: (frame, caption from the Markdown beside it)."""
    hint = "rerun spinsail validate"
    frame = products.read_csv(path, kind="a verdict table", hint=hint, columns=VERDICT_COLUMNS, missing="empty")
    for c in VERDICT_COLUMNS:
        if c.endswith("_verdict"):
            bad = sorted(set(frame[c].dropna()) - set(VERDICTS))
            if bad:
                raise InputError(f"{path}: column {c}: {bad[0]!r} is not a verdict ({', '.join(VERDICTS)})")
    return frame, tables.read_caption(path, hint)
