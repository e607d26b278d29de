"""The First Mode Model: limits, the paper's Table 2, eqs. (8)-(10) against the cubic,
inversion, and the `spinsail fmm` commands."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from spinsail.core.errors import InputError
from spinsail.pipeline.cli import fmm_cmd, main
from spinsail.sim import fmm
from spinsail.sim.config import load_config
from spinsail.sim.mass import mass_properties

IKAROS = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"
# A few configurations spread over the physical range, IKAROS-like one included.
CASES = [(0.78, 1.39, 15.15), (0.3, 1.0, 3.0), (0.95, 1.8, 0.5), (0.05, 0.6, 40.0), (0.6, 1.2, 2.0)]


@pytest.fixture(scope="module")
def table2_fit() -> fmm.Table2Fit:
    return fmm.fit_table2()


# ---- limits and structure --------------------------------------------------------


@pytest.mark.parametrize("ix, iz, i1", [(20.9, 29.1, 316.8), (100.0, 150.0, 30.0), (5.0, 9.0, 1.0)])
def test_rigid_limit_nutation_rate(ix, iz, i1):
    """I2 -> 0: B0 -> (J - I)/I, the rigid craft's body-frame nutation; B1, B2 -> infinity."""
    big_i, big_j = ix + i1 / 2, iz + i1
    for i2 in (1e-6 * i1, 1e-9 * i1):
        m = fmm.modes(fmm.FmmParams.from_inertia(ix, iz, i1, i2, ra_m=1.0))
        assert m["B0"] == pytest.approx((big_j - big_i) / big_i, rel=10 * i2 / i1)
        # the sail roots go to infinity as +-sqrt((I/Ix) (I1/I2)): the flap's centrifugal
        # stiffness over its inertia, raised by the body's reaction (cubic's leading terms)
        assert m["B1"] == pytest.approx(math.sqrt(big_i / ix * i1 / i2), rel=1e-2)
        assert m["B2"] == pytest.approx(math.sqrt(big_i / ix * i1 / i2), rel=1e-2)


@pytest.mark.parametrize("q, nsc, a", CASES)
def test_state_matrix_eigenvalues_are_the_cubic_roots(q, nsc, a):
    """Eqs. (8)-(10): A's eigenvalues are +-i nu Omega for the cubic's roots nu, to 1e-9."""
    for flap in (None, q + 0.5 * (1 - q)):  # the paper's form and an exact hinged-line one
        p = fmm.FmmParams(q, nsc, a, flap)
        roots = np.real(fmm.cubic_roots(p))
        for omega in (1.0, 2 * math.pi * 0.0417):
            ev = np.linalg.eigvals(fmm.state_matrix(p, omega))
            assert np.max(np.abs(ev.real)) < 1e-9 * omega
            want = np.sort(np.concatenate([roots, -roots])) * omega
            assert np.max(np.abs(np.sort(ev.imag) - want)) < 1e-9 * omega


@pytest.mark.parametrize("q, nsc, a", CASES)
def test_state_matrix_solves_equations_1_to_4(q, nsc, a):
    """The closed-form A equals M^-1 K assembled term by term from eqs. (1)-(4)."""
    for flap in (None, 0.5 * (1 + q)):
        p = fmm.FmmParams(q, nsc, a, flap)
        np.testing.assert_allclose(fmm.state_matrix(p, 0.26), fmm.state_matrix_from_equations(p, 0.26),
                                   rtol=1e-12, atol=1e-14)
    # Paper's form: the entries reduce to Nsc and (I1 - I2)/Ix, as in eq. (10)-(11).
    A = fmm.state_matrix(fmm.FmmParams(q, nsc, a))
    assert A[0, 1] == pytest.approx(1 - nsc) and A[0, 2] == pytest.approx(a * (1 - q) / 2)
    assert A[4, 1] == pytest.approx(-(2 - nsc) / q)
    assert A[4, 2] == pytest.approx(-(1 + a * (1 - q) / 2) / q)


@settings(max_examples=200, deadline=None)
@given(q=st.floats(0.001, 1.0), nsc=st.floats(0.01, 2.0), log_a=st.floats(-3, 3), t=st.floats(0.0, 1.0))
def test_undamped_fmm_roots_are_real_for_physical_inertias(q, nsc, log_a, t):
    """A conservative gyroscopic system with these inertias never flutters: all roots real."""
    for flap in (None, q + t * (1 - q)):
        p = fmm.FmmParams(q, nsc, 10.0**log_a, flap)
        assert fmm.real_roots(fmm.cubic_coefficients(p)) is not None


def test_complex_roots_detected():
    assert fmm.real_roots(np.array([1.0, 0.0, 0.0, -1.0])) is None  # nu^3 = 1
    np.testing.assert_allclose(fmm.real_roots(np.array([1.0, -6.0, 11.0, -6.0])), [1, 2, 3])


def test_minor_axis_spin_reported_unstable_without_numbers():
    p = fmm.FmmParams(0.5, 0.2, 0.1)  # J - I = Ix (Nsc - 1 + a/2) < 0
    m = fmm.modes(p)
    assert not m.stable and m.modes == () and all(m.get(n) is None for n in fmm.MODE_NAMES)
    assert "minor axis" in m.reason
    assert fmm.mode_frequencies_hz(m, 0.0417) is None
    with pytest.raises(ValueError):
        m.as_tuple()


def test_modes_in_hz_are_normalised_modes_times_spin_rate():
    m = fmm.modes(fmm.FmmParams(*CASES[0]))
    for spin in (0.0417, 0.0247):
        assert fmm.mode_frequencies_hz(m, spin) == pytest.approx([b * spin for b in m.as_tuple()], rel=1e-15)


@pytest.mark.parametrize("args, name", [
    ((-1.0, 29.0, 316.0, 247.0), "Ix"),
    ((20.0, 0.0, 316.0, 247.0), "Iz"),
    ((20.0, 29.0, -316.0, 247.0), "I1"),
    ((20.0, 29.0, 316.0, -1.0), "I2"),
    ((20.0, 29.0, 316.0, 400.0), "I2"),
])
def test_bad_inertias_rejected(args, name):
    with pytest.raises(InputError, match=f"FMM {name}:"):
        fmm.FmmParams.from_inertia(*args, ra_m=1.8)


def test_i2_equal_i1_only_for_a_sail_attached_at_the_axis():
    with pytest.raises(InputError, match="ra > 0"):
        fmm.FmmParams.from_inertia(20.0, 29.0, 316.0, 316.0, ra_m=1.8)
    assert fmm.FmmParams.from_inertia(20.0, 29.0, 316.0, 316.0, ra_m=0.0).i2_over_i1 == 1.0


@pytest.mark.parametrize("q, nsc, a, flap, name", [
    (1.2, 1.0, 1.0, None, "I2/I1"), (0.0, 1.0, 1.0, None, "I2/I1"), (0.5, 2.5, 1.0, None, "Nsc"),
    (0.5, 1.0, 0.0, None, "I1/Ix"), (0.5, 1.0, 1.0, 0.4, "I3/I2"), (0.5, 1.0, 1.0, 1.1, "I3/I2"),
])
def test_unphysical_ratios_rejected(q, nsc, a, flap, name):
    with pytest.raises(InputError, match=f"FMM {re.escape(name)}"):
        fmm.FmmParams(q, nsc, a, flap)


# ---- the paper's Table 2 ------------------------------------------------------------


def test_table2_reproduced_to_printed_digits(table2_fit):
    """One (Nsc, I1/Ix) pair reproduces all twelve printed values to their printed digits."""
    fit = table2_fit
    for (q_text, row), got in zip(fmm.TABLE2_PRINTED, fit.reproduced):
        m = fmm.modes(fmm.FmmParams(float(q_text), fit.nsc, fit.i1_over_ix))
        assert m.as_tuple() == pytest.approx(got, rel=1e-12)
        for printed, value in zip(row, got):
            decimals = len(printed.split(".")[1])
            assert f"{value:.{decimals}f}" == printed, (q_text, printed, value)
    assert fit.all_within_printed_digits
    assert fit.worst_rel_err < 5e-3  # three significant figures: < 0.5 % everywhere
    assert 0 < fit.nsc <= 2 and fit.i1_over_ix > 0


def test_table2_ikaros_row_matches_the_spacecraft_config(table2_fit):
    """The config's mass model lands on the Table 2 IKAROS row (I2/I1 = 0.78)."""
    mp = mass_properties(load_config(IKAROS))
    ikaros_row = [float(v) for q, row in fmm.TABLE2_PRINTED if q == "0.78" for v in row]
    b = fmm.modes(fmm.params_from_mass(mp)).as_tuple()
    assert b == pytest.approx(ikaros_row, rel=5e-3)


def test_exact_hinged_line_lowers_ikaros_sail_modes():
    """I3 >= I2^2/I1: more flap inertia, lower sail modes; identical when I3 = I2^2/I1."""
    mp = mass_properties(load_config(IKAROS))
    paper = fmm.modes(fmm.params_from_mass(mp))
    exact = fmm.modes(fmm.params_from_mass(mp, exact=True))
    assert exact["B1"] < paper["B1"] and exact["B2"] < paper["B2"]
    p = fmm.params_from_mass(mp)
    same = fmm.modes(fmm.FmmParams(p.i2_over_i1, p.nsc, p.i1_over_ix, p.i2_over_i1))
    assert same.as_tuple() == pytest.approx(paper.as_tuple(), rel=1e-13)


# ---- inversion ------------------------------------------------------------------------


@pytest.mark.parametrize("q, nsc, a", CASES)
def test_invert_of_modes_recovers_all_three_parameters(q, nsc, a):
    m = fmm.modes(fmm.FmmParams(q, nsc, a))
    peaks = {k: (v, 1e-6 * v) for k, v in zip(fmm.MODE_NAMES, m.as_tuple())}
    inv = fmm.invert(peaks)
    got = (inv.params.i2_over_i1, inv.params.nsc, inv.params.i1_over_ix)
    assert got == pytest.approx((q, nsc, a), rel=1e-6)
    assert inv.dof == 0 and set(inv.sigma) == {"i2_over_i1", "nsc", "i1_over_ix"}


@pytest.mark.parametrize("subset", [("B0",), ("B1",), ("B2",), ("B1", "B2"), ("B0", "B1", "B2")])
def test_invert_any_subset_recovers_i2_over_i1_with_body_ratios_fixed(subset):
    q, nsc, a = 0.78, 1.39, 15.15
    m = dict(zip(fmm.MODE_NAMES, fmm.modes(fmm.FmmParams(q, nsc, a)).as_tuple()))
    inv = fmm.invert({k: (m[k], 1e-4) for k in subset}, nsc=nsc, i1_over_ix=a)
    assert inv.params.i2_over_i1 == pytest.approx(q, rel=1e-8)
    assert inv.fitted == ("i2_over_i1",) and inv.dof == len(subset) - 1


def test_invert_uncertainty_is_sigma_over_mode_slope():
    """One peak: sigma(I2/I1) = sigma(B1) / |dB1/d(I2/I1)| (linear error propagation)."""
    q, nsc, a, h = 0.5, 1.39, 15.15, 1e-6

    def b1(x):
        return fmm.modes(fmm.FmmParams(x, nsc, a))["B1"]

    slope = (b1(q + h) - b1(q - h)) / (2 * h)
    for sigma in (0.01, 0.02):
        inv = fmm.invert({"B1": (b1(q), sigma)}, nsc=nsc, i1_over_ix=a)
        assert inv.sigma["i2_over_i1"] == pytest.approx(sigma / abs(slope), rel=1e-4)


@pytest.mark.parametrize("peaks", [
    {"B0": (0.5, 0.001), "B1": (3.0, 0.001), "B2": (3.1, 0.001)},
    {"B1": (2.0, 0.01), "B2": (1.5, 0.01)},  # B1 < B2 by definition
    {"B0": (1.5, 0.01)},  # nutation above the spin rate: not with these body ratios
])
def test_invert_refuses_peaks_no_fmm_can_produce(peaks):
    with pytest.raises(fmm.NoFmmFit, match="cannot come from any FMM"):
        fmm.invert(peaks, nsc=1.39, i1_over_ix=15.15)


def test_invert_rejects_too_few_peaks_and_bad_input():
    with pytest.raises(InputError, match="cannot determine 3 parameters"):
        fmm.invert({"B0": (0.88, 0.01), "B2": (1.99, 0.01)})
    with pytest.raises(InputError, match="B3"):
        fmm.invert({"B3": (1.0, 0.1)}, nsc=1.39, i1_over_ix=15.15)
    with pytest.raises(InputError, match="sigma"):
        fmm.invert({"B0": (0.88, 0.0)}, nsc=1.39, i1_over_ix=15.15)


# ---- the CLI --------------------------------------------------------------------------


def _run(args):
    return CliRunner().invoke(main, args)


def test_cli_modes_json_from_ratios_and_from_config():
    r = _run(["fmm", "modes", "--i2-i1", "0.78", "--nsc", "1.39", "--i1-ix", "15.15", "--spin-hz", "0.0417",
              "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert {"B0", "B1", "B2", "f_hz", "params"} <= set(out)
    m = fmm.modes(fmm.FmmParams(0.78, 1.39, 15.15))
    assert (out["B0"], out["B1"], out["B2"]) == pytest.approx(m.as_tuple())
    assert out["f_hz"] == pytest.approx([b * 0.0417 for b in m.as_tuple()])
    r = _run(["fmm", "modes", "--config", str(IKAROS), "--exact", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert out["params"]["spin_rate_hz"] == 0.0417 and out["params"]["variant"] == "exact-hinged-line"
    assert out["exact_minus_paper"]["B2"] < 0


def test_cli_modes_unstable_and_bad_input():
    r = _run(["fmm", "modes", "--i2-i1", "0.5", "--nsc", "0.2", "--i1-ix", "0.1", "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["stable"] is False and json.loads(r.output)["B0"] is None
    r = _run(["fmm", "modes", "--i2-i1", "1.2", "--nsc", "1.0", "--i1-ix", "1.0"])
    assert r.exit_code == 2 and "--i2-i1" in r.output
    r = _run(["fmm", "modes", "--i2-i1", "0.5"])
    assert r.exit_code == 2
    r = _run(["fmm", "modes", "--i2-i1", "x", "--nsc", "1", "--i1-ix", "1"])
    assert r.exit_code == 2


def test_cli_modes_bad_thruster_in_config_exits_2(tmp_path):
    text = IKAROS.read_text(encoding="utf-8").replace("thrust_n = 0.4             # assumed: order",
                                                      "thrust_n = -0.4            # assumed: order", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text, encoding="utf-8")
    r = _run(["fmm", "modes", "--config", str(bad)])
    assert r.exit_code == 2 and "thrusters[0].thrust_n" in r.output


def test_cli_table2_writes_tables_and_passes(tmp_path):
    r = _run(["fmm", "table2", "--out-dir", str(tmp_path)])
    assert r.exit_code == 0, r.output
    with (tmp_path / "table2_fmm.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 12 and all(row["within_printed_digits"] == "True" for row in rows)
    assert "Nsc = Iz/Ix" in (tmp_path / "table2_fmm.md").read_text()


def test_cli_table2_exits_1_when_an_entry_misses(tmp_path, monkeypatch):
    wrong = tuple((q, ("0.884", "1.60", "1.99")) if q == "0.78" else (q, row) for q, row in fmm.TABLE2_PRINTED)
    real = fmm.fit_table2
    monkeypatch.setattr(fmm_cmd.fmm_model, "fit_table2", lambda: real(wrong))
    r = _run(["fmm", "table2", "--out-dir", str(tmp_path)])
    assert r.exit_code == 1 and "B1 at I2/I1 = 0.78" in r.output
    assert (tmp_path / "table2_fmm.csv").exists()  # the evidence is still written


def test_cli_sweep_writes_csv_and_png(tmp_path):
    csv_path, png = tmp_path / "s.csv", tmp_path / "f" / "d.png"
    r = _run(["fmm", "sweep", "--points", "9", "--spin-hz", "0.0417", "--csv", str(csv_path), "--png", str(png)])
    assert r.exit_code == 0, r.output
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    q = [float(row["i2_over_i1"]) for row in rows]
    assert len(rows) == 9 and 0 < min(q) and max(q) < 1
    # B1 and B2 fall towards 1 as I2/I1 -> 1 (the sail's flap stiffness is centrifugal)
    b1 = [float(row["b1_over_fspin"]) for row in rows]
    assert all(x > y for x, y in zip(b1, b1[1:]))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_invert_json_refusal_and_bad_input():
    m = fmm.modes(fmm.FmmParams(0.78, 1.39, 15.15)).as_tuple()
    args = ["fmm", "invert", "--nsc", "1.39", "--i1-ix", "15.15", "--json",
            "--b1", repr(m[1]), "--b1-sigma", "0.01", "--b2", repr(m[2]), "--b2-sigma", "0.01"]
    r = _run(args)
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert out["i2_over_i1"] == pytest.approx(0.78, rel=1e-8) and out["sigma"]["i2_over_i1"] > 0
    r = _run(["fmm", "invert", "--b0", "0.5", "--b0-sigma", "0.001", "--b1", "3", "--b1-sigma", "0.001",
              "--b2", "3.1", "--b2-sigma", "0.001"])
    assert r.exit_code == 1 and "cannot come from any FMM" in r.output
    assert _run(["fmm", "invert"]).exit_code == 2
    assert _run(["fmm", "invert", "--b0", "0.9"]).exit_code == 2
    assert _run(["fmm", "invert", "--b0", "0.9", "--b0-sigma", "0.01", "--fit-body"]).exit_code == 2


def test_cli_invert_fit_body_with_one_ratio_fixed_recovers_the_other():
    q, nsc, a = 0.6, 1.2, 8.0
    m = fmm.modes(fmm.FmmParams(q, nsc, a)).as_tuple()
    r = _run(["fmm", "invert", "--fit-body", "--nsc", repr(nsc), "--json",
              "--b1", repr(m[1]), "--b1-sigma", "1e-6", "--b2", repr(m[2]), "--b2-sigma", "1e-6"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert out["fitted"] == ["i2_over_i1", "i1_over_ix"] and out["nsc"] == nsc
    assert (out["i2_over_i1"], out["i1_over_ix"]) == pytest.approx((q, a), rel=1e-6)
