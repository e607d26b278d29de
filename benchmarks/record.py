"""Append a benchmark's BENCH lines to docs/performance.md, with the date and the machine.

Every benchmark prints its figures as ``BENCH NAME VALUE UNIT`` lines. ``make bench-*`` pipes
the benchmark's output through this script, which passes every line through to stdout
unchanged and then appends one dated section to ``docs/performance.md``: the UTC time, the
benchmark, the git commit, the machine (``uname``, CPUs usable, CPU model, load average) and
a table of the BENCH lines. Nothing is appended when the benchmark printed no BENCH line
(it failed or was interrupted), so the file holds only complete runs. Timings are data with
their conditions, never prose in the code.

Usage::

    python benchmarks/bench_mpm.py | python benchmarks/record.py --bench bench-mpm
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

from spinsail.core.products import write_markdown

DEFAULT_DOC = Path(__file__).resolve().parent.parent / "docs" / "performance.md"
PREFIX = "BENCH "


def parse_bench_lines(lines: Iterable[str]) -> list[tuple[str, str, str]]:
    """The (name, value, unit) of every ``BENCH NAME VALUE [UNIT ...]`` line.

    Parameters
    ----------
    lines : iterable of str
        A benchmark's output, one line each (trailing newlines allowed).

    Returns
    -------
    list of (str, str, str)
        Name, value as printed, unit (possibly several words, or empty), in output order.
        Lines that do not start with ``BENCH`` are ignored.
    """
    out = []
    for line in lines:
        line = line.strip()
        if not line.startswith(PREFIX):
            continue
        parts = line[len(PREFIX):].split(None, 2)
        if len(parts) < 2:
            continue
        out.append((parts[0], parts[1], parts[2] if len(parts) > 2 else ""))
    return out


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, else ``platform.processor()``, else "unknown"."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict[str, str]:
    """What the figures depend on: kernel and architecture, usable CPUs, CPU model, load average."""
    u = platform.uname()
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        load = "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        load = "unknown"
    return {"uname": f"{u.system} {u.release} {u.machine}", "nproc": str(cpus),
            "cpu": cpu_model(), "load average (1, 5, 15 min) at the end": load}


def git_commit(repo: Path) -> str:
    """Short hash of HEAD, with ``+changes`` when the tree has uncommitted edits; "unknown" without git."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=repo,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (" +changes" if dirty else "")


def format_section(bench: str, when: dt.datetime, commit: str, host: Mapping[str, str],
                   rows: list[tuple[str, str, str]]) -> str:
    """One Markdown section: a heading with the UTC time and the benchmark, the machine, a table."""
    lines = [f"### {when.strftime('%Y-%m-%d %H:%M')} UTC, `make {bench}`", "",
             f"- commit: {commit}"]
    lines += [f"- {key}: {value}" for key, value in host.items()]
    lines += ["", "| figure | value | unit |", "|---|---|---|"]
    lines += [f"| `{name}` | {value} | {unit} |" for name, value, unit in rows]
    return "\n".join(lines) + "\n"


def append_section(doc: Path, section: str) -> None:
    """Append ``section`` to ``doc`` (atomically: the file is rewritten whole, never half)."""
    old = doc.read_text(encoding="utf-8") if doc.exists() else "# Performance\n"
    write_markdown(doc, old.rstrip("\n") + "\n\n" + section)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", required=True, help="Name of the make target, e.g. bench-mpm.")
    parser.add_argument("--doc", type=Path, default=DEFAULT_DOC, help="File to append to.")
    args = parser.parse_args(argv)
    seen = []
    for line in sys.stdin:
        sys.stdout.write(line)
        sys.stdout.flush()
        seen.append(line)
    rows = parse_bench_lines(seen)
    if not rows:
        print(f"record: {args.bench} printed no BENCH line; {args.doc} left as it was", file=sys.stderr)
        return 1
    when = dt.datetime.now(dt.timezone.utc)
    section = format_section(args.bench, when, git_commit(DEFAULT_DOC.parent.parent), machine(), rows)
    append_section(args.doc, section)
    print(f"record: {len(rows)} BENCH lines appended to {args.doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
