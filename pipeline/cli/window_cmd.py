"""`spinsail window`: cut an event window from canonical telemetry onto a uniform grid."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.core.errors import InputError
from spinsail.pipeline.analysis import chain, windows
from spinsail.pipeline.analysis.events import find_event, load_catalogue
from spinsail.pipeline.campaign import examples
from spinsail.pipeline.cli import params



@click.command()
@click.argument("telemetry", type=click.Path(path_type=Path))
@click.option("--event", "event_name", help="Event name in the catalogue; its time and window are used.")
@click.option("--catalogue", type=click.Path(path_type=Path), default=examples.ikaros_catalogue,
              show_default=examples.IKAROS_CATALOGUE_HELP,
              help="Event catalogue TOML (its format: events.toml of `spinsail example ikaros DIR`).")
@params.option("--start-s", "start_s", old="--start", type=params.ANY,
              help="Window start [s since the telemetry epoch] (instead of --event, or overriding its window).")
@params.option("--duration-s", "duration_s", old="--duration", type=params.POSITIVE, help="Window duration [s].")
@params.option("--max-gap-s", "max_gap_s", old="--max-gap", type=params.NONNEGATIVE, default=windows.DEFAULT_MAX_GAP_S, show_default=True,
              help="Longest telemetry gap [s] filled by linear interpolation; a longer gap in the window is refused.")
@click.option("--max-missing", type=params.FRACTION, default=windows.DEFAULT_MAX_MISSING, show_default=True,
              help="Largest share of the window's samples [fraction, 0-1] that may be filled.")
@click.option("--detrend", "detrend_degree", type=click.IntRange(-1, params.MAX_DETREND_DEGREE), default=windows.DEFAULT_DETREND_DEGREE, show_default=True,
              help="Degree of the polynomial trend [1] removed from each rate (-1: none; wz: at least 1).")
@click.option("--out", type=click.Path(path_type=Path),
              help=f"Window Parquet to write [default: outputs/windows/<event or start>.parquet {params.CWD}].")
@click.option("--json", "as_json", is_flag=True, help="Print the window's metadata as JSON.")
def window(telemetry, event_name, catalogue, start_s, duration_s, max_gap_s, max_missing, detrend_degree, out,
           as_json) -> None:
    """Cut a window [t, t + duration) from canonical TELEMETRY (rates in rad/s), on a uniform grid.

    Short gaps are filled by linear interpolation and flagged; the spin rate (mean
    wz [Hz]) and its drift [Hz/s] are estimated; the trend is removed from wx, wy, wz.
    """
    event = None
    if event_name:
        event = find_event(load_catalogue(catalogue), event_name, str(catalogue))
    elif start_s is None or duration_s is None:
        raise InputError("give --event NAME (from the catalogue) or both --start-s and --duration-s [s]")
    out = out or Path("outputs/windows") / f"{event_name or f'window_{start_s:g}s'}.parquet"
    _, wmeta, w = chain.cut_window(telemetry, out, event=event, start_s=start_s, duration_s=duration_s,
                                    max_gap_s=max_gap_s, max_missing=max_missing, detrend_degree=detrend_degree,
                                    catalogue=str(catalogue) if event else None)
    period = wmeta["sample_period_s"]
    if as_json:
        params.echo_json(wmeta, indent=2, sort_keys=True)
        return
    spin = (f"spin {w.spin.rate_hz:.6g} Hz ± {w.spin.rate_unc_hz:.2g} Hz, drift {w.spin.drift_hz_per_s:.3g} Hz/s"
            if w.spin.present else "no spin (mean wz indistinguishable from zero)")
    label = " [SURROGATE]" if wmeta["source"] == "surrogate" else ""
    click.echo(f"window{label} [{w.t[0]:g}, {w.t[0] + w.t.size * period:g}) s: {w.t.size} samples at {period:g} s, "
               f"{int(w.interpolated.sum())} filled across {len(w.gaps_filled)} gap(s); {spin}\n  -> {out}")
