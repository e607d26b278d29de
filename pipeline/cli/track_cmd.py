"""`spinsail track`: the modes followed through a whole telemetry record, and their change points."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.core.errors import InputError
from spinsail.pipeline.analysis import guards
from spinsail.pipeline.cli import params


@click.command()
@click.argument("telemetry", type=click.Path(path_type=Path))
@click.option("--config", type=click.Path(path_type=Path),
              help="Spacecraft TOML whose FMM modes start the tracks [default: the bundled IKAROS config].")
@params.option("--window-s", "window_s", type=params.POSITIVE,
               help="Window length [s] [default: 128 periods of the lowest FMM mode at the record's spin rate].")
@params.option("--hop-s", "hop_s", type=params.POSITIVE, help="Hop between window starts [s] [default: half a window].")
@click.option("--k-sigma", type=params.POSITIVE, default=None,
              help="A change needs f/f_spin this many sigma [1] from the windows just before (a step) or from the "
                   "reference since the start or the last change (a drift) [default: 4].")
@click.option("--m-windows", type=params.count(1), default=None,
              help="... over the median of this many consecutive windows [default: 8].")
@click.option("--damping-windows", type=params.count(1), default=None,
              help="Consecutive windows whose mean autocorrelation gives the span damping [default: 64].")
@click.option("--tolerance", type=params.OPEN_FRACTION, default=None,
              help="Largest relative distance [1] of a mode's line from where the mode was [default: 0.08].")
@params.option("--max-gap-s", "max_gap_s", type=params.NONNEGATIVE, default=None,
               help="A window with a longer gap [s] is flagged and kept out of the tracks [default: 30].")
@click.option("--workers", type=params.count(0, params.MAX_WORKERS), default=0, show_default=True,
              help="0: windows identified in this process; N: on a dask LocalCluster of N one-thread processes.")
@click.option("--scheduler", help="Address of an existing dask scheduler (tcp://HOST:PORT) instead of --workers.")
@click.option("--out-dir", type=click.Path(path_type=Path),
              help=f"Folder of the products: <name>.tracks.parquet, <name>.changes.csv, <name>.tracks.png "
                   f"[default: outputs/tracks {params.CWD}].")
@click.option("--json", "as_json", is_flag=True,
              help="Print the change points as JSON: a list of objects with mode, kind (step or drift), time_s, "
                   "before_f_norm, after_f_norm and their sigmas.")
def track(telemetry, config, window_s, hop_s, k_sigma, m_windows, damping_windows, tolerance, max_gap_s, workers,
          scheduler, out_dir, as_json) -> None:
    """Follow the modes of canonical TELEMETRY through the whole record, window by window, and find where they change.

    Windows with a thruster pulse, a long gap or a spin change are flagged and kept out of
    the tracks; a mode without a line in a window is recorded as missing (docs/tracking.md).
    """
    from spinsail.pipeline.compare import track as tracking

    out_dir = out_dir or Path("outputs/tracks")
    name = Path(telemetry).name.removesuffix(".parquet")
    paths = list(tracking.product_paths(out_dir, name))
    for path in paths:
        guards.output_not_input(path, "--out-dir", [telemetry, config])
    keywords = {k: v for k, v in (("window_s", window_s), ("hop_s", hop_s), ("k_sigma", k_sigma),
                                  ("m_windows", m_windows), ("damping_windows", damping_windows),
                                  ("tolerance", tolerance), ("max_gap_s", max_gap_s))
                if v is not None}
    if scheduler is not None and workers:
        raise InputError("give --workers N or --scheduler ADDRESS, not both")
    result = tracking.track(telemetry, config=config, workers=workers, scheduler=scheduler, **keywords)
    tracking.write_tracks(result, *paths)
    if as_json:
        params.echo_json(result.change_records(), indent=2, sort_keys=True)
        return
    meta = result.metadata
    label = " [SURROGATE]" if meta["source"] == "surrogate" else ""
    flagged = ", ".join(f"{n} {k}" for k, n in meta["n_flagged"].items() if n) or "none"
    click.echo(f"tracks{label}: {meta['n_windows']} windows of {meta['window_s']:g} s every {meta['hop_s']:g} s; "
               f"flagged: {flagged}; {len(result.changes)} change point(s)")
    for c in result.change_records():
        click.echo(f"  {c['mode']} {c['kind']} at t = {c['time_s']:.0f} s: f/f_spin {c['before_f_norm']:.5f} ± "
                   f"{c['before_f_norm_unc']:.5f} -> {c['after_f_norm']:.5f} ± {c['after_f_norm_unc']:.5f} "
                   f"({c['size_sigma']:+.1f} sigma)")
    click.echo("  -> " + ", ".join(str(p) for p in paths))
