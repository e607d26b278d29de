"""The MPM stage of a campaign: one member's run of an event (its telemetry and sidecars).

Its progress (simulated time, header lines) goes to the runner's display wherever the member runs
(:mod:`spinsail.pipeline.orchestration.reporting`): how it is shown is not an argument, so not in its stamp.
"""

from __future__ import annotations

from pathlib import Path

from spinsail.pipeline.campaign import ensemble
from spinsail.pipeline.orchestration import reporting
from spinsail.sim.mpm.scenario import Scenario


def mpm_run(config: Path, scenario: Scenario, scenarios: Path, plume: bool, dest: Path) -> None:
    """Run one MPM member into ``dest``, reporting its simulated time to the runner."""
    # looked up at call time: tests stand in for a member's run
    ensemble.run_member(str(config), scenario, str(scenarios), plume, str(dest),
                        on_sample=reporting.sample_reporter(scenario.duration_s), report=reporting.line_reporter())
