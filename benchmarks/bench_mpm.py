"""MPM speed: particle-steps per second of the numba kernel and the numpy reference; velocity
Verlet against Runge-Kutta-Gill per simulated second (each at its own step) at 1 % and 100 %
stiffness, and the modes each gives; the second-stage deployment at the real stiffness with
Verlet, and RK-Gill on a shorter span of it.

Targets (docs/performance.md): numba at least 30x numpy; Verlet at least 4x RK-Gill per
simulated second; the deployment (resolution 16, 4000 s) at the real stiffness in at most
12 minutes on one core.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from spinsail.sim.config import load_config
from spinsail.sim.mpm import forces, kernel
from spinsail.sim.mpm.mesh import build_mesh
from spinsail.sim.mpm.scenario import build_model, geometry_from_spacecraft, initial_state, load_scenario
from spinsail.sim.mpm.integrate import INTEGRATORS, integrate_sampled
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


def _prepared(name: str, resolution: int, stiffness: float, integrator: str, duration_s: float):
    sc = replace(load_scenario(name), resolution=resolution, stiffness_scale=stiffness,
                 tether_stiffness_scale=stiffness, integrator=integrator, duration_s=duration_s)
    return prepare(CONFIG, sc, force=True)


def _run_seconds(p, n_samples: int) -> float:
    t0 = time.perf_counter()
    for _ in integrate_sampled(p.model, p.y0, p.dt_s, p.steps_per_sample, n_samples,
                               integrator=p.scenario.integrator):
        pass
    return time.perf_counter() - t0


def integrator_rates(name: str, resolution: int, stiffness: float, span_s: float) -> dict[str, float]:
    """Wall seconds per simulated second of each integrator at its own step, best of ROUNDS rounds
    run interleaved (the machine's speed drifts), and the ratio RK-Gill / Verlet."""
    preps = {i: _prepared(name, resolution, stiffness, i, max(span_s, 2.0) + 1.0) for i in INTEGRATORS}
    for p in preps.values():
        _run_seconds(p, 1)  # compile
    best = {i: math.inf for i in INTEGRATORS}
    for _ in range(ROUNDS):
        for i, p in preps.items():
            best[i] = min(best[i], _run_seconds(p, max(1, int(span_s))) / max(1, int(span_s)))
    v, r = preps["verlet"], preps["rkg"]
    print(f"{name} resolution {resolution}, stiffness {stiffness:g}: Verlet step {v.dt_s * 1e3:.4g} ms "
          f"(omega dt {v.dt_s * v.omega_max_rad_s:.3f}), RK-Gill step {r.dt_s * 1e3:.4g} ms "
          f"(omega dt {r.dt_s * r.omega_max_rad_s:.3f}); wall per simulated s: Verlet {best['verlet']:.3g} s, "
          f"RK-Gill {best['rkg']:.3g} s; ratio {best['rkg'] / best['verlet']:.2f}x")
    return {"verlet": best["verlet"], "rkg": best["rkg"], "ratio": best["rkg"] / best["verlet"]}


def mode_agreement(span_s: float) -> dict[str, float]:
    """B0, B1, B2 [f / f_spin] of the free oscillation (resolution 8, 1 %) with each integrator, and the
    largest relative difference: the same pipeline estimator on both runs' wx."""
    from spinsail.pipeline.checks.mpm_analysis import band_peak
    from spinsail.sim.fmm import craft_modes

    fmm = craft_modes(load_config(CONFIG)).modes
    out = {}
    for i in INTEGRATORS:
        p = _prepared("free_oscillation", 8, 0.01, i, span_s)
        t, w = [], []
        for ti, _, wi, _ in integrate_sampled(p.model, p.y0, p.dt_s, p.steps_per_sample, p.n_samples, integrator=i):
            t.append(ti)
            w.append(wi[0])
        t, w = np.asarray(t), np.asarray(w)
        keep = t >= 200.0  # past the start-up stretch
        f_spin = p.spin_rate_hz
        out[i] = [band_peak(t[keep], w[keep], 0.9 * m.f_norm * f_spin, 1.1 * m.f_norm * f_spin)[0] / f_spin
                  for m in fmm]
    dev = max(abs(a / b - 1) for a, b in zip(out["verlet"], out["rkg"]))
    print("free oscillation modes [f/f_spin]: " + "; ".join(
        f"{m.name} Verlet {a:.6f} RK-Gill {b:.6f}" for m, a, b in zip(fmm, out["verlet"], out["rkg"]))
        + f"; largest difference {dev:.2e}")
    return {"deviation": dev}


def step_costs(resolutions=(4, 8, 16), steps: int = 4000) -> dict[str, float]:
    """CPU seconds per step of each integrator's kernel on one thread (deployment scenario, 1 %),
    best of ROUNDS, at several resolutions: how the cost splits into a part fixed per step and a
    part per spring. Then the real-stiffness deployment (resolution 16, 4000 s) projected from
    each integrator's CPU time per step at that stiffness and its step count: the 12-minute
    budget's figure without the full run (which the wall time of the full run then confirms).

    Process CPU time, not wall time: other work on the machine then costs less of the figure."""
    out: dict[str, float] = {}
    for res in resolutions:
        p = _prepared("deployment", res, 0.01, "verlet", 10.0)
        per_step = _step_cpu(p, steps)
        print(f"deployment resolution {res}, 1 %: {p.model.n_particles} particles, {p.model.spring_i.size} springs, "
              f"{p.model.link_p.size} tether legs; CPU per step: Verlet {per_step['verlet'] * 1e6:.2f} us, "
              f"RK-Gill {per_step['rkg'] * 1e6:.2f} us")
        out[f"step_r{res}"] = per_step["verlet"]
    for integrator in INTEGRATORS:
        p = _prepared("deployment", 16, 1.0, integrator, 4000.0)
        cpu = _step_cpu(p, steps // 4 if integrator == "rkg" else steps)[integrator]
        n_steps = p.n_samples * p.steps_per_sample
        out[f"projected_{integrator}"] = cpu * n_steps
        print(f"deployment resolution 16 at the real stiffness, {integrator}: step {p.dt_s * 1e3:.4g} ms, "
              f"{n_steps:.4g} steps for 4000 s, CPU per step {cpu * 1e6:.2f} us: projected {cpu * n_steps:.0f} s "
              "on one core (target <= 720 s for Verlet)")
    return out


def _step_cpu(p, steps: int) -> dict[str, float]:
    """Best-of-ROUNDS process CPU seconds per step of the kernel of ``p``'s integrator (and, when
    that is Verlet, of RK-Gill on the same model and step too), one thread."""
    model, y0, dt = p.model, p.y0, p.dt_s
    carry = kernel.internal_forces(y0, model)
    runs = {"verlet": lambda: kernel.advance_verlet(y0, carry, dt, steps, model, parallel=False),
            "rkg": lambda: kernel.advance(y0, dt, steps, model, parallel=False)}
    if p.scenario.integrator == "rkg":
        runs.pop("verlet")
    for fn in runs.values():
        fn()  # compile or load from the cache
    best = {k: math.inf for k in runs}
    for _ in range(ROUNDS):
        for k, fn in runs.items():
            t0 = time.process_time()
            fn()
            best[k] = min(best[k], (time.process_time() - t0) / steps)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-full-run", action="store_true", help="only the kernel rates and the integrators")
    parser.add_argument("--quick", action="store_true", help="short spans (a smoke test of this script)")
    args = parser.parse_args()
    bench: list[str] = []  # printed last, one line per figure
    for name, res, stiffness, span in (("free_oscillation", 8, 0.01, 20.0), ("free_oscillation", 8, 1.0, 4.0),
                                       ("deployment", 16, 0.01, 10.0), ("deployment", 16, 1.0, 2.0)):
        r = integrator_rates(name, res, stiffness, span / (4 if args.quick else 1))
        tag = f"{name}_r{res}_{'real' if stiffness == 1.0 else 'soft'}"
        bench += [f"BENCH mpm_verlet_over_rkg_{tag} {r['ratio']:.2f} x",
                  f"BENCH mpm_verlet_wall_per_sim_s_{tag} {r['verlet']:.4g} s"]
    costs = step_costs(steps=1000 if args.quick else 4000)
    bench += [f"BENCH mpm_verlet_cpu_per_step_{k[5:]} {v * 1e6:.3g} us" for k, v in costs.items() if k.startswith("step_")]
    bench += [f"BENCH mpm_deployment_real_stiffness_{k} {v:.0f} s" for k, v in costs.items() if k.startswith("projected_")]
    modes = mode_agreement(400.0 if args.quick else 1500.0)
    bench.append(f"BENCH mpm_verlet_rkg_mode_deviation {modes['deviation']:.3g} 1")
    for res, split, tag in (() if args.quick else ((4, True, "small"), (16, True, "default"), (16, False, "continuous"))):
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
        # The deployment at the real stiffness (membrane and tethers), Verlet over the whole span on
        # one thread; RK-Gill over a shorter span of the same run.
        span = 400.0 if args.quick else 4000.0
        p = _prepared("deployment", 16, 1.0, "verlet", span)
        for line in describe(p):
            print(line)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_to_files(p, Path(tmp) / "deployment.parquet")
            wall = time.perf_counter() - t0
        rk_span = 20.0 if args.quick else 100.0
        rk = _prepared("deployment", 16, 1.0, "rkg", rk_span)
        _run_seconds(rk, 1)
        rk_per_s = _run_seconds(rk, int(rk_span)) / rk_span
        print(f"deployment at the real stiffness: {p.model.n_particles} particles, {span:g} s simulated, Verlet "
              f"{wall:.0f} s wall (target <= 720 s on one core); RK-Gill {rk_per_s:.3g} s per simulated s over "
              f"{rk_span:g} s, {rk_per_s * span:.0f} s for the span ({rk_per_s * span / wall:.2f}x)")
        bench += [f"BENCH mpm_deployment_real_stiffness_verlet_wall {wall:.1f} s",
                  f"BENCH mpm_deployment_real_stiffness_rkg_projected_wall {rk_per_s * span:.1f} s",
                  f"BENCH mpm_deployment_real_stiffness_verlet_over_rkg {rk_per_s * span / wall:.2f} x",
                  f"BENCH mpm_deployment_particles {p.model.n_particles} particles"]
    print("\n".join(bench))


if __name__ == "__main__":
    main()
