"""MPM ensemble wall time: N members of one event on 2 workers against one single run.

Target: the ensemble on 2 workers takes at most 1.2 x (N / 2) single runs, i.e. the members
share the two cores with little loss. The single run and the members are the campaign's own
(data/ikaros/campaign.toml, the preset given), run the way `spinsail validate` runs them. The
ratio is only meaningful on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from spinsail.pipeline import ensemble as ens
from spinsail.pipeline.campaign import load_campaign, scenario_of

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", type=Path, default=REPO / "data" / "ikaros" / "campaign.toml")
    ap.add_argument("--preset", default="full", help="campaign preset [default: full]")
    ap.add_argument("--event", default="reorientation", help="event whose MPM ensemble is timed")
    ap.add_argument("--members", type=int, help="ensemble size N [default: the preset's]")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    c = load_campaign(args.campaign, args.preset)
    e = c.event(args.event)
    spec = e.mpm.ensemble if args.members is None else ens.EnsembleSpec(
        args.members, e.mpm.ensemble.rate_rad_s, e.mpm.ensemble.deflection_rad, e.mpm.ensemble.seed)
    base = scenario_of(c, e)
    print(f"{c.name} {args.event}, preset {args.preset}: {spec.members} members of {base.name} "
          f"(resolution {base.resolution}, {base.duration_s:g} s); load average before: {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        # The single run, in this process after a warm-up that compiles the kernel.
        short = ens.member_scenario(base, spec, 0)
        from spinsail.sim.mpm.scenario import with_overrides

        ens.run_member(str(c.craft), with_overrides(short, duration_s=10.0), str(c.scenarios), e.mpm.plume,
                       str(folder / "warm.parquet"))
        t0 = time.perf_counter()
        ens.run_member(str(c.craft), short, str(c.scenarios), e.mpm.plume, str(folder / "single.parquet"))
        single = time.perf_counter() - t0
        print(f"single run: {single:.1f} s")
        jobs = [(str(c.craft), ens.member_scenario(base, spec, k), str(c.scenarios), e.mpm.plume,
                 str(folder / f"m{k:02d}.parquet")) for k in range(spec.members)]
        t0 = time.perf_counter()
        ens.run_members(jobs, workers=args.workers, report=print)
        wall = time.perf_counter() - t0
    bound = 1.2 * spec.members / args.workers * single
    print(f"{spec.members} members on {args.workers} workers: {wall:.1f} s; target at most {bound:.1f} s "
          f"(1.2 x {spec.members}/{args.workers} single runs); load average after: {os.getloadavg()[0]:.2f}")
    print(f"BENCH ensemble_single_run {single:.2f} s")
    print(f"BENCH ensemble_{spec.members}_members_{args.workers}_workers {wall:.2f} s")
    print(f"BENCH ensemble_wall_over_ideal {wall / (spec.members / args.workers * single):.3f} x")


if __name__ == "__main__":
    main()
