"""make bench-ingest: ingest a 10-million-row gyro CSV; compare with pyarrow's CSV read alone.

Each measured step runs in its own child process so that its peak resident
memory (ru_maxrss) is its own. Prints BENCH lines at the end.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

CHILD_INGEST = """
import json, resource, sys, time
from spinsail.ingest import Mapping, ingest_file
t0 = time.perf_counter()
r = ingest_file(sys.argv[1], Mapping(), sys.argv[2])
dt = time.perf_counter() - t0
print(json.dumps({"seconds": dt, "rows": r.rows_kept,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

CHILD_ARROW = """
import json, resource, sys, time
import pyarrow.csv as pacsv
t0 = time.perf_counter()
table = pacsv.read_csv(sys.argv[1])
dt = time.perf_counter() - t0
print(json.dumps({"seconds": dt, "rows": table.num_rows,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def make_csv(path: Path, rows: int, seed: int = 0) -> None:
    """Time [s] at 1 Hz and three rates [rad/s]: IKAROS-like spin plus nutation and noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(rows, dtype=np.float64)
    chunk = 1_000_000
    with path.open("wb") as fh:
        for start in range(0, rows, chunk):
            tc = t[start:start + chunk]
            table = pa.table({
                "t": tc,
                "wx": 0.01 * np.sin(2 * np.pi * 0.0371 * tc) + rng.normal(0, 1e-4, tc.size),
                "wy": 0.01 * np.cos(2 * np.pi * 0.0371 * tc) + rng.normal(0, 1e-4, tc.size),
                "wz": 0.262 + rng.normal(0, 1e-4, tc.size),
            })
            pacsv.write_csv(table, fh, pacsv.WriteOptions(include_header=start == 0))


def child(code: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rows", type=int, default=10_000_000)
    parser.add_argument("--dir", type=Path, default=Path("bench"))
    args = parser.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    raw = args.dir / f"gyro_{args.rows}.csv"
    if not raw.exists():
        t0 = time.perf_counter()
        make_csv(raw, args.rows)
        print(f"generated {raw} ({raw.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t0:.1f} s")
    arrow = child(CHILD_ARROW, str(raw))
    ing = child(CHILD_INGEST, str(raw), str(args.dir / "gyro.parquet"))
    assert ing["rows"] == arrow["rows"] == args.rows
    ratio = ing["seconds"] / arrow["seconds"]
    print(f"pyarrow.csv.read_csv: {arrow['seconds']:.2f} s, peak {arrow['peak_rss_mb']:.0f} MB")
    print(f"spinsail ingest:      {ing['seconds']:.2f} s, peak {ing['peak_rss_mb']:.0f} MB "
          f"(read, judge, sort, hash, write Parquet)")
    print("target: within 2x of pyarrow's read and under 3000 MB peak")
    print(f"BENCH ingest_rows_per_s {args.rows / ing['seconds']:.0f} rows/s")
    print(f"BENCH ingest_peak_rss {ing['peak_rss_mb']:.0f} MB")
    print(f"BENCH ingest_ratio_vs_pyarrow_read {ratio:.2f} x")


if __name__ == "__main__":
    main()
