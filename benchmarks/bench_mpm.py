"""MPM speed: particle-steps per second of the numba kernel and the numpy reference, and the
wall time of the full second-stage deployment run at the default resolution.

Targets: numba at least 30x numpy; the deployment run (>= 1000 sail particles,
4000 s simulated) under 15 minutes on a 2-core machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from spinsail.sim.config import load_config
from spinsail.sim.mpm import forces, kernel
from spinsail.sim.mpm.mesh import build_mesh
from spinsail.sim.mpm.scenario import build_model, geometry_from_spacecraft, initial_state, load_scenario
from spinsail.sim.mpm.stage import describe, prepare, run_to_files

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


ROUNDS = 5


def _seconds(fn, steps: int) -> float:
    t0 = time.perf_counter()
    fn(steps)
    return time.perf_counter() - t0


def kernel_rates(resolution: int, numpy_steps: int, numba_steps: int, split: bool = True) -> dict[str, float]:
    """Particle-steps per second of numpy, numba on one thread and on two, best of ROUNDS rounds,
    and the median over rounds of numba's best / numpy within the round.

    Each round runs all three back to back: this VM's speed drifts by tens of per cent over
    minutes, and a ratio is only fair between runs made under the same conditions.
    """
    craft = load_config(CONFIG)
    # The deployment scenario's model (quarter panels; split=False: one continuous sheet) at
    # this resolution, started flat.
    sc = replace(load_scenario("free_oscillation"), resolution=resolution, split_quadrants=split)
    mesh = build_mesh(geometry_from_spacecraft(craft), resolution, split_quadrants=split, hub_grading=sc.hub_grading)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    dt = forces.stable_step(model, sc.safety_factor)
    n = model.n_particles
    kernel.advance(y0, dt, 2, model, parallel=False)  # compile (cached on disk after the first run)
    kernel.advance(y0, dt, 2, model, parallel=True)
    lay = kernel.layout(model)
    print(f"resolution {resolution}: {model.spring_i.size} springs, {lay.band_springs} of them in "
          f"{lay.band_offset.size} bands ({lay.band_slots} slots); {model.link_p.size} tether legs")
    runs = {
        "numpy": (lambda s: forces.advance(y0, dt, s, model), numpy_steps),
        "numba": (lambda s: kernel.advance(y0, dt, s, model, parallel=False), numba_steps),
        "numba_parallel": (lambda s: kernel.advance(y0, dt, s, model, parallel=True), numba_steps),
    }
    rates: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(ROUNDS):
        for name, (fn, steps) in runs.items():
            rates[name].append(n * steps / _seconds(fn, steps))
    ratios = [max(a, b) / c for a, b, c in zip(rates["numba"], rates["numba_parallel"], rates["numpy"])]
    return {"particles": n, **{k: max(v) for k, v in rates.items()}, "median_ratio": float(np.median(ratios))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-full-run", action="store_true", help="only the kernel rates")
    args = parser.parse_args()
    bench: list[str] = []  # printed last, one line per figure
    for res, split, tag in ((4, True, "small"), (16, True, "default"), (16, False, "continuous")):
        r = kernel_rates(res, numpy_steps=200 if res > 4 else 1000, numba_steps=2000 if res > 4 else 20000,
                         split=split)
        best = max(r["numba"], r["numba_parallel"])
        print(f"resolution {res} ({'quarter panels' if split else 'one sheet'}): {r['particles']} particles; "
              f"particle-steps/s numpy {r['numpy']:.3g}, numba serial {r['numba']:.3g}, "
              f"numba parallel {r['numba_parallel']:.3g}; best numba / numpy = {best / r['numpy']:.1f}x "
              f"(median of the rounds' ratios {r['median_ratio']:.1f}x)")
        bench += [f"BENCH mpm_numpy_particle_steps_per_s_{tag} {r['numpy']:.4g} particle-steps/s",
                  f"BENCH mpm_numba_particle_steps_per_s_{tag} {r['numba']:.4g} particle-steps/s",
                  f"BENCH mpm_numba_parallel_particle_steps_per_s_{tag} {r['numba_parallel']:.4g} particle-steps/s",
                  f"BENCH mpm_numba_over_numpy_{tag} {best / r['numpy']:.2f} x",
                  f"BENCH mpm_numba_over_numpy_median_{tag} {r['median_ratio']:.2f} x"]
    if not args.skip_full_run:
        sc = load_scenario("deployment")
        p = prepare(CONFIG, sc)
        for line in describe(p):
            print(line)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_to_files(p, Path(tmp) / "deployment.parquet")
            wall = time.perf_counter() - t0
        print(f"deployment run: {p.model.n_particles} particles, {sc.duration_s:g} s simulated, {wall:.0f} s wall "
              f"(target < 900 s on 2 cores)")
        bench += [f"BENCH mpm_deployment_wall {wall:.1f} s",
                  f"BENCH mpm_deployment_particles {p.model.n_particles} particles"]
    print("\n".join(bench))


if __name__ == "__main__":
    main()
