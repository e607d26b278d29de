"""Thrusters and plume in the MPM: momentum bookkeeping, pulse timing, frames, bad configs."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spinsail.pipeline.cli import main
from spinsail.sim.mpm.forces import angular_momentum, rotation_matrix, unpack
from spinsail.sim.mpm.integrate import hold_interval, integrate_sampled
from spinsail.sim.mpm.scenario import Scenario, thrust_factors
from spinsail.sim.mpm.stage import prepare
from spinsail.sim.mpm.thrusters import Firing, firing_loads, load_firing, make_external, on_fraction, thruster_weights
from spinsail.sim.plume import PlumeParams, PulseTrain, cylinder_panels, firing_thrusters

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


@pytest.fixture(scope="module")
def small():
    """A coarse flat sail at the reorientation spin; 2 s sampled at 16 Hz (forces held 1/128 s)."""
    sc = Scenario(name="t", resolution=4, split_quadrants=True, stiffness_scale=0.01,
                  tether_stiffness_scale=0.01, damping_ratio=0.02,
                  safety_factor=0.8, duration_s=2.0, sample_rate_hz=16.0, spin_rate_hz=0.0247)
    return prepare(CONFIG, sc)


def _momentum(y, p):
    n = p.model.n_particles
    _, v, _, vb, _, _ = unpack(y, n)
    return (p.model.mass[:, None] * v).sum(axis=0) + p.model.body_mass_kg * vb


def _torque_about_origin(y, p, loads):
    """Torque about the inertial origin [N m] of the held loads with the craft in state y."""
    x, _, r, _, q, _ = unpack(y, p.model.n_particles)
    sail_f, body_f, torque_b = loads.as_external()
    return np.cross(x, sail_f).sum(axis=0) + np.cross(r, body_f) + rotation_matrix(q) @ torque_b


def _fire(p, firing, *, plume=True):
    """Integrate p under firing; return (y0, y_end, [(t, y_start, y_end, loads)] of the firing holds, hold)."""
    hold = hold_interval(p.dt_s, p.steps_per_sample)
    fired = {}
    ext = make_external(p.craft, p.mesh.triangles, p.model.n_particles, firing, hold, plume=plume,
                        record=lambda t, y, loads: fired.__setitem__(round(t / hold), (y.copy(), loads)))
    starts = {}

    def external(t, y):
        starts[round(t / hold)] = y.copy()
        return ext(t, y)

    *_, (_, y_end, _, _) = integrate_sampled(p.model, p.y0, p.dt_s, p.steps_per_sample, p.n_samples,
                                          external=external)
    starts[max(starts) + 1] = y_end
    holds = [(k * hold, y, starts[k + 1], loads) for k, (y, loads) in sorted(fired.items())]
    return p.y0, y_end, holds, hold


def test_thrust_factors_scale_each_thrusters_loads_and_are_drawn_per_member(small):
    """A member's thrust asymmetry: one seeded factor per thruster id, whatever the schedule's order;
    every load of a thruster (reaction and plume) scales with its factor."""
    member = Scenario(name="t", perturbation_seed=7, perturbation_asymmetry_rel=0.03)
    f = thrust_factors(member, (4, 3))
    assert list(f) == [3, 4] and f == thrust_factors(member, (3, 4)) and f[3] != f[4]
    assert thrust_factors(Scenario(name="t"), (3, 4)) == {3: 1.0, 4: 1.0}
    hold = hold_interval(small.dt_s, small.steps_per_sample)
    one = Firing((PulseTrain((3,), start_s=0.0, duration_s=10.0, period_s=0.0, count=1),), plume=True)

    def loads(factors):
        ext = make_external(small.craft, small.mesh.triangles, small.model.n_particles, one, hold,
                            thrust_factors=factors)
        return ext(1.0, small.y0)

    plain, scaled = loads(None), loads({3: 1.25, 4: 0.5})
    for a, b in zip(plain, scaled, strict=True):
        assert np.abs(a).max() > 0
        np.testing.assert_allclose(b, 1.25 * a, rtol=1e-12, atol=1e-18)


# An off-grid pulse (its edges inside hold intervals) of the reorientation pair.
OFF_GRID = Firing((PulseTrain((3, 4), start_s=0.3, duration_s=1.1, period_s=0.0, count=1),), plume=True)


def test_firing_changes_linear_momentum_by_impulse_of_reaction_and_plume(small):
    y0, y1, holds, hold = _fire(small, OFF_GRID)
    impulse = sum(hold * (ld.sail_f.sum(axis=0) + ld.reaction_f + ld.body_plume_f) for _, _, _, ld in holds)
    plume_impulse = sum(hold * ld.sail_f.sum(axis=0) for _, _, _, ld in holds)
    assert np.linalg.norm(plume_impulse) > 1e-3 * np.linalg.norm(impulse)  # the plume really pushes the sail
    np.testing.assert_allclose(_momentum(y1, small) - _momentum(y0, small), impulse, rtol=0, atol=1e-12)


def test_firing_changes_angular_momentum_by_angular_impulse_about_a_fixed_point(small):
    y0, y1, holds, hold = _fire(small, OFF_GRID)
    # Forces are held over each interval while the craft moves under them: trapezoid in time
    # (its error falls as hold^2: 3.5e-4 at 1/8 s, 2e-5 at 1/32 s, 1.2e-6 at 1/128 s).
    ang = sum(0.5 * hold * (_torque_about_origin(ya, small, ld) + _torque_about_origin(yb, small, ld))
              for _, ya, yb, ld in holds)
    dh = angular_momentum(y1, small.model) - angular_momentum(y0, small.model)
    assert np.linalg.norm(ang) > 0.1
    assert np.linalg.norm(dh - ang) < 1e-5 * np.linalg.norm(ang)


def test_plume_off_changes_momentum_by_the_reaction_alone(small):
    y0, y1, holds, hold = _fire(small, OFF_GRID, plume=False)
    assert all(not ld.sail_f.any() and not ld.body_plume_f.any() for _, _, _, ld in holds)
    impulse = sum(hold * ld.reaction_f for _, _, _, ld in holds)
    np.testing.assert_allclose(_momentum(y1, small) - _momentum(y0, small), impulse, rtol=0, atol=1e-12)


def test_pulse_impulse_is_thrust_times_width_with_off_grid_edges(small, craft):
    _, _, holds, hold = _fire(small, OFF_GRID, plume=False)
    # Thrusters 3 and 4: their tangential parts cancel, the axial parts add along +Z (body frame).
    f_pair = np.linalg.norm(sum(-craft.thruster(i).thrust_n * np.array(craft.thruster(i).direction)
                                for i in (3, 4)))
    total = sum(hold * np.linalg.norm(ld.reaction_f) for _, _, _, ld in holds)
    assert total == pytest.approx(f_pair * 1.1, rel=1e-12)


def test_on_fraction_agrees_with_firing_thrusters_on_a_fine_grid():
    train = PulseTrain((3, 4), start_s=1.3, duration_s=0.7, period_s=2.1, count=3)
    t = np.arange(0.0, 9.0, 0.25)
    for a in t:
        fine = a + (np.arange(2000) + 0.5) * (0.25 / 2000)
        expected = np.mean([bool(firing_thrusters(s, [train])) for s in fine])
        assert on_fraction(a, a + 0.25, train) == pytest.approx(expected, abs=1e-3)
    # Over a whole train the on-time is count x width.
    assert on_fraction(0.0, 9.0, train) * 9.0 == pytest.approx(3 * 0.7, rel=1e-12)
    assert thruster_weights(1.3, 1.4, [train]) == {3: pytest.approx(1.0), 4: pytest.approx(1.0)}


def test_loads_turn_and_move_with_the_body(small, craft):
    """Rotating and translating the whole craft rotates every load with it (body-frame nozzles, current sail)."""
    p = small
    n = p.model.n_particles
    params = PlumeParams.from_mapping(craft.plume, source="test")
    ids = (3, 4)
    pos = np.array([craft.thruster(i).position_m for i in ids])
    dirs = np.array([craft.thruster(i).direction for i in ids])
    thr = np.array([craft.thruster(i).thrust_n for i in ids])
    panels = cylinder_panels(craft.body.radius_m, craft.body.height_m)
    args = (n, p.mesh.triangles, pos, dirs, thr, params, panels, craft.body.radius_m, craft.body.height_m)
    base = firing_loads(p.y0, *args)
    a = 0.7
    q = np.array([math.cos(a / 2), 0.3 * math.sin(a / 2), 0.0, math.sin(a / 2) * math.sqrt(1 - 0.09)])
    c = rotation_matrix(q)
    shift = np.array([3.0, -2.0, 1.0])
    y = p.y0.copy()
    x, _, r, _, qq, _ = unpack(y, n)
    x[:] = (x - r) @ c.T + r + shift
    r += shift
    qq[:] = q
    moved = firing_loads(y, *args)
    np.testing.assert_allclose(moved.sail_f, base.sail_f @ c.T, atol=1e-15)
    np.testing.assert_allclose(moved.reaction_f, c @ base.reaction_f, atol=1e-15)
    np.testing.assert_allclose(moved.reaction_torque_b, base.reaction_torque_b, atol=1e-15)
    assert np.abs(base.sail_f).max() > 0


def test_reorientation_scenario_pulses_are_phase_locked_to_the_spin():
    from spinsail.sim.mpm.scenario import DEFAULT_SCENARIOS, load_scenario
    sc = load_scenario("reorientation")
    firing = load_firing("reorientation", DEFAULT_SCENARIOS)
    assert firing.thruster_ids == (3, 4)
    for train in firing.pulses:
        # Within 0.1 % of a spin period: after the last pulse the phase slip is a few degrees at most.
        assert train.period_s * sc.spin_rate_hz == pytest.approx(1.0, rel=1e-3)
        assert firing.end_s < sc.duration_s / 4


# ---- the firing summary and bad configs through the CLI ------------------------------


def test_firing_cli_reaction_torque_of_pair_3_4_is_axial_thrust_times_rim_radius(craft):
    res = CliRunner().invoke(main, ["mpm", "firing", str(CONFIG), "--thrusters", "3,4", "--resolution", "4",
                                    "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    rows = {r["source"]: r for r in out["rows"]}
    t3, t4 = craft.thruster(3), craft.thruster(4)
    # Same nozzle: the tangential parts cancel; the pair pushes +Z at x = -0.8 m, arm about the centre of mass.
    assert t3.position_m == t4.position_m
    axial = -(t3.thrust_n * t3.direction[2] + t4.thrust_n * t4.direction[2])  # [N]
    arm = out["centre_of_mass_m"][0] - t3.position_m[0]
    assert rows["reaction"]["torque_y_n_m"] == pytest.approx(axial * arm, rel=1e-9)
    assert rows["plume_on_sail"]["torque_y_n_m"] != 0.0
    total = sum(rows[k]["torque_y_n_m"] for k in ("reaction", "plume_on_body", "plume_on_sail"))
    assert rows["total"]["torque_y_n_m"] == pytest.approx(total, rel=1e-12)
    assert out["units"] == {"force": "N", "torque": "N m"}


def _bad_config(tmp_path, pattern: str, repl: str) -> Path:
    text = CONFIG.read_text()
    new, count = re.subn(pattern, repl, text, count=1, flags=re.M)
    assert count == 1
    path = tmp_path / "bad.toml"
    path.write_text(new)
    return path


@pytest.mark.parametrize("pattern, repl, needle", [
    (r"^position_m = \[-0\.8, 0\.0, 0\.46197\]", "position_m = [-0.3, 0.0, 0.1]", "inside the main body"),
    (r"^thrust_n = 0\.4 ", "thrust_n = -0.4 ", "thrust_n"),
    (r"^sigma_normal = 0\.9", "sigma_normal = 1.2", "sigma_normal"),
    (r"^sigma_tangential = 0\.9", "sigma_tangential = -0.1", "sigma_tangential"),
])
def test_bad_thruster_or_plume_config_is_rejected_with_exit_2(tmp_path, pattern, repl, needle):
    path = _bad_config(tmp_path, pattern, repl)
    res = CliRunner().invoke(main, ["mpm", "firing", str(path), "--thrusters", "3,4", "--resolution", "4"])
    assert res.exit_code == 2, res.output
    assert needle in res.output


def test_firing_of_an_unknown_thruster_is_rejected_with_exit_2():
    res = CliRunner().invoke(main, ["mpm", "firing", str(CONFIG), "--thrusters", "3,7", "--resolution", "4"])
    assert res.exit_code == 2


def test_mode_match_takes_the_highest_peak_near_each_mode_and_its_ratio_to_the_reference():
    from spinsail.pipeline.checks.mpm_analysis import compare_modes
    run = [{"f_norm": 1.52, "amplitude": 2.0}, {"f_norm": 1.49, "amplitude": 0.5}, {"f_norm": 2.5, "amplitude": 9.0}]
    ref = [{"f_norm": 1.51, "amplitude": 1.0}]
    rows = compare_modes({"B1": 1.5, "B2": 2.0}, run, ref, tol_rel=0.03)
    b1, b2 = rows
    assert b1["f_norm"] == 1.52 and b1["passed"] and b1["amplitude_ratio"] == pytest.approx(2.0)
    assert b1["rel_error"] == pytest.approx(1.52 / 1.5 - 1)
    assert b2["f_norm"] is None and not b2["passed"] and b2["amplitude_ratio"] is None


def test_match_fmm_cli_exits_1_when_a_mode_has_no_peak(tmp_path):
    path = tmp_path / "peaks.json"
    peak = {"rank": 1, "f_hz": 0.88 * 0.0417, "f_norm": 0.88, "amplitude": 1e-3, "prominence": 1e-3,
            "f_unc_hz": 1e-5}
    path.write_text(json.dumps({"product": "peaks", "spin_rate_hz": 0.0417, "peaks": [peak]}))
    res = CliRunner().invoke(main, ["mpm", "match-fmm", str(path), "--modes", "B0,B1"])
    assert res.exit_code == 1
    assert "B1" in res.output
