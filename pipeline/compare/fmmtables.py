"""FMM products: the reproduction of a published mode table (the paper's Table 2) and mode sweeps.

Both are CSV (for machines, every float written exactly) and, for the table, Markdown.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core import products
from spinsail.sim import fmm


def table2_rows(fit: fmm.Table2Fit) -> list[dict]:
    """One row per (I2/I1, mode) of a Table 2 fit: printed [f/f_spin], reproduced, relative error."""
    rows = []
    for i, q in enumerate(fit.i2_over_i1):
        for j, name in enumerate(fmm.MODE_NAMES):
            rows.append({"i2_over_i1": q, "mode": name, "printed_over_fspin": fit.printed_text[i][j],
                         "reproduced_over_fspin": fit.reproduced[i][j], "rel_err": fit.rel_err[i][j],
                         "within_printed_digits": fit.within_printed_digits[i][j],
                         "nsc": fit.nsc, "i1_over_ix": fit.i1_over_ix})
    return rows


def table2_markdown(fit: fmm.Table2Fit, citation: str = "the paper") -> str:
    lines = ["# Table 2 reproduced by the FMM", "",
             f"{citation}, Table 2, against the FMM with one pair of body-inertia",
             f"ratios fitted to all twelve entries (least squares of relative errors): "
             f"Nsc = Iz/Ix = {fit.nsc:.6g}, I1/Ix = {fit.i1_over_ix:.6g}.",
             f"Worst relative error {fit.worst_rel_err:.3g}; every entry matches its printed digits: "
             f"{'yes' if fit.all_within_printed_digits else 'NO'}. Frequencies in units of the spin rate (f / f_spin).",
             "", "| I2/I1 | mode | printed | FMM | rel. error | matches printed digits |",
             "|---|---|---|---|---|---|"]
    for r in table2_rows(fit):
        lines.append(f"| {r['i2_over_i1']:g} | {r['mode']} | {r['printed_over_fspin']} | "
                     f"{r['reproduced_over_fspin']:.5g} | {r['rel_err']:+.2e} | "
                     f"{'yes' if r['within_printed_digits'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def rows_frame(rows: Sequence[dict]) -> pd.DataFrame:
    """Rows (dicts of one set of keys) as a frame, columns in the first row's order, None as a missing value."""
    return pd.DataFrame(list(rows), columns=list(rows[0]))


def write_rows(path: Path, rows: Sequence[dict]) -> Path:
    """An FMM table as CSV, every float exact (:func:`spinsail.core.products.exact_float`)."""
    return products.write_csv(path, rows_frame(rows), float_format=products.exact_float)


def write_table2(fit: fmm.Table2Fit, out_dir: Path, citation: str = "the paper") -> tuple[Path, Path]:
    """Write ``table2_fmm.csv`` and ``table2_fmm.md`` into ``out_dir``."""
    csv_path, md_path = Path(out_dir) / "table2_fmm.csv", Path(out_dir) / "table2_fmm.md"
    write_rows(csv_path, table2_rows(fit))
    products.write_markdown(md_path, table2_markdown(fit, citation))
    return csv_path, md_path


def sweep_column(mode: str, unit: str) -> str:
    """The column of a mode sweep that holds ``mode`` in ``unit`` (``over_fspin`` or ``hz``)."""
    return f"{mode.lower()}_{unit}"


def mode_sweep(nsc: float, i1_over_ix: float, points: int, spin_hz: float | None = None) -> list[dict]:
    """The FMM's modes [f / f_spin] (and [Hz] at ``spin_hz``) at ``points`` values of I2/I1 inside (0, 1).

    One column per mode and unit, named by :func:`sweep_column` (``b0_over_fspin``, ``b0_hz``, ...).
    """
    rows = []
    for q in np.linspace(0.0, 1.0, points + 2)[1:-1]:
        m = fmm.modes(fmm.FmmParams(float(q), nsc, i1_over_ix))
        row = {"i2_over_i1": float(q), "nsc": nsc, "i1_over_ix": i1_over_ix, "stable": m.stable,
               **{sweep_column(n, "over_fspin"): m.get(n) for n in m.names}}
        if spin_hz is not None:
            f = fmm.mode_frequencies_hz(m, spin_hz) or (None,) * len(m.names)
            row.update({sweep_column(n, "hz"): v for n, v in zip(m.names, f, strict=True)})
        rows.append(row)
    return rows


def write_mode_sweep(rows: Sequence[dict], csv_path: Path) -> Path:
    """Write :func:`mode_sweep`'s rows as ``fmm_sweep.csv`` (empty cells where a mode is unstable)."""
    return write_rows(Path(csv_path), rows)
