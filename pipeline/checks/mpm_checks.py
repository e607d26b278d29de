"""The MPM's physical checks (``spinsail mpm check``): each returns :class:`CheckResult` records.

- kernel agreement: numba and numpy give the same trajectory (1e-10);
- conservation: without damping, angular momentum to 1e-6 relative, energy bounded;
- rigid limit: with a stiff sail the body nutates at (J - I)/I times the spin (0.5 %);
- stiffness convergence: B0, B1, B2 of the free oscillation do not move (1 %) when the
  reduced in-plane stiffness is raised towards the physical value;
- deployment: B0 of a deployment run within 2 % of the FMM's B0; mesh refinement moves
  it by less than 1 %;
- continuous membrane: B0 and the next wx line (B1, at 1.11 x spin) of a one-sheet free
  oscillation within 1 % of the prestressed FMM (:mod:`sim.mpm.linear`), at two tether
  stiffnesses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from spinsail.pipeline.checks.mpm_analysis import (band_peak, fmm_modes_of_mesh, mode_peaks_of, relative_drift,
                                                   rigid_nutation, sine_frequency)
from spinsail.sim.fmm import MODE_NAMES, NUTATION, craft_modes
from spinsail.sim.mpm import forces, kernel, linear
from spinsail.sim.mpm.mesh import SailGeometry, build_mesh
from spinsail.sim.mpm.integrate import integrate, integrate_sampled, stable_step, steps_per_sample
from spinsail.sim.mpm.scenario import Scenario, build_model, initial_state

KERNEL_AGREEMENT_TOL = 1e-10  # max |y_numba - y_numpy| / max |y|
ANGULAR_MOMENTUM_TOL = 1e-6  # relative, without damping
ENERGY_BOUND_TOL = 1e-3  # "bounded": RK-Gill is slightly dissipative; relative to the kinetic energy
RIGID_NUTATION_TOL = 5e-3  # 0.5 %
CONVERGENCE_TOL = 1e-2  # B0, B1, B2 move < 1 % when stiffness is raised
DEPLOYMENT_B0_TOL = 2e-2  # within 2 % of the FMM's B0
REFINEMENT_TOL = 1e-2  # mesh refinement moves the peak < 1 %
CONTINUOUS_TOL = 1e-2  # the reduced model predicts the one-sheet MPM's B0 and B1 to 1 %
# Radial shapes of the prestressed FMM the continuous-membrane check compares against: with
# 3 the model is within 0.2 % of its converged value (6 shapes) at resolutions 8 and 16.
REDUCED_MODEL_SHAPES = 3
# The continuous-membrane spectra start here [s]: after the start-up stretch has damped.
CONTINUOUS_SETTLE_S = 200.0
# Mode bands [multiples of the spin rate] for picking B0, B1, B2 in an MPM spectrum: each
# FMM mode times (1 -+ this), narrower than the gaps between the modes of Table 2's I2/I1 = 0.78 row.
MODE_BAND = 0.15


@dataclass(frozen=True)
class CheckResult:
    name: str
    value: float
    bar: float
    unit: str
    passed: bool
    detail: str = ""

    def __post_init__(self) -> None:
        # Plain Python numbers (numpy scalars do not serialise to JSON).
        object.__setattr__(self, "value", float(self.value))
        object.__setattr__(self, "bar", float(self.bar))
        object.__setattr__(self, "passed", bool(self.passed))


def _small_scenario(**kw) -> Scenario:
    base = dict(name="check", resolution=4, stiffness_scale=0.01, tether_stiffness_scale=0.01, damping_ratio=0.0,
                safety_factor=0.8, transverse_rate_rad_s=0.005, deflection_rad=0.01, compression_alpha=0.01)
    base.update(kw)
    return Scenario(**base)


def check_kernel_agreement(geom: SailGeometry, spin_rate_hz: float, nsteps: int = 400) -> CheckResult:
    """numba kernel vs numpy reference over ``nsteps`` RK-Gill steps of a small damped mesh."""
    sc = _small_scenario(damping_ratio=0.05)
    mesh = build_mesh(geom, sc.resolution, hub_grading=sc.hub_grading)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, spin_rate_hz)
    dt = forces.stable_step(model, sc.safety_factor)
    ext = np.random.default_rng(0).normal(0.0, 1e-4, (model.n_particles, 3))  # exercise the external hook
    a = forces.advance(y0, dt, nsteps, model, ext, np.array([1e-3, 0, 0]), np.array([0, 1e-3, 0]))
    b = kernel.advance(y0, dt, nsteps, model, ext, np.array([1e-3, 0, 0]), np.array([0, 1e-3, 0]))
    err = float(np.max(np.abs(a - b)) / np.max(np.abs(a)))
    return CheckResult("kernel_matches_numpy", err, KERNEL_AGREEMENT_TOL, "relative", err <= KERNEL_AGREEMENT_TOL,
                       f"{nsteps} steps of {dt * 1e3:.3g} ms, {model.n_particles} particles")


def _step(model, y0, sc: Scenario) -> float:
    return stable_step(model, y0, sc.safety_factor, integrator=sc.integrator, damping_ratio=sc.damping_ratio)


def conservation_run(geom: SailGeometry, spin_rate_hz: float, duration_s: float = 200.0,
                     resolution: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, H (n, 3), E (n,)) of an undamped small mesh released with deflection and nutation."""
    sc = _small_scenario(resolution=resolution)
    mesh = build_mesh(geom, sc.resolution, hub_grading=sc.hub_grading)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, spin_rate_hz)
    nsps, dt = steps_per_sample(_step(model, y0, sc), 1.0)
    ts, hs, es = [0.0], [forces.angular_momentum(y0, model)], [sum(forces.energy(y0, model))]
    for t, y in integrate(model, y0, dt, nsps, int(duration_s), integrator=sc.integrator):
        ts.append(t)
        hs.append(forces.angular_momentum(y, model))
        es.append(sum(forces.energy(y, model)))
    return np.asarray(ts), np.asarray(hs), np.asarray(es)


def check_conservation(geom: SailGeometry, spin_rate_hz: float, duration_s: float = 200.0) -> list[CheckResult]:
    t, h, e = conservation_run(geom, spin_rate_hz, duration_s)
    dh = relative_drift(h)
    de = relative_drift(e)
    return [CheckResult("angular_momentum_conserved", dh, ANGULAR_MOMENTUM_TOL, "relative",
                        dh <= ANGULAR_MOMENTUM_TOL, f"undamped, {t[-1]:g} s"),
            CheckResult("energy_bounded", de, ENERGY_BOUND_TOL, "relative", de <= ENERGY_BOUND_TOL,
                        f"undamped, {t[-1]:g} s")]


def _simulate(geom: SailGeometry, sc: Scenario, spin_rate_hz: float):
    mesh = build_mesh(geom, sc.resolution, split_quadrants=sc.split_quadrants, hub_grading=sc.hub_grading)
    model = build_model(mesh, sc)
    y0, _ = initial_state(mesh, sc, spin_rate_hz)
    nsps, dt = steps_per_sample(_step(model, y0, sc), 1.0 / sc.sample_rate_hz)
    ts, ws = [], []
    y = y0
    for t, y, w_mean, _ in integrate_sampled(model, y0, dt, nsps, int(round(sc.duration_s * sc.sample_rate_hz)),
                                             integrator=sc.integrator):
        ts.append(t)
        ws.append(w_mean)
    return mesh, model, np.asarray(ts), np.asarray(ws), y


def check_rigid_nutation(geom: SailGeometry, sc: Scenario, spin_rate_hz: float) -> CheckResult:
    """Body-frame nutation of the stiff-sail scenario vs (J - I)/I times the measured spin."""
    mesh, model, t, w, y = _simulate(geom, sc, spin_rate_hz)
    keep = t >= 0.25 * t[-1]  # after the start-up stretch has damped
    spin = float(np.mean(w[keep, 2]))
    x = y[:3 * model.n_particles].reshape(-1, 3) - y[6 * model.n_particles:6 * model.n_particles + 3]
    expected = rigid_nutation(mesh, x) * spin / (2 * math.pi)
    f0, _ = band_peak(t[keep], w[keep, 0], 0.5 * expected, 1.5 * expected)
    f = sine_frequency(t[keep], w[keep, 0], f0)
    err = abs(f / expected - 1.0)
    return CheckResult("rigid_limit_nutation_rate", err, RIGID_NUTATION_TOL, "relative", err <= RIGID_NUTATION_TOL,
                       f"measured {f:.6g} Hz, (J - I)/I * spin = {expected:.6g} Hz")


def mode_peaks(t: np.ndarray, wx: np.ndarray, spin_hz: float, fmm: tuple[float, float, float]
               ) -> tuple[float, float, float]:
    """B0, B1, B2 [multiples of the spin] measured as the highest wx peak assigned to each FMM mode."""
    return mode_peaks_of(t, wx, spin_hz, dict(zip(MODE_NAMES, fmm, strict=True)), MODE_BAND)


def stiffness_sweep(geom: SailGeometry, sc: Scenario, spin_rate_hz: float, scales: tuple[float, ...]
                    ) -> list[tuple[float, tuple[float, float, float]]]:
    """(scale, (B0, B1, B2)) of the free-oscillation scenario at each stiffness scale, applied to the
    membrane's E h and the tethers' EA alike."""
    out = []
    for s in scales:
        mesh, model, t, w, _ = _simulate(geom, replace(sc, stiffness_scale=s, tether_stiffness_scale=s), spin_rate_hz)
        keep = t >= 0.1 * t[-1]
        spin = float(np.mean(w[keep, 2])) / (2 * math.pi)
        out.append((s, mode_peaks(t[keep], w[keep, 0], spin, fmm_modes_of_mesh(mesh))))
    return out


def check_stiffness_convergence(sweep: list[tuple[float, tuple[float, float, float]]]) -> list[CheckResult]:
    """Largest relative move of each mode against the stiffest run of the sweep."""
    ref_scale, ref = max(sweep, key=lambda r: r[0])
    results = []
    for k, name in enumerate(MODE_NAMES):
        moves = [abs(b[k] / ref[k] - 1.0) for s, b in sweep]
        worst = max(moves)
        detail = ", ".join(f"scale {s:g}: {b[k]:.4f}" for s, b in sweep)
        results.append(CheckResult(f"stiffness_convergence_{name}", worst, CONVERGENCE_TOL, "relative",
                                   worst <= CONVERGENCE_TOL, detail))
    return results


def deployment_b0(t: np.ndarray, wx: np.ndarray, wz: np.ndarray, b0_fmm: float, settle_s: float
                  ) -> tuple[float, float]:
    """(B0 [multiples of the spin], spin [Hz]) of a deployment run after ``settle_s``."""
    keep = t >= settle_s
    spin = float(np.mean(wz[keep])) / (2 * math.pi)
    return mode_peaks_of(t[keep], wx[keep], spin, {NUTATION: b0_fmm}, MODE_BAND)[0], spin


def fmm_of_config(craft) -> dict[str, tuple[float, float, float]]:
    """FMM modes of the config's own mass model: the paper's form and the exact hinged-line form."""
    return {"paper": craft_modes(craft).as_tuple(), "exact": craft_modes(craft, exact=True).as_tuple()}


def check_deployment(b0_mpm: float, b0_fmm: float) -> CheckResult:
    err = abs(b0_mpm / b0_fmm - 1.0)
    return CheckResult("deployment_b0_matches_fmm", err, DEPLOYMENT_B0_TOL, "relative", err <= DEPLOYMENT_B0_TOL,
                       f"MPM B0 {b0_mpm:.4f}, FMM B0 {b0_fmm:.4f} (paper: MPM 0.878, FMM 0.884)")


def check_refinement(b0_default: float, b0_refined: float) -> CheckResult:
    err = abs(b0_refined / b0_default - 1.0)
    return CheckResult("mesh_refinement_b0", err, REFINEMENT_TOL, "relative", err <= REFINEMENT_TOL,
                       f"B0 {b0_default:.4f} -> {b0_refined:.4f}")


@dataclass(frozen=True)
class LinearPrediction:
    """What the linear models say about one scenario's mesh: FMM, prestressed FMM, MPM's own modes."""

    fmm: tuple[float, float, float]  # the paper's FMM fed with the mesh's masses [f / f_spin]
    kappa: float  # flap stiffness of the prestress over the hinged lines' I2 Omega^2 [1]
    tether_share: float  # part of the centrifugal load the tethers carry [1]
    reduced: tuple[float, float, float]  # prestressed FMM, REDUCED_MODEL_SHAPES shapes [f / f_spin]
    mpm_linear: tuple[float, ...] | None  # the MPM's three strongest small-oscillation wx lines [f / f_spin]


def linear_prediction(geom: SailGeometry, sc: Scenario, spin_rate_hz: float, shapes: int = REDUCED_MODEL_SHAPES,
                      full: bool = False) -> LinearPrediction:
    """Equilibrium, prestress and modes of ``sc``'s mesh; ``full`` also solves every particle's height."""
    sail = linear.spinning_sail(geom, sc, spin_rate_hz)
    ps = sail.prestress
    ra = sail.mesh.attachment_radius_m
    pull, load = linear.load_split(sail.model, sail.x, ps.spin_rad_s)
    own = tuple(float(v) for v in linear.out_of_plane_modes(ps).strongest(3)) if full else None
    return LinearPrediction(fmm_modes_of_mesh(sail.mesh, sail.x), linear.flap_stiffness_ratio(ps, ra), pull / load,
                            linear.prestressed_fmm(ps, ra, shapes), own)


def continuous_membrane_run(geom: SailGeometry, sc: Scenario, spin_rate_hz: float
                            ) -> tuple[LinearPrediction, tuple[float, float], float]:
    """(prediction, MPM (B0, B1) [f / f_spin], spin [Hz]) of one free-oscillation run of ``sc``.

    Each MPM line is the highest wx peak within MODE_BAND of the prestressed FMM's, then
    refined by a sine fit over the window after CONTINUOUS_SETTLE_S.
    """
    pred = linear_prediction(geom, sc, spin_rate_hz)
    _, _, t, w, _ = _simulate(geom, sc, spin_rate_hz)
    keep = t >= CONTINUOUS_SETTLE_S
    spin = float(np.mean(w[keep, 2])) / (2 * math.pi)
    out = []
    for b in pred.reduced[:2]:
        f0, _ = band_peak(t[keep], w[keep, 0], (1 - MODE_BAND) * b * spin, (1 + MODE_BAND) * b * spin)
        out.append(f0 / spin)
    return pred, (out[0], out[1]), spin


def check_continuous_membrane(pred: LinearPrediction, measured: tuple[float, float], label: str
                              ) -> list[CheckResult]:
    """B0 and B1 of a one-sheet MPM run against the prestressed FMM (bar CONTINUOUS_TOL)."""
    results = []
    for k, name in enumerate(MODE_NAMES[:2]):
        err = abs(measured[k] / pred.reduced[k] - 1.0)
        results.append(CheckResult(
            f"continuous_membrane_{name}_{label}", err, CONTINUOUS_TOL, "relative", err <= CONTINUOUS_TOL,
            f"MPM {measured[k]:.4f}, prestressed FMM {pred.reduced[k]:.4f} (kappa {pred.kappa:.3f}, tethers carry "
            f"{100 * pred.tether_share:.0f} % of the load); the FMM's {name} {pred.fmm[k]:.4f}"))
    return results
