"""`spinsail peaks`: ranked spectral peaks, optionally with matrix-pencil modes beside them."""

from __future__ import annotations

import math
from pathlib import Path

import click
import pandas as pd

from spinsail.core.telemetry import source_label
from spinsail.pipeline.analysis import chain
from spinsail.pipeline.analysis.peaks import DEFAULT_FLOOR_FACTOR, DEFAULT_MAX_PEAKS, DEFAULT_REL_PROMINENCE
from spinsail.pipeline.cli.params import FRACTION, NONNEGATIVE, POSITIVE, count, echo_json, option

@click.command()
@click.argument("spectrum_file", metavar="SPECTRUM", type=click.Path(path_type=Path))
@click.option("--axis", type=click.Choice(["wx", "wy"]), help="Rate axis [default: the event's axis, else wx].")
@click.option("--out", type=click.Path(path_type=Path), help="Write the peaks: CSV, or JSON when the name ends .json.")
@click.option("--json", "as_json", is_flag=True, help="Print the peaks as JSON instead of a table.")
@option("--f-min-hz", "f_min_hz", old="--f-min", type=NONNEGATIVE, help=f"Lowest frequency searched [Hz] [default: {chain.DEFAULT_F_MIN_BINS:g}/T].")
@option("--f-max-hz", "f_max_hz", old="--f-max", type=POSITIVE, help="Highest frequency searched [Hz] [default: Nyquist].")
@click.option("--floor-factor", type=NONNEGATIVE, default=DEFAULT_FLOOR_FACTOR, show_default=True,
              help="Prominence threshold as a multiple of the noise floor (median of the spectrum) [1].")
@click.option("--rel-prominence", type=FRACTION, default=DEFAULT_REL_PROMINENCE, show_default=True,
              help="Prominence threshold as a fraction of the highest peak [1].")
@click.option("--min-prominence", type=NONNEGATIVE, default=0.0, show_default=True,
              help="Absolute prominence threshold [rad/s, or (rad/s)^2/Hz for a PSD].")
@click.option("--max-peaks", type=count(1), default=DEFAULT_MAX_PEAKS, show_default=True, help="Peaks reported at most.")
@click.option("--modal", "modal_window", type=click.Path(path_type=Path),
              help="Window file the spectrum was taken from: also estimate modes by matrix pencil and put each "
                   "mode's frequency [Hz] and damping ratio [1] beside its FFT peak.")
@option("--modal-f-max-hz", "modal_f_max", old="--modal-f-max", type=POSITIVE,
              help="Highest mode frequency [Hz] for the matrix pencil [default: 1.25 x the highest peak].")
def peaks(spectrum_file, axis, out, as_json, f_min_hz, f_max_hz, floor_factor, rel_prominence, min_prominence,
          max_peaks, modal_window, modal_f_max) -> None:
    """Peaks of SPECTRUM (a file from spinsail spectrum), ranked by height, with sub-bin frequencies.

    Columns: rank, f_hz [Hz], f_norm [f / spin rate], amplitude [rad/s], prominence [rad/s],
    f_unc_hz [Hz, 1 sigma: noise, interpolation bias, leakage, gaps]; with --modal also f_start_unc_hz
    [Hz, the spread over window starts], mode_f_hz [Hz], mode_f_norm, mode_zeta [1].
    """
    params = chain.PeakParams(axis, f_min_hz, f_max_hz, floor_factor, rel_prominence, min_prominence, max_peaks,
                               modal_f_max)
    table, doc = chain.pick_peaks(spectrum_file, out, params, modal_window=modal_window)
    if as_json:
        echo_json(doc, indent=2, sort_keys=True)
        return
    click.echo(_text(table, doc))
    if out is not None:
        click.echo(f"  -> {out}")


def _text(table: pd.DataFrame, doc: dict) -> str:
    label = f" [{source_label(doc['source'])}]" if doc["source"] == "surrogate" else ""
    head = f"peaks of {doc['axis']}{label}, spin {doc['spin_rate_hz']:.6g} Hz, resolution 1/T {doc['resolution_hz']:.4g} Hz"
    unit = doc["columns"]["amplitude"]
    cols = [("rank", "rank", "{:d}"), ("f_hz", "f [Hz]", "{:.6f}"), ("f_norm", "f/f_spin", "{:.4f}"),
            ("amplitude", f"amplitude [{unit}]", "{:.4g}"), ("prominence", f"prominence [{unit}]", "{:.4g}"),
            ("f_unc_hz", "f_unc [Hz]", "{:.2g}")]
    if "mode_f_hz" in table.columns:
        cols += [("mode_f_hz", "mode f [Hz]", "{:.6f}"), ("mode_zeta", "mode zeta", "{:.4g}")]
    rows = [[h for _, h, _ in cols]]
    for rec in table.to_dict(orient="records"):
        rows.append(["-" if isinstance(rec[c], float) and not math.isfinite(rec[c]) else fmt.format(rec[c])
                     for c, _, fmt in cols])
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    lines = [head] + ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    if table.empty:
        lines.append("(no peak above the prominence threshold)")
    return "\n".join(lines)
