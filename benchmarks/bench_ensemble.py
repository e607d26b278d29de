"""MPM ensemble wall time: N members of one event on 2 workers against one single run.

Target: each event's ensemble on 2 workers takes at most 1.2 x (N / 2) single runs, i.e. the
members share the two cores with little loss. Every event with an MPM run is timed, one after
the other: its single run (member 0, alone), then its N members. The single run and the members are the campaign's own
(data/ikaros/campaign.toml, the preset given), run the way `spinsail validate` runs them. The
ratio is only meaningful on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from spinsail.pipeline.campaign import ensemble, ensemble_runs
from spinsail.pipeline.campaign.campaign import load_campaign, scenario_of

REPO = Path(__file__).resolve().parents[1]


def time_event(c, name: str, members: int | None, workers: int, folder: Path) -> tuple[int, float, float]:
    """(N, single run [s], N members on ``workers`` workers [s]) of one event's ensemble."""
    from spinsail.sim.mpm.scenario import with_overrides

    e = c.event(name)
    spec = e.mpm.ensemble if members is None else replace(e.mpm.ensemble, members=members)
    base = scenario_of(c, e)
    print(f"{c.name} {name}: {spec.members} members of {base.name} (resolution {base.resolution}, "
          f"{base.duration_s:g} s); load average before: {os.getloadavg()[0]:.2f}", flush=True)
    # The single run, in this process after a warm-up that compiles the kernel.
    ensemble.run_member(str(c.craft), with_overrides(base, duration_s=10.0), str(c.scenarios), e.mpm.plume,
                        str(folder / f"{name}-warm.parquet"))
    t0 = time.perf_counter()
    ensemble.run_member(str(c.craft), base, str(c.scenarios), e.mpm.plume, str(folder / f"{name}-single.parquet"))
    single = time.perf_counter() - t0
    print(f"  single run: {single:.1f} s", flush=True)
    jobs = [(str(c.craft), ensemble.member_scenario(base, spec, k), str(c.scenarios), e.mpm.plume,
             str(folder / f"{name}-m{k:02d}.parquet")) for k in range(spec.members)]
    t0 = time.perf_counter()
    ensemble_runs.run_members(jobs, workers=workers, report=print)
    wall = time.perf_counter() - t0
    bound = 1.2 * spec.members / workers * single
    print(f"  {spec.members} members on {workers} workers: {wall:.1f} s; target at most {bound:.1f} s "
          f"(1.2 x {spec.members}/{workers} single runs); load average after: {os.getloadavg()[0]:.2f}", flush=True)
    return spec.members, single, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", type=Path, default=REPO / "data" / "ikaros" / "campaign.toml")
    ap.add_argument("--preset", default="full", help="campaign preset [default: full]")
    ap.add_argument("--event", action="append", help="event whose MPM ensemble is timed (repeatable) "
                    "[default: every event with an MPM run]")
    ap.add_argument("--members", type=int, help="ensemble size N [default: the preset's]")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    c = load_campaign(args.campaign, args.preset)
    names = args.event or [e.name for e in c.events if e.mpm is not None]
    print(f"preset {args.preset}, {args.workers} workers, {os.cpu_count()} cores", flush=True)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            results[name] = time_event(c, name, args.members, args.workers, Path(tmp))
    ideal_total = sum(n / args.workers * single for n, single, _ in results.values())
    wall_total = sum(wall for _, _, wall in results.values())
    for name, (n, single, wall) in results.items():
        print(f"BENCH ensemble_{name}_single_run {single:.2f} s")
        print(f"BENCH ensemble_{name}_{n}_members_{args.workers}_workers {wall:.2f} s")
        print(f"BENCH ensemble_{name}_wall_over_ideal {wall / (n / args.workers * single):.3f} x")
    print(f"BENCH ensemble_all_wall_over_ideal {wall_total / ideal_total:.3f} x")


if __name__ == "__main__":
    main()
