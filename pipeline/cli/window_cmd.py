"""`spinsail window`: cut an event window from canonical telemetry onto a uniform grid."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import click
import pandas as pd

from spinsail.ingest.canonical import read_telemetry
from spinsail.core.errors import InputError
from spinsail.core.tomlfile import decode_text
from spinsail.pipeline import events as ev
from spinsail.pipeline import windows
from spinsail.pipeline.products import WINDOW_COLUMNS, json_safe, write_product
from spinsail.pipeline.cli import params as P
from spinsail.pipeline import guards

DEFAULT_CATALOGUE = Path("data/ikaros/events.toml")


@click.command()
@click.argument("telemetry", type=click.Path(path_type=Path))
@click.option("--event", "event_name", help="Event name in the catalogue; its time and window are used.")
@click.option("--catalogue", type=click.Path(path_type=Path), default=DEFAULT_CATALOGUE, show_default=True,
              help="Event catalogue TOML (see data/ikaros/events.toml).")
@click.option("--start", "start_s", type=P.ANY,
              help="Window start [s since the telemetry epoch] (instead of --event, or overriding its window).")
@click.option("--duration", "duration_s", type=P.POSITIVE, help="Window duration [s].")
@click.option("--max-gap", "max_gap_s", type=P.NONNEGATIVE, default=windows.DEFAULT_MAX_GAP_S, show_default=True,
              help="Longest telemetry gap [s] filled by linear interpolation; a longer gap in the window is refused.")
@click.option("--max-missing", type=P.FRACTION, default=windows.DEFAULT_MAX_MISSING, show_default=True,
              help="Largest share of the window's samples [fraction, 0-1] that may be filled.")
@click.option("--detrend", "detrend_degree", type=click.IntRange(-1, P.MAX_DETREND_DEGREE), default=windows.DEFAULT_DETREND_DEGREE, show_default=True,
              help="Degree of the polynomial trend [1] removed from each rate (-1: none; wz: at least 1).")
@click.option("--out", type=click.Path(path_type=Path),
              help="Window Parquet to write [default: outputs/windows/<event or start>.parquet].")
@click.option("--json", "as_json", is_flag=True, help="Print the window's metadata as JSON.")
def window(telemetry, event_name, catalogue, start_s, duration_s, max_gap_s, max_missing, detrend_degree, out,
           as_json) -> None:
    """Cut a window [t, t + duration) from canonical TELEMETRY (rates in rad/s), on a uniform grid.

    Short gaps are filled by linear interpolation and flagged; the spin rate (mean
    wz [Hz]) and its drift [Hz/s] are estimated; the trend is removed from wx, wy, wz.
    """
    frame, meta = read_telemetry(telemetry)
    period = float(meta["sample_period_s"])
    if not math.isfinite(period) or period <= 0:
        raise InputError(f"{telemetry}: no sample period in its metadata; re-run spinsail ingest")
    event_meta = None
    axis = "wx"
    if event_name:
        events = ev.parse_catalogue(_read_text(catalogue), str(catalogue))
        event = ev.find_event(events, event_name, str(catalogue))
        raw = meta.get("raw_file")
        if event.telemetry and raw and Path(event.telemetry).name != Path(raw).name:
            raise InputError(f"{catalogue}: event {event.name!r} belongs to {event.telemetry}, but {telemetry} "
                             f"was ingested from {raw}; give the matching telemetry")
        t_event = event.time_s(meta.get("epoch_utc"))
        if start_s is None:
            start_s = t_event + event.window_start_s
        if duration_s is None:
            duration_s = event.window_duration_s
        axis = event.axis
        event_meta = {"name": event.name, "kind": event.kind, "t_s": t_event, "utc": event.utc,
                      "catalogue": str(catalogue)}
    if start_s is None or duration_s is None:
        raise InputError("give --event NAME (from the catalogue) or both --start and --duration [s]")
    t = frame["t"].to_numpy()
    w = windows.make_window(t, frame["wx"].to_numpy(), frame["wy"].to_numpy(), frame["wz"].to_numpy(),
                            start_s, duration_s, period, max_gap_s, max_missing, detrend_degree)
    out = out or Path("outputs/windows") / f"{event_name or f'window_{start_s:g}s'}.parquet"
    table = pd.DataFrame({"t": w.t, **w.rates, "interpolated": w.interpolated})
    wmeta = json_safe({
        "product": "window",
        "source": meta["source"],
        "spacecraft": meta["spacecraft"],
        "notes": "SURROGATE telemetry, not flight data" if meta["source"] == "surrogate" else meta.get("notes"),
        "telemetry": str(telemetry),
        "raw_file": meta.get("raw_file"),
        "epoch_utc": meta.get("epoch_utc"),
        "event": event_meta,
        "axis": axis,
        "start_s": float(w.t[0]),
        "duration_s": float(w.t.size * period),
        "sample_period_s": period,
        "n_samples": int(w.t.size),
        "n_interpolated": int(w.interpolated.sum()),
        "interpolated": bool(w.interpolated.any()),
        "gaps_filled_s": w.gaps_filled,
        "max_gap_s": max_gap_s,
        "max_missing": max_missing,
        "spin": asdict(w.spin),
        "spin_rate_hz": w.spin.rate_hz,
        "detrend_degree": detrend_degree,
        "trend": w.trend,
        "trend_t_mid_s": w.t_mid_s,
        "units": {"spin_rate_hz": "Hz", "spin.drift_hz_per_s": "Hz/s", "start_s": "s", "duration_s": "s",
                  "trend": "rad/s per s^k (powers of t - trend_t_mid_s)"},
    })
    guards.output_not_input(out, "--out", [telemetry, catalogue if event_name else None])
    write_product(table, wmeta, out, WINDOW_COLUMNS)
    if as_json:
        click.echo(json.dumps(wmeta, indent=2, sort_keys=True))
        return
    spin = (f"spin {w.spin.rate_hz:.6g} Hz ± {w.spin.rate_unc_hz:.2g} Hz, drift {w.spin.drift_hz_per_s:.3g} Hz/s"
            if w.spin.present else "no spin (mean wz indistinguishable from zero)")
    label = " [SURROGATE]" if meta["source"] == "surrogate" else ""
    click.echo(f"window{label} [{w.t[0]:g}, {w.t[0] + w.t.size * period:g}) s: {w.t.size} samples at {period:g} s, "
               f"{int(w.interpolated.sum())} filled across {len(w.gaps_filled)} gap(s); {spin}\n  -> {out}")


def _read_text(path: Path) -> str:
    if not Path(path).is_file():
        raise InputError(f"{path}: no such event catalogue; give --catalogue or --start/--duration")
    return decode_text(Path(path).read_bytes(), path, "event catalogue")
