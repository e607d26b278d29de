"""MPM: mesh, forces, integrator, kernel, scenarios, stage runner. Small meshes, short spans."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spinsail.core.errors import InputError
from spinsail.core.products import column_units, read_product
from spinsail.core.telemetry import read_telemetry
from spinsail.pipeline.checks import mpm_checks
from spinsail.pipeline.checks.mpm_analysis import band_peak, rigid_nutation, sine_frequency
from spinsail.pipeline.cli import main
from spinsail.sim.mpm import forces, kernel
from spinsail.sim.mpm.forces import make_model, pack
from spinsail.sim.mpm.mesh import build_mesh
from spinsail.sim.mpm.integrate import DIAGNOSTICS_UNITS, integrate, steps_per_sample
from spinsail.sim.mpm.scenario import (Scenario, build_model, fold_factors, gathered_positions, initial_state,
                              load_scenario, load_scenarios, scenario_from_mapping, spin_axis_inertia)
from spinsail.sim.mpm.stage import RunDiverged, RunInterrupted, prepare, run_to_files, sidecar_paths

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


def _polygon_area(mesh) -> float:
    p = mesh.x0[mesh.triangles]
    return float(0.5 * np.abs(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2]).sum())


def test_lumped_mass_is_membrane_patches_tips_and_tether_halves(craft, geom):
    for split in (False, True):
        mesh = build_mesh(geom, 8, split_quadrants=split)
        patches = sum(p.mass_kg * p.copies for p in craft.sail.patches)
        tethers_on_sail = 0.5 * craft.tether.mass_kg * craft.tether.count
        expected = (_polygon_area(mesh) * craft.sail.areal_density_kg_m2 + patches + 4 * craft.sail.tip_mass_kg
                    + tethers_on_sail)
        assert mesh.mass.sum() == pytest.approx(expected, rel=1e-12)
        assert mesh.body_mass_kg == pytest.approx(craft.body.mass_kg + tethers_on_sail, rel=1e-12)


def test_membrane_area_converges_to_square_minus_hole(craft, geom):
    exact = 0.5 * craft.sail.diagonal_m**2 - math.pi * craft.sail.attachment_radius_m**2
    err = [abs(_polygon_area(build_mesh(geom, n)) / exact - 1) for n in (8, 16)]
    assert err[1] < err[0] < 2e-3


def test_tip_masses_sit_at_the_corners(craft, geom):
    mesh = build_mesh(geom, 8)
    r = np.hypot(mesh.x0[mesh.corner_nodes, 0], mesh.x0[mesh.corner_nodes, 1])
    np.testing.assert_allclose(r, craft.sail.half_diagonal_m, rtol=1e-12)
    assert np.all(mesh.mass[mesh.corner_nodes] > craft.sail.tip_mass_kg)


def test_default_deployment_mesh_has_at_least_1000_sail_particles(geom):
    sc = load_scenario("deployment")
    assert build_mesh(geom, sc.resolution, split_quadrants=sc.split_quadrants).x0.shape[0] >= 1000


def test_springs_store_the_continuum_energy_of_an_isotropic_strain(craft, geom):
    # Virtual work with diagonal elasticity: under eps in every in-plane direction the springs
    # store the membrane's E h A eps^2 / (1 - nu).
    mesh = build_mesh(geom, 8)
    eps = 1e-4
    stored = 0.5 * np.sum(mesh.spring_k * (eps * mesh.spring_l0) ** 2)
    e_h = craft.sail.youngs_modulus_pa * craft.sail.thickness_m
    assert stored == pytest.approx(e_h * _polygon_area(mesh) * eps**2 / (1 - craft.sail.poisson_ratio), rel=1e-12)


def test_gathered_cross_leaves_every_spring_slack_and_lowers_spin_inertia(geom):
    mesh = build_mesh(geom, 8, split_quadrants=True)
    x = gathered_positions(mesh, 0.1)
    length = np.linalg.norm(x[mesh.springs[:, 1]] - x[mesh.springs[:, 0]], axis=1)
    assert np.all(length <= mesh.spring_l0 * (1 + 1e-12))
    # the fold turns each line about its hinge on the hole's edge: the hinges stay put
    hinge = mesh.ring == 0
    np.testing.assert_allclose(x[hinge], mesh.x0[hinge], atol=1e-12)
    assert spin_axis_inertia(x, mesh) < spin_axis_inertia(mesh.x0, mesh)


def test_uneven_release_folds_each_quarter_panel_by_its_own_factor_and_keeps_the_final_spin(craft, geom):
    """An ensemble member's release asymmetry: four fold factors, drawn from the seed, one per panel;
    the start's spin still gives the scenario's spin once deployed (angular momentum)."""
    mesh = build_mesh(geom, 8, split_quadrants=True)
    base = Scenario(name="g", resolution=8, split_quadrants=True, start="gathered", gather_factor=0.1)
    member = replace(base, perturbation_seed=3, perturbation_asymmetry_rel=0.05)
    f = fold_factors(member)
    assert f.shape == (4,) and np.all(f != 1.0) and np.std(f) < 0.2  # four draws near 1
    np.testing.assert_array_equal(fold_factors(member), f)  # seeded
    assert np.all(fold_factors(base) == 1.0) and np.all(fold_factors(replace(member, perturbation_seed=-1)) == 1.0)
    x = gathered_positions(mesh, 0.1 * f)
    for q in range(4):  # each panel is the uniform fold of its own factor
        own = mesh.quadrant == q
        np.testing.assert_allclose(x[own], gathered_positions(mesh, 0.1 * f[q])[own], atol=1e-12)
    y_base, w_base = initial_state(mesh, base, craft.spin_rate_hz)
    y_member, w_member = initial_state(mesh, member, craft.spin_rate_hz)
    assert w_member != w_base
    x_member = y_member[: 3 * len(mesh.x0)].reshape(-1, 3)
    omega = 2 * math.pi * craft.spin_rate_hz
    assert w_member * spin_axis_inertia(x_member, mesh) == pytest.approx(omega * spin_axis_inertia(mesh.x0, mesh),
                                                                         rel=1e-12)


def test_asymmetry_level_is_a_checked_relative_sigma():
    with pytest.raises(InputError, match="perturbation_asymmetry_rel"):
        scenario_from_mapping("x", {"perturbation_asymmetry_rel": 0.5}, "scenario x")
    with pytest.raises(InputError, match="perturbation_asymmetry_rel"):
        scenario_from_mapping("x", {"perturbation_asymmetry_rel": -0.01}, "scenario x")


def _two_particle_model(k=40.0, c=0.0):
    return make_model([0.1, 0.3], [0], [1], [1.0], [k], [c], [1.0], np.zeros(0, np.int64), np.zeros((0, 3)),
                      np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), 10.0, [1.0, 1.0, 1.0])


def test_rk_gill_is_fourth_order_on_a_spring():
    model = _two_particle_model()
    x = np.array([[0.0, 0, 0], [1.05, 0, 0]])
    y0 = pack(x, np.zeros((2, 3)), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    m_red = 0.1 * 0.3 / 0.4
    omega = math.sqrt(40.0 / m_red)
    t_end = 1.0
    errors = []
    for n in (200, 400):
        y = forces.advance(y0, t_end / n, n, model)
        sep = y[3] - y[0] - 1.0
        errors.append(abs(sep - 0.05 * math.cos(omega * t_end)))
    assert 13.0 < errors[0] / errors[1] < 19.0  # 2^4 = 16


def test_numba_kernel_matches_numpy_over_many_steps(geom, craft):
    r = mpm_checks.check_kernel_agreement(geom, craft.spin_rate_hz, nsteps=400)
    assert r.passed, r


@pytest.mark.parametrize("resolution", [4, 8])
def test_kernel_gives_the_same_bits_on_one_thread_or_two(geom, craft, resolution):
    # The two parts of the particle split run side by side or one after the other; every sum is
    # taken in the same order either way, so the states must be identical, not merely close.
    sc = replace(load_scenario("free_oscillation"), resolution=resolution, damping_ratio=0.05)
    mesh = build_mesh(geom, resolution)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    dt = forces.stable_step(model, sc.safety_factor)
    lay = kernel.layout(model)
    assert 0 < lay.part_ptr[1] < model.n_particles and lay.cross_ab.shape[0] > 0  # both parts and crossings
    # Band slots on both sides of the split, so the slots below part 1 are evaluated by both parts.
    assert np.all(lay.band_lo < lay.part_ptr[1]) and np.all(lay.band_hi > lay.part_ptr[1])
    ext = np.random.default_rng(1).normal(0.0, 1e-4, (model.n_particles, 3))
    a = kernel.advance(y0, dt, 300, model, ext, parallel=False)
    b = kernel.advance(y0, dt, 300, model, ext, parallel=True)
    assert np.array_equal(a, b)
    ref = forces.advance(y0, dt, 300, model, ext)
    assert np.max(np.abs(a - ref)) <= mpm_checks.KERNEL_AGREEMENT_TOL * np.max(np.abs(ref))


@pytest.mark.parametrize("split", [False, True])
def test_mesh_numbering_puts_the_springs_in_bands_of_fixed_index_offset(geom, split):
    # Ring by ring numbering: along a ring (offset 1), across rings (the ring's length) and the two
    # diagonals; only the wrap of a continuous ring is left to the kernel's one-by-one loop.
    mesh = build_mesh(geom, 8, split_quadrants=split)
    lay = kernel.layout(build_model(mesh, load_scenario("free_oscillation")))
    ring = 9 if split else 32
    assert sorted(lay.band_offset.tolist()) == [1, ring - 1, ring, ring + 1]
    n_springs = mesh.springs.shape[0]
    assert lay.band_springs == n_springs if split else n_springs - lay.band_springs <= 2 * 9
    assert lay.band_springs + lay.inner_ab.shape[0] + lay.cross_ab.shape[0] // 2 == n_springs


def test_empty_band_slot_between_coincident_particles_gives_no_force():
    # Slot 1 of the offset-1 band has no spring, and its two particles sit on the same point: the
    # slot must give exactly nothing (not 0 / 0), as in the numpy reference.
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [2.0, 0.1, 0], [3.0, 0, 0.1]])
    none = np.zeros(0)
    model = make_model(np.full(5, 0.1), [0, 2, 3], [1, 3, 4], [0.9, 1.1, 1.0], [50.0, 50.0, 50.0],
                       [0.1, 0.1, 0.1], [0.5, 0.5, 0.5], np.zeros(0, dtype=np.int64), np.zeros((0, 3)),
                       none, none, none, none, 10.0, np.array([1.0, 1.0, 2.0]))
    lay = kernel.layout(model)
    assert lay.band_offset.tolist() == [1] and lay.band_slots == 4 and lay.band_springs == 3
    y0 = pack(x, np.zeros((5, 3)), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    a = kernel.advance(y0, 1e-3, 50, model)
    b = forces.advance(y0, 1e-3, 50, model)
    assert np.all(np.isfinite(a))
    assert np.max(np.abs(a - b)) <= 1e-13


def test_kernel_layout_round_trips_the_state(geom):
    y = np.random.default_rng(2).normal(size=6 * 7 + 13)
    assert np.array_equal(kernel.from_kernel(kernel.to_kernel(y, 7), 7), y)


def test_angular_momentum_conserved_and_energy_bounded_without_damping(geom, craft):
    t, h, e = mpm_checks.conservation_run(geom, craft.spin_rate_hz, duration_s=60.0)
    dh = np.max(np.linalg.norm(h - h[0], axis=1)) / np.linalg.norm(h[0])
    assert dh < mpm_checks.ANGULAR_MOMENTUM_TOL
    assert np.max(np.abs(e - e[0])) / e[0] < mpm_checks.ENERGY_BOUND_TOL


def test_damping_dissipates_energy_but_keeps_angular_momentum(geom, craft):
    sc = Scenario(name="t", resolution=4, stiffness_scale=0.01, tether_stiffness_scale=0.01, damping_ratio=0.1,
                  deflection_rad=0.02,
                  transverse_rate_rad_s=0.005)
    mesh = build_mesh(geom, 4)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    nsps, dt = steps_per_sample(forces.stable_step(model, 0.8), 1.0)
    *_, (t, y) = integrate(model, y0, dt, nsps, 60)
    h0, h1 = forces.angular_momentum(y0, model), forces.angular_momentum(y, model)
    assert np.linalg.norm(h1 - h0) / np.linalg.norm(h0) < 1e-9
    assert sum(forces.energy(y, model)) < sum(forces.energy(y0, model)) * (1 - 1e-4)


def test_external_body_force_changes_linear_momentum_by_impulse(geom, craft):
    sc = Scenario(name="t", resolution=4, stiffness_scale=0.01, tether_stiffness_scale=0.01)
    mesh = build_mesh(geom, 4)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, craft.spin_rate_hz)
    n = model.n_particles
    f_body = np.array([0.0, 0.0, 0.02])
    f_part = np.zeros((n, 3))
    f_part[:, 0] = 1e-4

    def momentum(y):
        v = y[3 * n:6 * n].reshape(n, 3)
        return (mesh.mass[:, None] * v).sum(axis=0) + model.body_mass_kg * y[6 * n + 3:6 * n + 6]

    nsps, dt = steps_per_sample(forces.stable_step(model, 0.8), 1.0)
    *_, (t, y) = integrate(model, y0, dt, nsps, 10, external=lambda t, y: (f_part, f_body, None))
    np.testing.assert_allclose(momentum(y) - momentum(y0), (f_body + f_part.sum(axis=0)) * t, atol=1e-12)


def test_rigid_limit_nutation_rate(geom, craft):
    sc = replace(load_scenario("rigid_check"), resolution=4, duration_s=300.0, stiffness_scale=0.03,
                 tether_stiffness_scale=0.03)
    r = mpm_checks.check_rigid_nutation(geom, sc, craft.spin_rate_hz)
    assert r.passed, r


def test_spin_drops_with_angular_momentum_conserved_as_the_cross_spreads(geom, craft):
    sc = replace(load_scenario("deployment"), resolution=4, duration_s=120.0)
    mesh = build_mesh(geom, 4, split_quadrants=True)
    model = build_model(mesh, sc)
    y0, spin0 = initial_state(mesh, sc, craft.spin_rate_hz)
    nsps, dt = steps_per_sample(forces.stable_step(model, sc.safety_factor), 1.0)
    ts, wz, tip = [], [], []
    for t, y in integrate(model, y0, dt, nsps, 120):
        ts.append(t)
        wz.append(y[-1])
        x = y[:3 * model.n_particles].reshape(-1, 3)
        tip.append(np.hypot(x[mesh.corner_nodes, 0], x[mesh.corner_nodes, 1]).mean())
    wz = np.asarray(wz)
    assert wz[-60:].mean() < 0.995 * spin0  # the spin drops ...
    h0, h1 = forces.angular_momentum(y0, model), forces.angular_momentum(y, model)
    assert np.linalg.norm(h1 - h0) / np.linalg.norm(h0) < 1e-9
    # ... to what the conserved H_z and the spread sail's inertia J give (in-plane stretch included)
    x = y[:3 * model.n_particles].reshape(-1, 3)
    assert wz[-60:].mean() == pytest.approx(h1[2] / spin_axis_inertia(x, mesh), rel=0.03)
    # the panels spread from the cross to the square: the outer part of every quarter panel,
    # gathered to a tenth of its 90 degree span, opens to most of it (a panel held at one
    # tether stays a strip of about 10 deg); the corners stay out
    assert min(tip) > 0.95 * craft.sail.half_diagonal_m
    r = np.hypot(x[:, 0], x[:, 1])
    for q in range(4):
        outer = (mesh.quadrant == q) & (r > 0.55 * craft.sail.half_diagonal_m)
        span = np.ptp(np.unwrap(np.arctan2(x[outer, 1], x[outer, 0])))
        assert math.degrees(span) > 60.0  # 74 deg on this coarse mesh at 120 s, 86 deg at resolution 8


def test_band_peak_and_sine_fit_recover_a_tone():
    t = np.arange(0.0, 800.0)
    x = 0.01 * np.cos(2 * math.pi * 0.0371 * t + 0.4) + 0.002 * np.cos(2 * math.pi * 0.06 * t)
    f, a = band_peak(t, x, 0.03, 0.045)
    assert f == pytest.approx(0.0371, rel=1e-3)
    assert sine_frequency(t, x - 0.002 * np.cos(2 * math.pi * 0.06 * t), f) == pytest.approx(0.0371, rel=1e-9)


def test_rigid_nutation_closed_form_of_a_flat_axisymmetric_sail(geom):
    mesh = build_mesh(geom, 8)
    m, x = mesh.mass, mesh.x0
    i1 = float(np.sum(m * (x[:, 0] ** 2 + x[:, 1] ** 2)))
    ix, iz = mesh.body_inertia_kg_m2[0], mesh.body_inertia_kg_m2[2]
    # (J - I) / I with J = Iz + I1, I = Ix + I1/2 (docs/model.md section 1)
    assert rigid_nutation(mesh) == pytest.approx((iz + i1 - ix - i1 / 2) / (ix + i1 / 2), rel=1e-9)


# ---- scenarios, stage runner and CLI --------------------------------------------------

SMALL = """
[scenario.tiny]
resolution = 4
stiffness_scale = 0.01
tether_stiffness_scale = 0.01
damping_ratio = 0.02
duration_s = 12.0
sample_rate_hz = 1.0
deflection_rad = 0.01
transverse_rate_rad_s = 0.003
diagnostics_interval_s = 2.0
snapshot_interval_s = 4.0
"""


def test_shipped_scenarios_load():
    assert {"rigid_check", "deployment", "free_oscillation"} <= set(load_scenarios())


def test_scenario_file_rejects_unknown_key_and_bad_values(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[scenario.a]\nresolutoin = 4\n')
    with pytest.raises(InputError, match="resolutoin"):
        load_scenarios(p)
    p.write_text('[scenario.a]\nresolution = 5\n')
    with pytest.raises(InputError, match="even"):
        load_scenarios(p)
    p.write_text('[scenario.a]\nstart = "gathered"\n')
    with pytest.raises(InputError, match="split_quadrants"):
        load_scenarios(p)


def test_interrupted_run_resumes_to_the_same_telemetry(tmp_path):
    (tmp_path / "s.toml").write_text(SMALL)
    sc = load_scenario("tiny", tmp_path / "s.toml")
    p = prepare(CONFIG, sc)
    whole = run_to_files(p, tmp_path / "whole.parquet")
    out = tmp_path / "cut.parquet"

    def stop(t):
        if t >= 5.0:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted):
        run_to_files(p, out, on_sample=stop)
    assert sidecar_paths(out)["checkpoint"].is_file() and not out.exists()
    # no partial sidecars under their final names: the checkpoint holds what was recorded
    assert not sidecar_paths(out)["diag"].exists() and not sidecar_paths(out)["snapshots"].exists()
    run_to_files(p, out, resume=True)
    a, meta = read_telemetry(whole)
    b, _ = read_telemetry(out)
    assert meta["source"] == "mpm" and meta["sample_period_s"] == pytest.approx(1.0)
    assert len(a) == 12
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert not sidecar_paths(out)["checkpoint"].exists()
    snaps = np.load(sidecar_paths(out)["snapshots"])
    assert snaps["x"].shape == (4, p.model.n_particles, 3)  # t = 0, 4, 8, 12


def test_resume_with_other_forcing_is_refused_and_the_forcing_is_recorded(tmp_path):
    (tmp_path / "s.toml").write_text(SMALL)
    p = prepare(CONFIG, load_scenario("tiny", tmp_path / "s.toml"))
    out = tmp_path / "cut.parquet"

    def stop(t):
        if t >= 3.0:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted):
        run_to_files(p, out, on_sample=stop, forcing="plume on")
    with pytest.raises(InputError, match="plume on"):
        run_to_files(p, out, resume=True, forcing="plume off")
    assert sidecar_paths(out)["checkpoint"].is_file()  # the refused resume leaves the checkpoint
    run_to_files(p, out, resume=True, forcing="plume on")
    _, meta = read_telemetry(out)
    assert "forcing: plume on" in meta["notes"]


def test_non_finite_state_stops_with_clear_message_and_keeps_diagnostics(tmp_path):
    (tmp_path / "s.toml").write_text(SMALL)
    p = prepare(CONFIG, load_scenario("tiny", tmp_path / "s.toml"))
    p.dt_s *= 30.0  # far beyond the stability limit
    with pytest.raises(RunDiverged, match="non-finite"):
        run_to_files(p, tmp_path / "bad.parquet")
    paths = sidecar_paths(tmp_path / "bad.parquet")
    assert paths["diverged_diag"].is_file()  # the diagnostics up to the blow-up, under their own name
    assert not (tmp_path / "bad.parquet").exists() and not paths["diag"].exists() and not paths["snapshots"].exists()
    _, meta = read_product(paths["diverged_diag"], "mpm diagnostics", "")
    assert meta["status"] == "non-finite"


def test_diagnostics_go_through_the_product_writer_with_their_units(tmp_path):
    (tmp_path / "s.toml").write_text(SMALL)
    p = prepare(CONFIG, load_scenario("tiny", tmp_path / "s.toml"))
    diag = sidecar_paths(run_to_files(p, tmp_path / "run.parquet"))["diag"]
    frame, meta = read_product(diag, "mpm diagnostics", "run spinsail mpm run")
    assert list(frame.columns) == list(DIAGNOSTICS_UNITS) and len(frame) > 1
    assert column_units(diag) == DIAGNOSTICS_UNITS == meta["columns"] == meta["units"]
    assert meta["source"] == "mpm" and meta["scenario"] == "tiny" and meta["status"] == "complete"
    assert meta["dt_s"] == p.dt_s and meta["config_sha256"] == p.config_sha256 and "forcing" in meta


def test_cli_mpm_run_writes_canonical_telemetry_and_prints_the_step(tmp_path):
    (tmp_path / "s.toml").write_text(SMALL)
    out = tmp_path / "run.parquet"
    res = CliRunner().invoke(main, ["mpm", "run", str(CONFIG), "--scenario", "tiny", "--scenarios",
                                    str(tmp_path / "s.toml"), "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "step: safety factor" in res.output and "stiffest spring-mass pair" in res.output
    frame, meta = read_telemetry(out)
    assert list(frame.columns[:4]) == ["t", "wx", "wy", "wz"] and meta["source"] == "mpm"


def test_cli_mpm_run_bad_scenario_is_exit_2(tmp_path):
    res = CliRunner().invoke(main, ["mpm", "run", str(CONFIG), "--scenario", "nope", "--out",
                                    str(tmp_path / "x.parquet")])
    assert res.exit_code == 2


def test_step_bound_covers_the_stiffest_mode_of_the_mesh(geom):
    # Highest angular frequency of the linearised sail (springs axial, body held fixed) must
    # lie below the Gershgorin bound the step is taken from, and above the single-pair estimate's
    # fraction 1/2 (else the bound would waste steps).
    sc = Scenario(name="t", resolution=4, stiffness_scale=0.01)
    mesh = build_mesh(geom, 4)
    model = build_model(mesh, sc)
    n = model.n_particles
    kmat = np.zeros((3 * n, 3 * n))
    x = mesh.x0
    for a, b, k in zip(model.spring_i, model.spring_j, model.spring_k):
        e = (x[b] - x[a]) / np.linalg.norm(x[b] - x[a])
        blk = k * np.outer(e, e)
        for p, q, s in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
            kmat[3 * p:3 * p + 3, 3 * q:3 * q + 3] += s * blk
    for p, att, k in zip(model.link_p, model.link_attach_b, model.link_k):
        e = (att - x[p]) / np.linalg.norm(att - x[p])
        kmat[3 * p:3 * p + 3, 3 * p:3 * p + 3] += k * np.outer(e, e)
    minv = np.repeat(1.0 / np.sqrt(model.mass), 3)
    omega_true = math.sqrt(np.linalg.eigvalsh(minv[:, None] * kmat * minv[None, :]).max())
    pair, bound = forces.stability_omega(model)
    assert 0.5 * pair < omega_true <= bound


def test_convergence_check_flags_a_mode_that_moves_with_stiffness():
    sweep = [(0.01, (0.8826, 1.5156, 1.9660)), (1.0, (0.8848, 1.4567, 1.9793))]
    res = {r.name: r for r in mpm_checks.check_stiffness_convergence(sweep)}
    assert res["stiffness_convergence_B0"].passed and res["stiffness_convergence_B2"].passed
    assert not res["stiffness_convergence_B1"].passed
    assert res["stiffness_convergence_B1"].value == pytest.approx(1.5156 / 1.4567 - 1)
