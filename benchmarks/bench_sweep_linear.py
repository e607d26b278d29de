"""A 1000-point sweep of the linear MPM (`stages = ["linear", "fmm"]`), through `spinsail sweep`.

The sweep varies the hole radius (40 values) and the tip mass (25 values) of the IKAROS config
at resolution 4, and asks only for the linear MPM's small-oscillation lines and the FMM, so no
point is integrated in time. It runs as a user runs it, on the default LocalCluster, and prints
the wall time of the whole sweep, the time per point, and how the linear lines sit against the
FMM over the sweep. ``--points`` makes it smaller (a quick look).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]


def sweep_text(radii: int, masses: int, resolution: int) -> str:
    r = ", ".join(f"{1.4 + 1.0 * k / max(radii - 1, 1):.5f}" for k in range(radii))
    m = ", ".join(f"{0.3 + 0.5 * k / max(masses - 1, 1):.5f}" for k in range(masses))
    return f"""
[sweep]
name = "linear_bench"
config = "{REPO / 'sim' / 'configs' / 'ikaros.toml'}"
scenario = "free_oscillation"
out = "out"
stages = ["linear", "fmm"]
[mpm]
resolution = {resolution}
[[parameter]]
key = "sail.attachment_radius_m"
values = [{r}]
[[parameter]]
key = "sail.tip_mass_kg"
values = [{m}]
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1000, help="grid points (hole radii x 25 tip masses)")
    ap.add_argument("--resolution", type=int, default=4)
    args = ap.parse_args()
    masses = 25
    radii = max(1, math.ceil(args.points / masses))
    spinsail = Path(sys.executable).parent / "spinsail"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sweep.toml"
        path.write_text(sweep_text(radii, masses, args.resolution), encoding="utf-8")
        start = time.perf_counter()
        subprocess.run([str(spinsail), "sweep", "run", str(path), "--no-progress"], check=True)
        wall = time.perf_counter() - start
        summary = pd.read_parquet(Path(tmp) / "out" / "summary.parquet")
    done = summary[summary["status"] == "done"]
    n = radii * masses
    print(f"{n} points ({radii} hole radii x {masses} tip masses), resolution {args.resolution}: "
          f"{len(done)} done, {n - len(done)} failed, in {wall:.1f} s")
    for m in ("B0", "B1", "B2"):
        dev = done[f"dev_linear_{m}"].abs()
        print(f"linear MPM {m} against the FMM over the sweep: |linear / fmm - 1| "
              f"median {dev.median():.4f}, max {dev.max():.4f}")
    print(f"BENCH sweep_linear_points {n} points")
    print(f"BENCH sweep_linear_wall {wall:.3g} s")
    print(f"BENCH sweep_linear_per_point {1e3 * wall / n:.3g} ms")
    print(f"BENCH sweep_linear_cpu_per_point {1e3 * float(done['cpu_s'].mean()):.3g} ms")


if __name__ == "__main__":
    main()
