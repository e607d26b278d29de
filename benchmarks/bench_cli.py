"""make bench-cli: what `spinsail --help` (and so every TAB completion) costs in a new process.

Runs the installed ``spinsail --help``, the completion of ``spinsail va<TAB>`` and a bare
``python -c "import spinsail.pipeline.cli"`` several times each, and, for comparison, the import
of every command's module (what `spinsail --help` cost when the group imported them all), each in a new process as a
shell starts it, and prints the median wall time (and the median CPU time of the children)
as BENCH lines. The first run of each is a warm-up (bytecode compiled, files in the page cache)
and is not counted.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

SPINSAIL = Path(sys.executable).parent / "spinsail"
COMPLETE_ENV = {"_SPINSAIL_COMPLETE": "bash_complete", "COMP_WORDS": "spinsail va", "COMP_CWORD": "1"}


def timed(args: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """(wall [s], CPU of the child, user + system [s]) of one run of ``args``."""
    before = os.times()
    start = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, env={**os.environ, **(env or {})})
    wall = time.perf_counter() - start
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system - before.children_system)


def medians(args: list[str], runs: int, env: dict[str, str] | None = None) -> tuple[float, float]:
    timed(args, env)  # warm-up
    samples = [timed(args, env) for _ in range(runs)]
    return statistics.median(s[0] for s in samples), statistics.median(s[1] for s in samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=9, help="timed runs of each command (after one warm-up)")
    args = ap.parse_args()
    cases = {
        "cli_help": ([str(SPINSAIL), "--help"], None),
        "cli_complete": ([str(SPINSAIL)], COMPLETE_ENV),
        "cli_import": ([sys.executable, "-c", "import spinsail.pipeline.cli"], None),
        "cli_import_every_command": ([sys.executable, "-c", "import importlib, spinsail.pipeline.cli as c; "
                                      "[importlib.import_module(m) for _, m, _ in c._STAGES]"], None),
    }
    for name, (command, env) in cases.items():
        wall, cpu = medians(command, args.runs, env)
        print(f"BENCH {name}_wall {wall:.3f} s (median of {args.runs})")
        print(f"BENCH {name}_cpu {cpu:.3f} s (median of {args.runs})")


if __name__ == "__main__":
    main()
