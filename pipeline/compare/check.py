"""Compare regenerated validation tables with the committed golden tables, as physics, not bits.

Rows are matched by what they mean, (event, source, mode) (and, where one source has several
peaks of one mode or several unmatched ones, their order in frequency), never by rank: two
peaks of nearly equal height may swap ranks while the physics is the same. A number may move
within the tolerance written beside the golden tables in ``tolerances.csv`` (one row per
event, source, mode and column, with its basis): for an MPM row, three standard deviations
of that mode's frequency (and amplitude) across the event's MPM ensemble; for a telemetry
row, its stated 1-sigma frequency uncertainty ``f_unc_hz``. Columns without a row there
use :data:`DEFAULT_TOLERANCES`. Text columns must match exactly.

:func:`derive_tolerances` writes that file from a run's tables and ensemble tables
(``spinsail check --derive``, ``make golden``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core import products

# column -> ("abs", tolerance in the column's unit), ("rel", fraction of the larger value) or
# ("factor", largest ratio of the two values), when tolerances.csv has no row
DEFAULT_TOLERANCES: dict[str, tuple[str, float]] = {
    "f_hz": ("rel", 1e-4),
    "f_norm": ("rel", 1e-4),
    # An uncertainty is itself known to tens of per cent: it may move by a factor.
    "f_unc_hz": ("factor", 2.0),
    "f_start_unc_hz": ("factor", 2.0),
    "amplitude": ("rel", 0.05),
    "spin_rate_hz": ("rel", 1e-4),
    "mode_f_norm": ("abs", 1e-9),
    "dev_from_mode_pct": ("abs", 0.01),
    "paper_f_hz": ("abs", 0.0),
    "paper_f_norm": ("abs", 0.0),
    "dev_from_paper_pct": ("abs", 0.01),
    # Table 2 (the FMM's reproduction of the published table): deterministic, closed form
    "reproduced_over_fspin": ("rel", 1e-9),
    "rel_err": ("abs", 1e-9),
    "nsc": ("rel", 1e-6),
    "i1_over_ix": ("rel", 1e-6),
    "i2_over_i1": ("abs", 0.0),
    # ensemble tables
    "f_norm_mean": ("rel", 1e-3),
    "f_norm_std": ("factor", 2.0),
    "f_hz_mean": ("rel", 1e-3),
    "f_hz_std": ("factor", 2.0),
    "amplitude_mean": ("rel", 0.5),
    "amplitude_std": ("factor", 2.0),
    "f_norm_nominal": ("rel", 1e-3),
}
# Columns that say which row this is, in the order they key it; rank is not among them.
KEYS = ("event", "source", "mode", "i2_over_i1")
# Columns never compared: a peak's rank by height (near-equal peaks swap) and counts that say how
# many members found a mode (compared through the ensemble statistics instead).
IGNORED = {"rank"}
SIGMAS = 3.0  # a tolerance is this many standard deviations
# A tolerance is at least this many times the difference measured between two floating-point
# environments (native and one that rounds differently): one measured difference is one draw of
# how far another CPU's rounding carries a run that amplifies it.
SCATTER_MARGIN = 3.0
# A relative tolerance this large is held as a ratio (a factor) instead: relative to the larger
# value, a tolerance of 1 would pass any value of the same sign.
RELATIVE_AS_FACTOR = 0.5
TOLERANCE_COLUMNS = ["table", "event", "source", "mode", "column", "kind", "tolerance", "basis"]


@dataclass(frozen=True)
class Difference:
    table: str
    row: str
    column: str
    golden: object
    new: object
    allowed: str

    def __str__(self) -> str:
        return f"{self.table} [{self.row}] {self.column}: golden {self.golden} -> new {self.new} ({self.allowed})"


def _within(kind: str, tol: float, a: float, b: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    if math.isnan(a) or math.isnan(b):
        return False
    if kind == "abs":
        return abs(a - b) <= tol
    if kind == "factor":
        if a == b:
            return True
        return a * b > 0 and max(a / b, b / a) <= tol
    return abs(a - b) <= tol * max(abs(a), abs(b))


def difference(kind: str, a: float, b: float) -> float:
    """How far apart ``a`` and ``b`` are in the terms of a tolerance of ``kind`` (0 when equal)."""
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0 if kind != "factor" else 1.0
    if math.isnan(a) or math.isnan(b):
        return math.inf
    if kind == "abs":
        return abs(a - b)
    if kind == "factor":
        return max(a / b, b / a) if a * b > 0 else math.inf
    return abs(a - b) / max(abs(a), abs(b))


def _show(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else (str(int(v)) if v.is_integer() else repr(v))
    return str(v)


def _keyed(frame: pd.DataFrame) -> dict[tuple, pd.Series]:
    """Rows by (key columns..., occurrence): occurrence orders rows of one key by frequency."""
    keys = [k for k in KEYS if k in frame.columns]
    order = [c for c in ("f_norm", "f_hz", "reproduced_over_fspin", "f_norm_mean") if c in frame.columns]
    rows: dict[tuple, pd.Series] = {}
    frame = frame.sort_values(keys + order[:1], kind="stable", na_position="last") if keys else frame
    counts: dict[tuple, int] = {}
    for _, row in frame.iterrows():
        base = tuple(_show(row[k]) for k in keys)
        counts[base] = counts.get(base, 0) + 1
        rows[base + (counts[base],)] = row
    return rows


def _label(frame_keys: list[str], key: tuple) -> str:
    parts = [f"{k}={v}" for k, v in zip(frame_keys, key[:-1], strict=True)]
    return ", ".join(parts + ([f"#{key[-1]}"] if key[-1] > 1 else []))


def load_tolerances(path: Path) -> dict[tuple[str, str, str, str, str], tuple[str, float]]:
    """(table, event, source, mode, column) -> (kind, tolerance) from a tolerances.csv; empty if absent."""
    if not Path(path).is_file():
        return {}
    # keys as text, an empty cell as "" (an ensemble table's rows have no source)
    frame = products.read_csv(path, kind="a tolerances table", hint="derive it with spinsail check --accept",
                              missing="none")
    return tolerance_rules(frame)


def tolerance_rules(frame: pd.DataFrame) -> dict[tuple[str, str, str, str, str], tuple[str, float]]:
    """(table, event, source, mode, column) -> (kind, tolerance) of a tolerances frame (empty cells as "")."""
    return {(r.table, r.event, r.source, r.mode, r.column): (r.kind, float(r.tolerance))
            for r in frame.fillna("").itertuples(index=False)}


def compare_tables(golden: pd.DataFrame, new: pd.DataFrame, name: str,
                   tolerances: dict[tuple[str, str, str, str, str], tuple[str, float]] | None = None
                   ) -> list[Difference]:
    """Every difference beyond tolerance between two tables of the same kind (``name``: the file name)."""
    tolerances = tolerances or {}
    diffs: list[Difference] = []
    for c in golden.columns.difference(new.columns):
        diffs.append(Difference(name, "-", c, "column", "absent", "columns must match"))
    for c in new.columns.difference(golden.columns):
        diffs.append(Difference(name, "-", c, "absent", "column", "columns must match"))
    keys = [k for k in KEYS if k in golden.columns and k in new.columns]
    g, n = _keyed(golden[[c for c in golden.columns if c in new.columns]]), _keyed(new)
    for key in sorted(g.keys() - n.keys()):
        diffs.append(Difference(name, _label(keys, key), "*", "row", "missing", "every golden row must be reproduced"))
    for key in sorted(n.keys() - g.keys()):
        diffs.append(Difference(name, _label(keys, key), "*", "absent", "new row", "no row may appear"))
    for key in sorted(g.keys() & n.keys()):
        gr, nr = g[key], n[key]
        ident = {k: _show(gr[k]) for k in keys}
        for col in golden.columns:
            if col not in new.columns or col in keys or col in IGNORED:
                continue
            a, b = gr[col], nr[col]
            rule = tolerances.get((name, ident.get("event", ""), ident.get("source", ""), ident.get("mode", ""), col))
            rule = rule or DEFAULT_TOLERANCES.get(col)
            if rule is not None:
                kind, tol = rule
                fa = float(a) if not pd.isna(a) else math.nan
                fb = float(b) if not pd.isna(b) else math.nan
                if not _within(kind, tol, fa, fb):
                    diffs.append(Difference(name, _label(keys, key), col, a, b, f"{kind} tolerance {tol:g}"))
            elif not ((pd.isna(a) and pd.isna(b)) or str(a) == str(b)):
                diffs.append(Difference(name, _label(keys, key), col, a, b, "must match exactly"))
    return diffs


def ensemble_tolerances(ensembles: dict[str, pd.DataFrame]) -> list[dict]:
    """Tolerance rows for the ensemble tables' own columns, from their spread (n >= 2 only).

    A mean moves by SIGMAS standard errors (std / sqrt n); member 0's frequency, one draw, by
    SIGMAS standard deviations; a standard deviation by the factor exp(SIGMAS / sqrt(2 (n - 1))),
    SIGMAS of its own relative standard errors; never by less than the default.
    """
    rows = []
    for event, ens in ensembles.items():
        for _, e in ens.iterrows():
            n, f_mean, f_std = int(e["n"]), float(e["f_norm_mean"]), float(e["f_norm_std"])
            if n < 2 or not (np.isfinite(f_std) and f_mean > 0):
                continue
            a_mean, a_std = float(e["amplitude_mean"]), float(e["amplitude_std"])
            rel_se = SIGMAS * f_std / math.sqrt(n) / f_mean
            cols = [("f_norm_mean", rel_se, "standard errors of the mean"),
                    ("f_hz_mean", rel_se, "standard errors of the mean"),
                    ("f_norm_nominal", SIGMAS * f_std / f_mean, "standard deviations (one member)")]
            if a_mean > 0 and np.isfinite(a_std):
                cols.append(("amplitude_mean", SIGMAS * a_std / math.sqrt(n) / a_mean, "standard errors of the mean"))
            # A standard deviation of n draws has a relative standard error 1 / sqrt(2 (n - 1)),
            # taken as the error of its logarithm: it may move by that factor.
            spread = math.exp(SIGMAS / math.sqrt(2 * (n - 1)))
            cols += [(c, spread, "relative standard errors of a standard deviation")
                     for c in ("f_norm_std", "f_hz_std", "amplitude_std")]
            for col, tol, what in cols:
                kind, floor = DEFAULT_TOLERANCES[col]
                basis = f"{SIGMAS:g} {what} of the {n}-member MPM ensemble"
                rows.append({"table": f"ensemble_{event}.csv", "event": event, "source": "", "mode": str(e["mode"]),
                             "column": col, "kind": kind, "tolerance": max(tol, floor),
                             "basis": basis if tol >= floor else f"the default (less than {basis})"})
    return rows


def derive_tolerances(tables: Iterable[Path], ensembles: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Tolerances for the frequency and amplitude columns of each event table's rows.

    Parameters
    ----------
    tables : comparison tables (CSV) of a run.
    ensembles : event -> its ensemble table (:func:`spinsail.pipeline.campaign.ensemble.ensemble_stats`).

    An MPM row's frequency may move by SIGMAS standard deviations of its mode across the
    ensemble (relative, on f_hz and f_norm; the relative deviation columns follow), its
    amplitude by SIGMAS relative standard deviations; a telemetry row's frequency by its own
    f_unc_hz. Rows whose spread is unknown (one member, no peak) keep the defaults.
    """
    rows = []
    for path in tables:
        frame = products.read_csv(path, kind="a CSV table", hint="regenerate it (make validate PRESET=...)")
        if not {"event", "source", "mode", "f_norm"} <= set(frame.columns):
            continue
        for _, r in frame.iterrows():
            event, source, mode = str(r["event"]), str(r["source"]), str(r["mode"])
            rel_f = rel_a = None
            basis = ""
            if source == "mpm" and event in ensembles:
                ens = ensembles[event].set_index("mode")
                if mode in ens.index and ens.loc[mode, "n"] > 1 and np.isfinite(ens.loc[mode, "f_norm_std"]):
                    e = ens.loc[mode]
                    rel_f = SIGMAS * float(e["f_norm_std"]) / float(e["f_norm_mean"])
                    rel_a = SIGMAS * float(e["amplitude_std"]) / float(e["amplitude_mean"])
                    basis = f"{SIGMAS:g} sigma of the {int(e['n'])}-member MPM ensemble"
            elif source in ("flight", "surrogate", "unknown") and np.isfinite(r.get("f_unc_hz", np.nan)):
                rel_f = float(r["f_unc_hz"]) / float(r["f_hz"])
                basis = "the peak's 1-sigma f_unc_hz"
            if rel_f is None:
                continue
            rel_f = max(rel_f, DEFAULT_TOLERANCES["f_norm"][1])
            cols = [("f_hz", "rel", rel_f), ("f_norm", "rel", rel_f)]
            if np.isfinite(r["mode_f_norm"]):
                # dev_from_mode_pct = 100 (f / B - 1): moves by 100 rel_f f / B
                cols.append(("dev_from_mode_pct", "abs", 100.0 * rel_f * float(r["f_norm"]) / float(r["mode_f_norm"])))
            if np.isfinite(r.get("paper_f_hz", np.nan)):
                cols.append(("dev_from_paper_pct", "abs", 100.0 * rel_f * float(r["f_hz"]) / float(r["paper_f_hz"])))
            if rel_a is not None and np.isfinite(rel_a):
                cols.append(("amplitude", "rel", max(rel_a, DEFAULT_TOLERANCES["amplitude"][1])))
            for col, kind, tol in cols:
                rows.append({"table": Path(path).name, "event": event, "source": source, "mode": mode,
                             "column": col, "kind": kind, "tolerance": tol, "basis": basis})
    rows += ensemble_tolerances(ensembles)
    frame = pd.DataFrame(rows, columns=TOLERANCE_COLUMNS)
    # one row per key: the loosest of several peaks of one mode
    return (frame.sort_values("tolerance").drop_duplicates(["table", "event", "source", "mode", "column"],
                                                           keep="last")
            .sort_values(["table", "event", "source", "mode", "column"]).reset_index(drop=True))


def cross_environment_scatter(golden: dict[str, pd.DataFrame], other: dict[str, pd.DataFrame],
                              tolerances: dict[tuple[str, str, str, str, str], tuple[str, float]] | None = None
                              ) -> pd.DataFrame:
    """Every gated value that differs between two runs of the same tables in two floating-point
    environments, with its difference in the terms of its tolerance.

    ``golden`` and ``other``: file name -> table. Rows are matched as :func:`compare_tables`
    matches them. Returns one row per differing value: table, event, source, mode, column,
    both values, the tolerance's kind, the difference and the tolerance now in force.
    """
    tolerances = tolerances or {}
    rows = []
    for name, g_frame in golden.items():
        if name not in other:
            continue
        o_frame = other[name]
        keys = [k for k in KEYS if k in g_frame.columns]
        g, o = _keyed(g_frame), _keyed(o_frame)
        for key in sorted(g.keys() & o.keys()):
            gr, orow = g[key], o[key]
            ident = {k: _show(gr[k]) for k in keys}
            where = (name, ident.get("event", ""), ident.get("source", ""), ident.get("mode", ""))
            for col in g_frame.columns:
                if col not in o_frame.columns or col in keys or col in IGNORED:
                    continue
                rule = tolerances.get(where + (col,)) or DEFAULT_TOLERANCES.get(col)
                if rule is None:
                    continue
                a = float(gr[col]) if not pd.isna(gr[col]) else math.nan
                b = float(orow[col]) if not pd.isna(orow[col]) else math.nan
                d = difference(rule[0], a, b)
                if d != (1.0 if rule[0] == "factor" else 0.0):
                    rows.append({"table": name, "event": where[1], "source": where[2], "mode": where[3],
                                 "column": col, "value": a, "other": b, "kind": rule[0], "difference": d,
                                 "tolerance": rule[1]})
    return pd.DataFrame(rows, columns=["table", "event", "source", "mode", "column", "value", "other", "kind",
                                       "difference", "tolerance"])


def widen_for_scatter(tolerances: pd.DataFrame, scatter: pd.DataFrame, environment: str) -> pd.DataFrame:
    """``tolerances`` with every value that differs across environments given at least
    SCATTER_MARGIN times its measured difference (for a factor: the ratio to that power; a
    relative difference that would need a tolerance of RELATIVE_AS_FACTOR or more is held as a
    ratio)."""
    out = tolerances.set_index(["table", "event", "source", "mode", "column"])
    for r in scatter.itertuples(index=False):
        key = (r.table, r.event, r.source, r.mode, r.column)
        if not math.isfinite(r.difference):
            continue
        kind, d = r.kind, r.difference
        if kind == "rel" and SCATTER_MARGIN * d >= RELATIVE_AS_FACTOR:
            # a relative tolerance near 1 passes any positive value: hold the ratio instead
            kind, d = "factor", 1.0 / (1.0 - d) if d < 1 else math.inf
            if not math.isfinite(d):
                continue
        need = d ** SCATTER_MARGIN if kind == "factor" else SCATTER_MARGIN * d
        current_kind = out.loc[key, "kind"] if key in out.index else r.kind
        current = out.loc[key, "tolerance"] if key in out.index else r.tolerance
        if kind == current_kind and need <= current:
            continue
        basis = f"{SCATTER_MARGIN:g}x its difference between floating-point environments ({environment})"
        out.loc[key, ["kind", "tolerance", "basis"]] = [kind, need, basis]
    return out.reset_index()[TOLERANCE_COLUMNS].sort_values(TOLERANCE_COLUMNS[:5]).reset_index(drop=True)
