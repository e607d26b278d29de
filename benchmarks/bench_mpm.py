"""MPM speed: particle-steps per second of the numba kernel and the numpy reference, and the
wall time of the full second-stage deployment run at the default resolution.

Targets (issue 5): numba at least 30x numpy; the deployment run (>= 1000 sail particles,
4000 s simulated) under 15 minutes on a 2-core machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from sim.config import load_config
from sim.mpm import forces, kernel
from sim.mpm.mesh import build_mesh
from sim.mpm.scenario import build_model, geometry_from_spacecraft, initial_state, load_scenario
from sim.mpm.stage import describe, prepare, run_to_files

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


def rate(fn, n_particles: int, steps: int) -> float:
    """Particle-steps per second of ``fn(steps)`` (best of three)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, time.perf_counter() - t0)
    return n_particles * steps / best


def kernel_rates(resolution: int, numpy_steps: int, numba_steps: int) -> dict[str, float]:
    craft = load_config(CONFIG)
    # The deployment scenario's model (quarter panels) at this resolution, started flat.
    sc = replace(load_scenario("free_oscillation"), resolution=resolution)
    mesh = build_mesh(geometry_from_spacecraft(craft), resolution, split_quadrants=sc.split_quadrants)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    dt = forces.stable_step(model, sc.safety_factor)
    n = model.n_particles
    kernel.advance(y0, dt, 2, model, parallel=False)  # compile (cached on disk after the first run)
    kernel.advance(y0, dt, 2, model, parallel=True)
    lay = kernel.layout(model)
    print(f"resolution {resolution}: {model.spring_i.size} springs, {lay.band_springs} of them in "
          f"{lay.band_offset.size} bands ({lay.band_slots} slots); {model.link_p.size} tether legs")
    return {
        "particles": n,
        "numpy": rate(lambda s: forces.advance(y0, dt, s, model), n, numpy_steps),
        "numba": rate(lambda s: kernel.advance(y0, dt, s, model, parallel=False), n, numba_steps),
        "numba_parallel": rate(lambda s: kernel.advance(y0, dt, s, model, parallel=True), n, numba_steps),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-full-run", action="store_true", help="only the kernel rates")
    args = parser.parse_args()
    for res in (4, 16):
        r = kernel_rates(res, numpy_steps=200 if res > 4 else 1000, numba_steps=2000 if res > 4 else 20000)
        best = max(r["numba"], r["numba_parallel"])
        print(f"resolution {res}: {r['particles']} particles; particle-steps/s numpy {r['numpy']:.3g}, "
              f"numba serial {r['numba']:.3g}, numba parallel {r['numba_parallel']:.3g}; "
              f"best numba / numpy = {best / r['numpy']:.1f}x")
        tag = "default" if res == 16 else "small"
        print(f"BENCH mpm_numpy_particle_steps_per_s_{tag} {r['numpy']:.4g} particle-steps/s")
        print(f"BENCH mpm_numba_particle_steps_per_s_{tag} {r['numba']:.4g} particle-steps/s")
        print(f"BENCH mpm_numba_parallel_particle_steps_per_s_{tag} {r['numba_parallel']:.4g} particle-steps/s")
        print(f"BENCH mpm_numba_over_numpy_{tag} {best / r['numpy']:.2f} x")
    if args.skip_full_run:
        return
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
    print(f"BENCH mpm_deployment_wall {wall:.1f} s")
    print(f"BENCH mpm_deployment_particles {p.model.n_particles} particles")


if __name__ == "__main__":
    main()
