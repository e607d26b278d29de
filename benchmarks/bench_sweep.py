"""Sweep throughput: wall time of N MPM runs on a LocalCluster of 1 worker and of 2, and the ratio.

Target: at least 1.7x on 2 cores. Each cluster is started and warmed up (one tiny
run per worker, which loads numba's cached kernel) before the clock starts, so the times are
of the runs, not of process start-up. The ratio is only meaningful on an otherwise idle
machine: other work on the cores shows up directly in the 2-worker time.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from dask.distributed import wait

from spinsail.pipeline.campaign import sweep
from spinsail.pipeline.orchestration.cluster import dask_client

REPO = Path(__file__).resolve().parents[1]


def sweep_text(n: int, resolution: int, duration_s: float) -> str:
    radii = ", ".join(f"{1.4 + 0.8 * k / max(n - 1, 1):.4f}" for k in range(n))
    return f"""
[sweep]
name = "bench"
config = "{REPO / 'sim' / 'configs' / 'ikaros.toml'}"
scenario = "free_oscillation"
stages = ["spectrum", "peaks", "fmm"]
settle_s = 10.0
[mpm]
resolution = {resolution}
duration_s = {duration_s}
[[parameter]]
key = "sail.attachment_radius_m"
values = [{radii}]
"""


def timed_sweep(runs: list[sweep.RunSpec], workers: int, folder: Path) -> tuple[float, float]:
    """(wall time [s] of all ``runs``, mean CPU share of a core per run [1]) on a fresh, warmed
    LocalCluster of ``workers`` workers."""
    with dask_client(workers) as client:
        warm = [replace(runs[0], run_id=f"warm{k}", scenario=replace(runs[0].scenario, duration_s=20.0))
                for k in range(workers)]
        wait([client.submit(sweep.execute_run, r, str(folder / "warm"), pure=False,
                            workers=[w], allow_other_workers=False)
              for r, w in zip(warm, client.scheduler_info()["workers"])])
        t0 = time.perf_counter()
        rows = client.gather([client.submit(sweep.execute_run, r, str(folder / f"w{workers}"), pure=False)
                              for r in runs])
        wall = time.perf_counter() - t0
    failed = [r["error"] for r in rows if r["status"] != "done"]
    if failed:
        raise SystemExit(f"bench-sweep: {len(failed)} runs failed: {failed[0]}")
    return wall, sum(r["cpu_s"] for r in rows) / sum(r["wall_s"] for r in rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8, help="number of MPM runs N")
    ap.add_argument("--resolution", type=int, default=6, help="mesh: radial lines per quarter panel")
    ap.add_argument("--duration-s", type=float, default=300.0, help="simulated span of each run [s]")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / "bench.toml"
        path.write_text(sweep_text(args.runs, args.resolution, args.duration_s), encoding="utf-8")
        runs = sweep.plan_runs(sweep.load_sweep(path))
        print(f"{len(runs)} runs: resolution {args.resolution}, {args.duration_s:g} s simulated each; "
              f"load average before: {os.getloadavg()[0]:.2f}")
        one, share_one = timed_sweep(runs, 1, folder)
        print(f"1 worker: {one:.1f} s; each run had {share_one:.2f} of a core")
        two, share_two = timed_sweep(runs, 2, folder)
        print(f"2 workers: {two:.1f} s; each run had {share_two:.2f} of a core; load average after: "
              f"{os.getloadavg()[0]:.2f}")
    print(f"BENCH sweep_{len(runs)}_runs_1_worker {one:.2f} s")
    print(f"BENCH sweep_{len(runs)}_runs_2_workers {two:.2f} s")
    print(f"BENCH sweep_speedup_2_over_1 {one / two:.2f} x")
    # A run's CPU time over its wall time: below 1 when other processes take the cores.
    print(f"BENCH sweep_core_share_1_worker {share_one:.2f} 1")
    print(f"BENCH sweep_core_share_2_workers {share_two:.2f} 1")


if __name__ == "__main__":
    main()
