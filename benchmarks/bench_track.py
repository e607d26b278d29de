"""make bench-track: track the modes of a year of 1 Hz SURROGATE telemetry (3.15e7 rows) on dask.

Writes the long record (sim.surrogate.year_record, or a month with --quick) with a programmed
1 % step of B1, then runs ``spinsail.track`` in a child process (its peak resident memory,
ru_maxrss, is its own; the dask workers' peaks are read from them) and prints windows per
second, peak memory and what was found: the step, and the false alarms (change points of the
modes that did not change). A second record without any change, of the same length, gives the
false-alarm count of a no-change record (--quick: a month), and its dampings (a window's and a
span's) against the programmed one: the median over the programmed value, and the share of
windows (spans) whose 1 sigma reaches it.
Prints BENCH lines at the end.

    python benchmarks/bench_track.py [--quick] [--workers 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = """
import json, resource, sys, time
from spinsail.pipeline.compare import track

def worker_peak_mb():
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

if __name__ == "__main__":
    workers = int(sys.argv[2])
    t0 = time.perf_counter()
    peaks = []
    if workers:
        from spinsail.pipeline.orchestration.cluster import dask_client
        with dask_client(workers) as client:
            result = track.track(sys.argv[1], scheduler=client.scheduler.address)
            peaks = list(client.run(worker_peak_mb).values())
    else:
        result = track.track(sys.argv[1])
    seconds = time.perf_counter() - t0
    result.tracks.to_parquet(sys.argv[3])
    print(json.dumps({"seconds": seconds, "n_windows": result.metadata["n_windows"],
                      "hop_s": result.metadata["hop_s"], "window_s": result.metadata["window_s"],
                      "changes": result.change_records(),
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "worker_peak_rss_mb": max(peaks) if peaks else None}))
"""


def run_child(path: Path, workers: int) -> dict:
    tracks = path.with_suffix(".tracks.parquet")
    done = subprocess.run([sys.executable, "-c", CHILD, str(path), str(workers), str(tracks)], capture_output=True,
                          text=True, check=True)
    return {**json.loads(done.stdout.strip().splitlines()[-1]), "tracks": tracks}


def damping_figures(tracks: Path, spec) -> dict[str, dict[str, float]]:
    """Per mode and estimate (a window's ``damping``, a span's ``damping_span``): the median over the
    programmed damping, and the share of windows (spans) whose 1 sigma reaches the programmed value."""
    import numpy as np
    import pandas as pd

    frame = pd.read_parquet(tracks)
    out = {}
    for m in spec.modes:
        mine = frame[frame["mode"] == m.label]
        for column, rows in (("damping", mine), ("damping_span", mine.drop_duplicates(["damping_span"]))):
            g = rows[np.isfinite(rows[column])]
            if len(g):
                out[f"{column}_{m.label}"] = {
                    "median_over_programmed": float(g[column].median() / m.zeta),
                    "within_1_sigma": float((np.abs(g[column] - m.zeta) <= g[f"{column}_unc"]).mean()),
                    "count": len(g)}
    return out


def main(argv: list[str] | None = None) -> None:
    from spinsail.sim import surrogate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a month instead of a year")
    parser.add_argument("--workers", type=int, default=2, help="dask workers (0: in one process)")
    parser.add_argument("--keep", type=Path, help="folder to write the records into and keep them")
    args = parser.parse_args(argv)
    make = surrogate.month_record if args.quick else surrogate.year_record
    step_t = (12.0 if args.quick else 200.0) * surrogate.DAY_S
    tag = "month" if args.quick else "year"
    folder = args.keep or Path(tempfile.mkdtemp(prefix="bench-track-"))
    folder.mkdir(parents=True, exist_ok=True)
    stepped = make(changes=(surrogate.ModeChange("B1", step_t, "step", f_rel=0.01),))
    records = {"step": (folder / f"{tag}_step.parquet", stepped), "none": (folder / f"{tag}_none.parquet", make())}
    results = {}
    for name, (path, spec) in records.items():
        t0 = time.perf_counter()
        surrogate.write_long_record(path, spec)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t0:.0f} s", flush=True)
        results[name] = run_child(path, args.workers)
        r = results[name]
        print(f"{name}: {r['n_windows']} windows in {r['seconds']:.0f} s; changes: {r['changes']}", flush=True)
    step = results["step"]
    b1 = [c for c in step["changes"] if c["mode"] == "B1" and c["kind"] == "step"]
    found = b1[0] if b1 else None
    false_step = [c for c in step["changes"] if c is not found]
    damping = damping_figures(results["none"]["tracks"], records["none"][1])
    print(f"BENCH track_{tag}_windows {step['n_windows']} windows")
    print(f"BENCH track_{tag}_seconds {step['seconds']:.1f} s")
    print(f"BENCH track_{tag}_windows_per_s {step['n_windows'] / step['seconds']:.1f} windows/s")
    print(f"BENCH track_{tag}_workers {args.workers} processes")
    print(f"BENCH track_{tag}_peak_rss_client {step['peak_rss_mb']:.0f} MB")
    if step["worker_peak_rss_mb"] is not None:
        print(f"BENCH track_{tag}_peak_rss_worker {step['worker_peak_rss_mb']:.0f} MB")
    print(f"BENCH track_{tag}_step_found {int(found is not None)} (1 = yes)")
    if found is not None:
        print(f"BENCH track_{tag}_step_time_error {abs(found['time_s'] - step_t) / step['hop_s']:.2f} hops")
        size = found["after_f_norm"] - found["before_f_norm"]
        programmed = 0.01 * found["before_f_norm"]
        print(f"BENCH track_{tag}_step_size_error {abs(size - programmed) / found['size_f_norm_unc']:.2f} sigma")
    print(f"BENCH track_{tag}_false_alarms_step_record {len(false_step)} change points")
    print(f"BENCH track_{tag}_false_alarms_no_change {len(results['none']['changes'])} change points "
          f"({3 * results['none']['n_windows']} mode-windows)")
    for name, d in damping.items():
        what = "spans" if name.startswith("damping_span") else "windows"
        print(f"BENCH track_{tag}_{name}_median_over_programmed {d['median_over_programmed']:.2f} x")
        print(f"BENCH track_{tag}_{name}_within_1_sigma {100 * d['within_1_sigma']:.0f} % of {d['count']} {what}")


if __name__ == "__main__":
    main()
