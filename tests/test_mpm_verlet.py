"""Velocity Verlet, the MPM's default integrator: against RK-Gill, its conservation laws, exact
impulses, bit-for-bit threads and chunks, and the stability bound and checks that set its step."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from spinsail.sim.mpm import forces, kernel
from spinsail.sim.mpm.forces import make_model, pack
from spinsail.sim.mpm.integrate import (FAST_STRAIN_LIMIT, StabilityMonitor, UnstableStep, integrate,
                                        integrate_sampled, stable_step, steps_per_sample)
from spinsail.sim.mpm.mesh import build_mesh
from spinsail.sim.mpm.scenario import Scenario, build_model, initial_state, load_scenario

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


def _model(geom, sc: Scenario):
    mesh = build_mesh(geom, sc.resolution, split_quadrants=sc.split_quadrants)
    return mesh, build_model(mesh, sc)


def _small(**kw) -> Scenario:
    base = dict(name="t", resolution=4, stiffness_scale=0.01, tether_stiffness_scale=0.01, damping_ratio=0.0,
                safety_factor=0.8, transverse_rate_rad_s=0.005, deflection_rad=0.01, compression_alpha=0.01)
    return Scenario(**(base | kw))


def test_verlet_is_second_order_on_a_spring():
    # Two particles on one spring: the separation is a cosine; halving the step quarters the error.
    model = make_model([0.1, 0.3], [0], [1], [1.0], [40.0], [0.0], [1.0], np.zeros(0, int), np.zeros((0, 3)),
                       [], [], [], [], 10.0, [1.0, 1.0, 1.0])
    x = np.array([[0.0, 0, 0], [1.05, 0, 0]])
    y0 = pack(x, np.zeros((2, 3)), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    omega = math.sqrt(40.0 / (0.1 * 0.3 / 0.4))
    errors = []
    for n in (400, 800):
        y, _ = kernel.advance_verlet(y0, kernel.internal_forces(y0, model), 1.0 / n, n, model)
        errors.append(abs(y[3] - y[0] - 1.0 - 0.05 * math.cos(omega)))
    assert 3.6 < errors[0] / errors[1] < 4.4  # 2^2


def test_verlet_body_rates_follow_rk_gill(geom, craft):
    # The same deflected, nutating sail for 60 s: the body rates of the two integrators agree to a
    # small fraction of their RMS (both resolve the sail's modes; they differ in the fast ones).
    sc = _small(damping_ratio=0.02)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    rates = {}
    for integrator in ("verlet", "rkg"):
        nsps, dt = steps_per_sample(stable_step(model, y0, 0.8, integrator=integrator, damping_ratio=0.02), 1.0)
        rates[integrator] = np.array([w for _, _, w, _ in integrate_sampled(model, y0, dt, nsps, 60,
                                                                            integrator=integrator)])
    transverse = rates["rkg"][:, :2]
    diff = rates["verlet"][:, :2] - transverse
    assert np.sqrt(np.mean(diff**2)) < 2e-3 * np.sqrt(np.mean(transverse**2))
    assert np.max(np.abs(rates["verlet"][:, 2] / rates["rkg"][:, 2] - 1)) < 1e-4


def test_angular_momentum_conserved_to_1e10_without_torque(geom, craft):
    sc = _small(damping_ratio=0.05, resolution=6)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    nsps, dt = steps_per_sample(stable_step(model, y0, 0.8, damping_ratio=0.05), 1.0)
    h0 = forces.angular_momentum(y0, model)
    drift = [np.linalg.norm(forces.angular_momentum(y, model) - h0) / np.linalg.norm(h0)
             for _, y in integrate(model, y0, dt, nsps, 120)]
    assert max(drift) < 1e-10


def test_energy_bounded_without_damping(geom, craft):
    # Symplectic: the free sail's energy (no tethers to the body; alpha = 1, so the forces are
    # smooth) oscillates about its start and does not drift, at the shipped safety factor. (The
    # tethered undamped sail drifts slowly at this step through the body's coupling: the shipped
    # scenarios are all damped, docs/validation.md.)
    sc = _small(compression_alpha=1.0)
    mesh, tethered = _model(geom, sc)
    model = replace(tethered, link_k=np.zeros_like(tethered.link_k))
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    nsps, dt = steps_per_sample(stable_step(model, y0, 0.8), 1.0)
    e0 = sum(forces.energy(y0, model))
    e = np.array([sum(forces.energy(y, model)) for _, y in integrate(model, y0, dt, nsps, 200)])
    assert np.max(np.abs(e - e0)) < 1e-6 * e0
    # no secular growth: the last quarter deviates no more than the first
    q = e.size // 4
    assert np.max(np.abs(e[-q:] - e0)) < 3 * np.max(np.abs(e[:q] - e0))


def test_a_firings_angular_impulse_is_torque_times_pulse_length(geom, craft):
    # A torque about the spin axis, held over a pulse that starts and ends on hold edges: the
    # angular momentum about the axis changes by torque x length, to round-off.
    sc = _small(transverse_rate_rad_s=0.0, deflection_rad=0.0, damping_ratio=0.02)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    nsps, dt = steps_per_sample(stable_step(model, y0, 0.8, damping_ratio=0.02), 1.0)
    torque = np.array([0.0, 0.0, 0.05])
    pulse = (2.0, 3.5)  # [s], on the 1/8 s holds

    def external(t, y):
        on = pulse[0] - 1e-9 <= t < pulse[1] - 1e-9
        return None, None, (torque if on else None)

    *_, (t, y) = integrate(model, y0, dt, nsps, 5, external=external)
    dh = forces.angular_momentum(y, model) - forces.angular_momentum(y0, model)
    assert dh[2] == pytest.approx(torque[2] * (pulse[1] - pulse[0]), rel=1e-9)


@pytest.mark.parametrize("resolution", [4, 8])
def test_verlet_gives_the_same_bits_on_one_thread_or_two_and_in_chunks(geom, craft, resolution):
    sc = replace(load_scenario("free_oscillation"), resolution=resolution, damping_ratio=0.05)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    dt = stable_step(model, y0, 0.8, damping_ratio=0.05)
    ext = np.random.default_rng(1).normal(0.0, 1e-4, (model.n_particles, 3))
    c0 = kernel.internal_forces(y0, model)
    a = kernel.advance_verlet(y0, c0, dt, 300, model, ext, parallel=False)
    b = kernel.advance_verlet(y0, c0, dt, 300, model, ext, parallel=True)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    half = kernel.advance_verlet(y0, c0, dt, 120, model, ext, parallel=False)
    c = kernel.advance_verlet(*half, dt, 180, model, ext, parallel=True)
    assert np.array_equal(a[0], c[0]) and np.array_equal(a[1], c[1])


def test_compiled_internal_forces_are_the_numpy_reference_forces(geom, craft):
    sc = _small(damping_ratio=0.05)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    y, _ = kernel.advance_verlet(y0, kernel.internal_forces(y0, model), 1e-3, 50, model)
    n = model.n_particles
    ref = forces.derivatives(y, model)[3 * n:6 * n].reshape(n, 3) * model.mass[:, None]
    got = kernel.internal_forces(y, model)[:3 * n].reshape(3, n).T
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_the_tangent_bound_is_the_dense_highest_frequency(geom, craft):
    sc = _small()
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    w = np.repeat(1.0 / np.sqrt(model.mass), 3)
    k = forces.tangent_stiffness(y0, model).toarray()
    dense = math.sqrt(np.linalg.eigvalsh(w[:, None] * k * w[None, :])[-1])
    assert forces.max_frequency(y0, model) == pytest.approx(dense, rel=1e-6)
    # ... which the Gershgorin bound (RK-Gill's step) overestimates
    assert forces.stability_omega(model)[1] > 1.05 * dense


def test_verlet_is_stable_below_its_limit_and_not_beyond(geom, craft):
    # The damped oscillator limit omega dt = 2 (sqrt(1 + zeta^2) - zeta) on the tangent's highest
    # frequency holds on the sail: 0.95 of it stays bounded; 1.3 of it blows up, or (the compression
    # kink capping the growth) leaves the stiffest springs oscillating at the step's scale.
    sc = _small(damping_ratio=0.02, resolution=6)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    c0 = kernel.internal_forces(y0, model)
    omega = forces.max_frequency(y0, model)
    ok, _ = kernel.advance_verlet(y0, c0, 0.95 * forces.verlet_limit(0.02) / omega, 20000, model)
    bad, _ = kernel.advance_verlet(y0, c0, 1.3 * forces.verlet_limit(0.02) / omega, 20000, model)
    assert np.all(np.isfinite(ok)) and abs(ok[-1] / y0[-1] - 1) < 0.01 and math.hypot(ok[-3], ok[-2]) < 0.02
    assert (not np.all(np.isfinite(bad))
            or StabilityMonitor(model, 1.0, None).values(bad)["fast_strain_ratio"] > FAST_STRAIN_LIMIT)


def test_monitor_fails_a_step_beyond_the_limit_and_passes_the_shipped_one(geom, craft):
    sc = _small(damping_ratio=0.02)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    limit = forces.verlet_limit(0.02)
    omega = forces.max_frequency(y0, model)
    StabilityMonitor(model, 0.8 * limit / omega, limit).check(0.0, y0)
    with pytest.raises(UnstableStep, match="beyond the integrator's limit"):
        StabilityMonitor(model, 1.05 * limit / omega, limit).check(0.0, y0)


def test_a_kink_capped_step_shows_as_fast_strain_while_the_state_stays_finite(geom, craft):
    # Just past the limit the compression kink of eq. (16) keeps the run finite, but the stiffest
    # springs then oscillate at the step's scale: the fast strain flags it, and not a stable step.
    sc = replace(load_scenario("free_oscillation"), resolution=8)
    mesh, model = _model(geom, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    omega = forces.max_frequency(y0, model)
    ratios = {}
    for factor in (0.8, 1.1):
        dt = factor * forces.verlet_limit(sc.damping_ratio) / omega
        monitor = StabilityMonitor(model, dt, None)
        y, c = y0, kernel.internal_forces(y0, model)
        seen = []
        for _ in range(6):
            y, c = kernel.advance_verlet(y, c, dt, int(10.0 / dt), model)
            seen.append(monitor.values(y)["fast_strain_ratio"])
        assert np.all(np.isfinite(y))
        ratios[factor] = max(seen[2:])
    assert ratios[0.8] < 0.1 * FAST_STRAIN_LIMIT
    assert ratios[1.1] > FAST_STRAIN_LIMIT


def test_integrator_is_a_checked_scenario_key_and_an_mpm_run_option(tmp_path):
    from click.testing import CliRunner

    from spinsail.core.errors import InputError
    from spinsail.core.telemetry import read_telemetry
    from spinsail.pipeline.cli import main
    from spinsail.sim.mpm.scenario import scenario_from_mapping, with_overrides

    with pytest.raises(InputError, match="integrator: must be one of verlet, rkg"):
        scenario_from_mapping("x", {"integrator": "euler"}, "s.toml: scenario.x")
    assert with_overrides(load_scenario("deployment"), integrator="rkg").integrator == "rkg"
    (tmp_path / "s.toml").write_text('[scenario.tiny]\nresolution = 4\nstiffness_scale = 0.01\n'
                                     'tether_stiffness_scale = 0.01\ndamping_ratio = 0.02\nduration_s = 20.0\n'
                                     'safety_factor = 0.8\ntransverse_rate_rad_s = 0.005\n')
    rates = {}
    for integrator in ("verlet", "rkg"):
        out = tmp_path / f"{integrator}.parquet"
        res = CliRunner().invoke(main, ["mpm", "run", str(CONFIG), "--scenario", "tiny", "--scenarios",
                                        str(tmp_path / "s.toml"), "--out", str(out), "--no-progress",
                                        "--integrator", integrator])
        assert res.exit_code == 0, res.output
        assert ("velocity Verlet" if integrator == "verlet" else "Runge-Kutta-Gill") in res.output
        frame, meta = read_telemetry(out)
        assert ("velocity Verlet step" if integrator == "verlet" else "Runge-Kutta-Gill step") in meta["notes"]
        rates[integrator] = frame[["wx", "wy"]].to_numpy()
    rms = np.sqrt(np.mean(rates["rkg"] ** 2))
    assert np.sqrt(np.mean((rates["verlet"] - rates["rkg"]) ** 2)) < 2e-3 * rms


def test_the_wall_estimate_counts_force_evaluations_not_steps():
    from spinsail.sim.mpm.stage import SAMPLE_OVERHEAD_S, estimate_resources

    sc = load_scenario("deployment")
    steps = {i: estimate_resources(replace(sc, integrator=i), 1e-3, 1000) for i in ("verlet", "rkg")}
    kernel_s = {i: r.wall_s - r.samples * SAMPLE_OVERHEAD_S for i, r in steps.items()}
    assert steps["verlet"].steps == steps["rkg"].steps
    assert kernel_s["verlet"] == pytest.approx(kernel_s["rkg"] / 4)
