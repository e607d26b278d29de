"""`spinsail spectrum`: amplitude spectrum (FFT) or Welch PSD of a window's transverse rates."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.pipeline.analysis import chain
from spinsail.pipeline.analysis.spectrum import DEFAULT_PAD, TAPERS
from spinsail.pipeline.cli.params import CWD, MAX_PAD, POSITIVE, FiniteFloat, echo_json, option

@click.command()
@click.argument("window_file", metavar="WINDOW", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path),
              help=f"Spectrum Parquet to write [default: outputs/spectra/<window name>.parquet {CWD}].")
@click.option("--method", type=click.Choice(["fft", "welch"]), default="fft", show_default=True,
              help="fft: amplitude spectrum [rad/s]; welch: power spectral density [(rad/s)^2/Hz].")
@click.option("--taper", type=click.Choice(TAPERS), default="hann", show_default=True, help="Taper (window function).")
@click.option("--pad", type=FiniteFloat(1.0, MAX_PAD), default=DEFAULT_PAD, show_default=True,
              help="Zero padding factor [1]: the FFT length is at least pad x the samples.")
@option("--segment-s", "segment_s", old="--segment", type=POSITIVE,
              help="Welch segment length [s] [default: a quarter of the window].")
@option("--resolution-hz", "resolution_hz", old="--resolution", type=POSITIVE,
              help="Frequency resolution [Hz] the analysis must reach; a shorter window (or segment) is refused.")
@click.option("--spin-hz", type=POSITIVE,
              help="Spin rate [Hz] to normalise by, instead of the window's estimate (mean wz).")
@click.option("--json", "as_json", is_flag=True, help="Print the spectrum's metadata as JSON.")
def spectrum(window_file, out, method, taper, pad, segment_s, resolution_hz, spin_hz, as_json) -> None:
    """Spectrum of wx and wy in WINDOW (a file from spinsail window): frequency in Hz and in units of the spin rate."""
    out = out or Path("outputs/spectra") / Path(window_file).name
    params = chain.SpectrumParams(method, taper, pad, segment_s, resolution_hz, spin_hz)
    table, meta = chain.take_spectrum(window_file, out, params)
    f, spin = table["f_hz"].to_numpy(), meta["spin_rate_hz"]
    if as_json:
        echo_json(meta, indent=2, sort_keys=True)
        return
    label = " [SURROGATE]" if meta["source"] == "surrogate" else ""
    click.echo(f"spectrum{label} ({method}, {taper}): {table.shape[0]} bins of {meta['bin_hz']:.4g} Hz up to "
               f"{f[-1]:.4g} Hz, resolution 1/T = {meta['resolution_hz']:.4g} Hz, spin {spin:.6g} Hz from "
               f"{meta['spin_from']}\n  -> {out}")
