"""`spinsail peaks`: ranked spectral peaks, optionally with matrix-pencil modes beside them."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import click
import numpy as np
import pandas as pd

from spinsail.core.atomic import write_text
from spinsail.core.errors import InputError
from spinsail.pipeline import modal
from spinsail.pipeline import peaks as pk
from spinsail.pipeline.products import json_safe, read_spectrum, read_window
from spinsail.pipeline.cli import params as P
from spinsail.pipeline import guards

DEFAULT_F_MIN_BINS = 5.0  # below 5/T the detrending residue of the bias wander dominates
MODE_COLUMNS = ("mode_f_hz", "mode_f_norm", "mode_zeta")


def peak_table(spectrum: pd.DataFrame, smeta: dict, axis: str, *, f_min_hz: float | None, f_max_hz: float | None,
               floor_factor: float, rel_prominence: float, min_prominence: float, max_peaks: int) -> pd.DataFrame:
    """Peaks of one axis of a spectrum product as a table with PEAK_COLUMNS (+ half_width_hz)."""
    power = smeta["quantity"] == "psd"
    column = f"{'psd' if power else 'amp'}_{axis}"
    if column not in spectrum.columns:
        raise InputError(f"axis {axis!r}: the spectrum has no column {column}; choose wx or wy")
    phase = spectrum[f"phase_{axis}"].to_numpy() if f"phase_{axis}" in spectrum.columns else None
    resolution = float(smeta["resolution_hz"])
    result = pk.find_spectral_peaks(
        spectrum["f_hz"].to_numpy(), spectrum[column].to_numpy(), float(smeta["bin_hz"]), resolution,
        float(smeta["noise_spread_s"]), phase=phase, taper=smeta["taper"], power=power,
        f_min_hz=DEFAULT_F_MIN_BINS * resolution if f_min_hz is None else f_min_hz,
        f_max_hz=math.inf if f_max_hz is None else f_max_hz,
        floor_factor=floor_factor, rel_prominence=rel_prominence, min_prominence=min_prominence,
        max_peaks=max_peaks,
    )
    table = pd.DataFrame(result)
    table.insert(2, "f_norm", table["f_hz"] / float(smeta["spin_rate_hz"]))
    return table


def _units(smeta: dict) -> dict[str, str]:
    value_unit = "(rad/s)^2/Hz" if smeta["quantity"] == "psd" else "rad/s"
    return {"rank": "1 (1 = highest)", "f_hz": "Hz", "f_norm": "1 (f / spin rate)", "amplitude": value_unit,
            "prominence": value_unit, "f_unc_hz": "Hz (1 sigma)", "half_width_hz": "Hz",
            "mode_f_hz": "Hz", "mode_f_norm": "1", "mode_zeta": "1 (damping ratio)"}


@click.command()
@click.argument("spectrum_file", metavar="SPECTRUM", type=click.Path(path_type=Path))
@click.option("--axis", type=click.Choice(["wx", "wy"]), help="Rate axis [default: the event's axis, else wx].")
@click.option("--out", type=click.Path(path_type=Path), help="Write the peaks: CSV, or JSON when the name ends .json.")
@click.option("--json", "as_json", is_flag=True, help="Print the peaks as JSON instead of a table.")
@click.option("--f-min", "f_min_hz", type=P.NONNEGATIVE, help=f"Lowest frequency searched [Hz] [default: {DEFAULT_F_MIN_BINS:g}/T].")
@click.option("--f-max", "f_max_hz", type=P.POSITIVE, help="Highest frequency searched [Hz] [default: Nyquist].")
@click.option("--floor-factor", type=P.NONNEGATIVE, default=pk.DEFAULT_FLOOR_FACTOR, show_default=True,
              help="Prominence threshold as a multiple of the noise floor (median of the spectrum) [1].")
@click.option("--rel-prominence", type=P.FRACTION, default=pk.DEFAULT_REL_PROMINENCE, show_default=True,
              help="Prominence threshold as a fraction of the highest peak [1].")
@click.option("--min-prominence", type=P.NONNEGATIVE, default=0.0, show_default=True,
              help="Absolute prominence threshold [rad/s, or (rad/s)^2/Hz for a PSD].")
@click.option("--max-peaks", type=P.count(1), default=pk.DEFAULT_MAX_PEAKS, show_default=True, help="Peaks reported at most.")
@click.option("--modal", "modal_window", type=click.Path(path_type=Path),
              help="Window file the spectrum was taken from: also estimate modes by matrix pencil and put each "
                   "mode's frequency [Hz] and damping ratio [1] beside its FFT peak.")
@click.option("--modal-f-max", type=P.POSITIVE,
              help="Highest mode frequency [Hz] for the matrix pencil [default: 1.25 x the highest peak].")
def peaks(spectrum_file, axis, out, as_json, f_min_hz, f_max_hz, floor_factor, rel_prominence, min_prominence,
          max_peaks, modal_window, modal_f_max) -> None:
    """Peaks of SPECTRUM (a file from spinsail spectrum), ranked by height, with sub-bin frequencies.

    Columns: rank, f_hz [Hz], f_norm [f / spin rate], amplitude [rad/s], prominence [rad/s],
    f_unc_hz [Hz, 1 sigma]; with --modal also mode_f_hz [Hz], mode_f_norm, mode_zeta [1].
    """
    spectrum, smeta = read_spectrum(spectrum_file)
    guards.output_not_input(out, "--out", [spectrum_file, modal_window])
    axis = axis or smeta.get("axis") or "wx"
    table = peak_table(spectrum, smeta, axis, f_min_hz=f_min_hz, f_max_hz=f_max_hz, floor_factor=floor_factor,
                       rel_prominence=rel_prominence, min_prominence=min_prominence, max_peaks=max_peaks)
    modes = None
    if modal_window is not None:
        modes = _modal(modal_window, smeta, axis, table, modal_f_max)
        matched = modal.match_modes(table["f_hz"].to_numpy(),
                                    np.maximum(3.0 * table["f_unc_hz"].to_numpy(), float(smeta["resolution_hz"])), modes)
        table["mode_f_hz"] = matched["mode_f_hz"]
        table["mode_f_norm"] = matched["mode_f_hz"] / float(smeta["spin_rate_hz"])
        table["mode_zeta"] = matched["mode_zeta"]
    columns = list(pk.PEAK_COLUMNS) + ([c for c in MODE_COLUMNS] if modes is not None else [])
    doc = json_safe({
        "product": "peaks",
        "source": smeta["source"],
        "notes": smeta.get("notes"),
        "spectrum_file": str(spectrum_file),
        "axis": axis,
        "method": smeta["method"],
        "spin_rate_hz": smeta["spin_rate_hz"],
        "resolution_hz": smeta["resolution_hz"],
        "event": (smeta.get("window") or {}).get("event"),
        "units": {c: _units(smeta)[c] for c in columns},
        "peaks": table[columns].to_dict(orient="records"),
        "modes": None if modes is None else pd.DataFrame(modes).to_dict(orient="records"),
    })
    if out is not None:
        if Path(out).suffix == ".json":
            write_text(out, json.dumps(doc, indent=2, sort_keys=True) + "\n")
        else:
            write_text(out, _csv(table[columns], doc))
    if as_json:
        click.echo(json.dumps(doc, indent=2, sort_keys=True))
        return
    click.echo(_text(table[columns], doc))
    if out is not None:
        click.echo(f"  -> {out}")


def _modal(window_file: Path, smeta: dict, axis: str, table: pd.DataFrame, f_max: float | None) -> dict:
    frame, wmeta = read_window(window_file)
    recorded = smeta.get("window") or {}
    for key in ("start_s", "duration_s", "raw_file"):
        if recorded.get(key) != wmeta.get(key):
            raise InputError(f"{window_file}: not the window the spectrum was taken from ({key} "
                             f"{wmeta.get(key)!r} vs {recorded.get(key)!r}); give --modal {smeta.get('window_file')}")
    if table.empty:
        raise InputError("no FFT peaks to put modes beside; lower --floor-factor or --rel-prominence")
    if f_max is None:
        f_max = min(1.25 * float(table["f_hz"].max()), 0.45 / float(wmeta["sample_period_s"]))
    return modal.estimate_modes(frame[axis].to_numpy(), float(wmeta["sample_period_s"]), f_max, len(table))


def _csv(table: pd.DataFrame, doc: dict) -> str:
    buf = io.StringIO()
    label = "SURROGATE telemetry, not flight data; " if doc["source"] == "surrogate" else ""
    buf.write(f"# spinsail peaks of {doc['axis']} ({label}source {doc['source']}), spin {doc['spin_rate_hz']:.6g} Hz\n")
    buf.write("# units: " + ", ".join(f"{k} [{v}]" for k, v in doc["units"].items()) + "\n")
    table.to_csv(buf, index=False, float_format="%.9g")
    return buf.getvalue()


def _text(table: pd.DataFrame, doc: dict) -> str:
    label = " [SURROGATE telemetry, not flight data]" if doc["source"] == "surrogate" else ""
    head = f"peaks of {doc['axis']}{label}, spin {doc['spin_rate_hz']:.6g} Hz, resolution 1/T {doc['resolution_hz']:.4g} Hz"
    unit = doc["units"]["amplitude"]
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
