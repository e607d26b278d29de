"""The MPM's spinning equilibrium, its linear out-of-plane modes and the prestressed FMM (sim/mpm/linear.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spinsail.pipeline.checks import mpm_checks
from spinsail.pipeline.checks.mpm_analysis import band_peak
from spinsail.pipeline.cli import main
from spinsail.sim.fmm import FmmParams, modes
from spinsail.sim.mpm import forces, linear
from spinsail.sim.mpm.mesh import build_mesh
from spinsail.sim.mpm.scenario import Scenario, build_model, load_scenario, load_scenarios

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"


def _equilibrium(geom, craft, split, resolution=4):
    sc = Scenario(name="t", resolution=resolution, split_quadrants=split, stiffness_scale=0.01,
                  tether_stiffness_scale=0.01)
    mesh = build_mesh(geom, resolution, split_quadrants=split)
    model = build_model(mesh, sc)
    om = 2 * math.pi * craft.spin_rate_hz
    return mesh, model, om, linear.relative_equilibrium(model, mesh.x0, om)


def test_tether_stiffness_is_the_configs_unless_the_scenario_scales_it(geom, tmp_path):
    mesh = build_mesh(geom, 4)
    soft_sail = build_model(mesh, Scenario(name="t", resolution=4, stiffness_scale=0.01))
    assert np.allclose(soft_sail.link_k, mesh.tether_k, rtol=1e-15)
    assert np.allclose(soft_sail.spring_k, 0.01 * mesh.spring_k, rtol=1e-15)
    both = build_model(mesh, Scenario(name="t", resolution=4, stiffness_scale=0.01, tether_stiffness_scale=0.02))
    assert np.allclose(both.link_k, 0.02 * mesh.tether_k, rtol=1e-15)
    p = tmp_path / "s.toml"
    p.write_text("[scenario.a]\ntether_stiffness_scale = 0\n")
    with pytest.raises(Exception, match="tether_stiffness_scale"):
        load_scenarios(p)


@pytest.mark.parametrize("split", [False, True])
def test_equilibrium_holds_every_particle_on_its_circle(geom, craft, split):
    # Independent of the Newton solver's tangent: the reference equations of motion, in the
    # inertial frame, must give each particle exactly the centripetal acceleration -Omega^2 r.
    mesh, model, om, x = _equilibrium(geom, craft, split)
    v = np.cross([0.0, 0.0, om], x)
    y = forces.pack(x, v, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.array([0.0, 0.0, om]))
    acc = forces.derivatives(y, model)[3 * x.shape[0]:6 * x.shape[0]].reshape(-1, 3)
    target = -om**2 * np.column_stack([x[:, 0], x[:, 1], np.zeros(len(x))])
    assert np.max(np.abs(acc - target)) < 1e-7 * np.max(np.abs(target))
    assert not np.allclose(x, mesh.x0)  # the springs did stretch


def test_quarter_panels_hang_on_their_tethers_a_continuous_sheet_on_its_hoops(geom, craft):
    shares, kappas = {}, {}
    for split in (True, False):
        mesh, model, om, x = _equilibrium(geom, craft, split)
        pull, load = linear.load_split(model, x, om)
        shares[split] = pull / load
        kappas[split] = linear.flap_stiffness_ratio(linear.prestress(model, x, om), mesh.attachment_radius_m)
    # Radial load path: the flap stiffness of the prestress is the hinged lines' I2 Omega^2.
    assert shares[True] > 0.95 and kappas[True] == pytest.approx(1.0, abs=0.01)
    # One sheet: most of the load goes round in hoop tension, and the flap is softer.
    assert shares[False] < 0.5 and kappas[False] < 0.95


def _hinged_lines(n_lines=24, n_along=6, ra=1.8, rb=7.0, tip=0.5, spin=0.26, ix=12.0, iz=16.0):
    """Prestress of radial strings hinged at ra, each carrying its own centrifugal load."""
    r = ra + (rb - ra) * np.arange(1, n_along + 1) / n_along
    m_line = np.full(n_along, 0.01)
    m_line[-1] += tip
    xs, ms, si, sj, tl = [], [], [], [], []
    for k in range(n_lines):
        th = 2 * math.pi * k / n_lines
        base = len(xs)
        for j in range(n_along):
            xs.append((r[j] * math.cos(th), r[j] * math.sin(th), 0.0))
            ms.append(m_line[j])
        outboard = np.cumsum((m_line * spin**2 * r)[::-1])[::-1]  # tension of the segment inboard of node j
        for j in range(1, n_along):
            si.append(base + j - 1)
            sj.append(base + j)
            tl.append(outboard[j] / (r[j] - r[j - 1]))
    # The hinge: the segment from ra to each line's first node, carrying the whole line's load.
    link_p = np.arange(n_lines) * n_along
    link_kz = np.full(n_lines, np.sum(m_line * spin**2 * r) / (r[0] - ra))
    ps = linear.Prestress(np.array(xs), np.array(ms), np.array(si), np.array(sj), np.array(tl), link_p, link_kz,
                          np.array([ix, ix, iz]), spin)
    return ps, ra


def test_prestressed_fmm_of_hinged_lines_is_the_exact_fmm():
    ps, ra = _hinged_lines()
    x, m = ps.x, ps.mass
    r = np.hypot(x[:, 0], x[:, 1])
    i1, i2, i3 = np.sum(m * r * r), np.sum(m * r * (r - ra)), np.sum(m * (r - ra) ** 2)
    ib = ps.body_inertia_kg_m2
    fmm = modes(FmmParams.from_inertia(ib[0], ib[2], i1, i2, ra_m=ra, i3=i3)).as_tuple()
    assert linear.flap_stiffness_ratio(ps, ra) == pytest.approx(1.0, rel=1e-12)
    assert linear.prestressed_fmm(ps, ra, shapes=1) == pytest.approx(fmm, rel=1e-9)


def test_flap_stiffness_cubic_is_the_one_shape_model_with_scaled_tension():
    ps, ra = _hinged_lines()
    x, m = ps.x, ps.mass
    r = np.hypot(x[:, 0], x[:, 1])
    i1, i2, i3 = np.sum(m * r * r), np.sum(m * r * (r - ra)), np.sum(m * (r - ra) ** 2)
    ib = ps.body_inertia_kg_m2
    for kappa in (1.0, 0.93, 0.88):
        soft = linear.Prestress(ps.x, ps.mass, ps.spring_i, ps.spring_j, kappa * ps.spring_t_over_l, ps.link_p,
                                kappa * ps.link_kz, ps.body_inertia_kg_m2, ps.spin_rad_s)
        cubic = linear.fmm_cubic_with_flap_stiffness(i2 / i1, ib[2] / ib[0], i1 / ib[0], i3 / i2, kappa)
        assert linear.prestressed_fmm(soft, ra, shapes=1) == pytest.approx(cubic, rel=1e-9)
    b_stiff = linear.fmm_cubic_with_flap_stiffness(i2 / i1, ib[2] / ib[0], i1 / ib[0], i3 / i2, 1.0)
    b_soft = linear.fmm_cubic_with_flap_stiffness(i2 / i1, ib[2] / ib[0], i1 / ib[0], i3 / i2, 0.9)
    assert all(s < h for s, h in zip(b_soft, b_stiff))  # a softer flap lowers all three modes


def test_linear_modes_predict_a_continuous_sheet_run(geom, craft):
    # A coarse one-sheet free oscillation, small motion: its wx lines at B0 and B1 are the
    # linear model's (every particle's height free) to well under 1 %.
    sc = Scenario(name="t", resolution=4, split_quadrants=False, stiffness_scale=0.01, tether_stiffness_scale=0.01,
                  damping_ratio=0.02, duration_s=300.0, deflection_rad=0.001, transverse_rate_rad_s=0.0003)
    pred = mpm_checks.linear_prediction(geom, sc, craft.spin_rate_hz, full=True)
    assert pred.mpm_linear[0] < 0.95 * pred.fmm[0]  # far from the FMM: the test can tell them apart
    _, _, t, w, _ = mpm_checks._simulate(geom, sc, craft.spin_rate_hz)
    keep = t >= 50.0
    spin = float(np.mean(w[keep, 2])) / (2 * math.pi)
    for b in pred.mpm_linear[:2]:
        f, _ = band_peak(t[keep], w[keep, 0], 0.85 * b * spin, 1.15 * b * spin)
        assert f / spin == pytest.approx(b, rel=4e-3)
    assert pred.reduced[:2] == pytest.approx(pred.mpm_linear[:2], rel=5e-3)


def test_continuous_check_fails_beyond_the_bar():
    pred = mpm_checks.LinearPrediction(fmm=(0.884, 1.50, 2.0), kappa=0.88, tether_share=0.3,
                                       reduced=(0.766, 1.112, 1.469), mpm_linear=None)
    ok = mpm_checks.check_continuous_membrane(pred, (0.7648, 1.1110), "t")
    assert all(r.passed for r in ok)
    bad = mpm_checks.check_continuous_membrane(pred, (0.7875, 1.1110), "t")
    assert not bad[0].passed and bad[1].passed
    assert bad[0].value == pytest.approx(0.7875 / 0.766 - 1)


def test_shipped_continuous_scenario_is_one_sheet():
    sc = load_scenario("free_oscillation_continuous")
    assert not sc.split_quadrants and sc.deflection_rad > 0 and sc.transverse_rate_rad_s > 0


def test_cli_mpm_modes_reports_the_softer_flap_of_one_membrane():
    runs = {}
    for flag in ("--one-membrane", "--split-quadrants"):
        res = CliRunner().invoke(main, ["mpm", "modes", str(CONFIG), "--resolution", "4", flag, "--full", "--json"])
        assert res.exit_code == 0, res.output
        runs[flag] = json.loads(res.output)
    one, panels = runs["--one-membrane"], runs["--split-quadrants"]
    assert one["kappa"] < 0.95 < panels["kappa"]
    assert one["mpm_linear"][0] < 0.95 * one["fmm"][0]
    assert one["prestressed_fmm"][0] == pytest.approx(one["mpm_linear"][0], rel=5e-3)
    bad = CliRunner().invoke(main, ["mpm", "modes", str(CONFIG), "--shapes", "0"])
    assert bad.exit_code == 2 and "--shapes" in bad.output
