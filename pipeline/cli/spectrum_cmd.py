"""`spinsail spectrum`: amplitude spectrum (FFT) or Welch PSD of a window's transverse rates."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import click
import numpy as np
import pandas as pd
import pyarrow as pa

from spinsail.core.errors import InputError
from spinsail.pipeline import spectrum as sp
from spinsail.pipeline.products import SPECTRUM_COLUMNS, json_safe, read_window, write_product
from spinsail.pipeline.cli import params as P
from spinsail.pipeline import guards

AXES = ("wx", "wy")


def spectrum_columns(method: str) -> dict:
    cols = dict(SPECTRUM_COLUMNS)
    for axis in AXES:
        if method == "fft":
            cols[f"amp_{axis}"] = (pa.float64(), "rad/s")  # amplitude spectrum: a steady sinusoid's amplitude
            cols[f"phase_{axis}"] = (pa.float64(), "rad")  # time origin at the window's first sample
        else:
            cols[f"psd_{axis}"] = (pa.float64(), "(rad/s)^2/Hz")
    return cols


@click.command()
@click.argument("window_file", metavar="WINDOW", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path),
              help="Spectrum Parquet to write [default: outputs/spectra/<window name>.parquet].")
@click.option("--method", type=click.Choice(["fft", "welch"]), default="fft", show_default=True,
              help="fft: amplitude spectrum [rad/s]; welch: power spectral density [(rad/s)^2/Hz].")
@click.option("--taper", type=click.Choice(sp.TAPERS), default="hann", show_default=True, help="Taper (window function).")
@click.option("--pad", type=P.FiniteFloat(1.0, P.MAX_PAD), default=sp.DEFAULT_PAD, show_default=True,
              help="Zero padding factor [1]: the FFT length is at least pad x the samples.")
@click.option("--segment", "segment_s", type=P.POSITIVE,
              help="Welch segment length [s] [default: a quarter of the window].")
@click.option("--resolution", "resolution_hz", type=P.POSITIVE,
              help="Frequency resolution [Hz] the analysis must reach; a shorter window (or segment) is refused.")
@click.option("--spin-hz", type=P.POSITIVE,
              help="Spin rate [Hz] to normalise by, instead of the window's estimate (mean wz).")
@click.option("--json", "as_json", is_flag=True, help="Print the spectrum's metadata as JSON.")
def spectrum(window_file, out, method, taper, pad, segment_s, resolution_hz, spin_hz, as_json) -> None:
    """Spectrum of wx and wy in WINDOW (a file from spinsail window): frequency in Hz and in units of the spin rate."""
    frame, wmeta = read_window(window_file)
    guards.finite_columns(frame, AXES, window_file, "cut the window again with spinsail window")
    if spin_hz is not None:
        if not spin_hz > 0:
            raise InputError(f"--spin-hz {spin_hz:g}: give a positive spin rate in Hz")
        spin, spin_from = float(spin_hz), "option --spin-hz"
    else:
        spin, spin_from = wmeta.get("spin_rate_hz"), "window (mean wz)"
        if spin is None or not math.isfinite(spin) or spin <= 0:
            residual = (wmeta.get("spin") or {}).get("residual_rad_s")
            raise InputError(
                f"{window_file}: no spin to normalise by (the window's mean wz is indistinguishable from zero, "
                f"residual {residual:.3g} rad/s); give the spin rate with --spin-hz [Hz]"
            )
    dt = float(wmeta["sample_period_s"])
    duration = float(wmeta["duration_s"])
    if method == "fft":
        guards.spectrum_memory(len(frame), pad, window_file)
        sp.check_resolution(duration, resolution_hz, taper, f"window {window_file}")
        data: dict[str, np.ndarray] = {}
        for axis in AXES:
            f, spec, info = sp.amplitude_spectrum(frame[axis].to_numpy(), dt, taper, pad)
            data[f"amp_{axis}"] = np.abs(spec)
            data[f"phase_{axis}"] = np.angle(spec)
    else:
        seg = segment_s if segment_s is not None else sp.DEFAULT_WELCH_SEGMENT_FRACTION * duration
        sp.check_resolution(seg, resolution_hz, taper, f"Welch segment of window {window_file}")
        data = {}
        for axis in AXES:
            f, psd, info = sp.welch_psd(frame[axis].to_numpy(), dt, seg, taper)
            data[f"psd_{axis}"] = psd
    table = pd.DataFrame({"f_hz": f, "f_norm": f / spin, **data})
    out = out or Path("outputs/spectra") / Path(window_file).name
    meta = json_safe({
        "product": "spectrum",
        "source": wmeta["source"],
        "spacecraft": wmeta.get("spacecraft"),
        "notes": wmeta.get("notes"),
        "window_file": str(window_file),
        "window": {k: wmeta.get(k) for k in ("telemetry", "raw_file", "event", "start_s", "duration_s",
                                               "n_samples", "interpolated", "n_interpolated")},
        "axis": wmeta.get("axis", "wx"),
        "spin_rate_hz": spin,
        "spin_from": spin_from,
        "pad": pad if method == "fft" else None,
        **asdict(info),
        "units": {"spin_rate_hz": "Hz", "resolution_hz": "Hz", "bin_hz": "Hz", "duration_s": "s",
                  "segment_s": "s", "noise_spread_s": "s"},
    })
    guards.output_not_input(out, "--out", [window_file])
    write_product(table, meta, out, spectrum_columns(method))
    if as_json:
        click.echo(json.dumps(meta, indent=2, sort_keys=True))
        return
    label = " [SURROGATE]" if wmeta["source"] == "surrogate" else ""
    click.echo(f"spectrum{label} ({method}, {taper}): {table.shape[0]} bins of {info.bin_hz:.4g} Hz up to {f[-1]:.4g} Hz, "
               f"resolution 1/T = {info.resolution_hz:.4g} Hz, spin {spin:.6g} Hz from {spin_from}\n  -> {out}")
