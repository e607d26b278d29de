"""The MPM stage of a campaign: one member's run of an event (its telemetry and sidecars)."""

from __future__ import annotations

from pathlib import Path

from spinsail.pipeline.campaign import ensemble
from spinsail.sim.mpm.scenario import Scenario


def _progress_bar(total_s: float):
    """(on_sample callback, close) of a tqdm bar over the run's simulated time."""
    from tqdm import tqdm

    bar = tqdm(total=total_s, unit="sim s", dynamic_ncols=True,
               bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s sim [{elapsed}<{remaining}, {rate_fmt}]")
    last = [0.0]

    def on_sample(t: float) -> None:
        bar.update(t - last[0])
        last[0] = t

    return on_sample, bar.close


def _header_line(line: str) -> None:
    print(f"    {line}", flush=True)


def mpm_run(config: Path, scenario: Scenario, scenarios: Path, plume: bool, dest: Path, progress: bool) -> None:
    """Run one MPM member into ``dest``; ``progress`` (in this process only): the run's header lines and a
    bar over its simulated time."""
    on_sample, close = _progress_bar(scenario.duration_s) if progress else (None, lambda: None)
    try:
        # looked up at call time: tests stand in for a member's run
        ensemble.run_member(str(config), scenario, str(scenarios), plume, str(dest), on_sample=on_sample,
                            report=_header_line if progress else None)
    finally:
        close()
