"""Time stepping in chunks, with the samples and diagnostics a run records.

:func:`integrate` is a generator: it advances the state one output sample at
a time (many fixed steps per sample, in the compiled kernel: velocity Verlet by
default, Runge-Kutta-Gill as the paper's method and the reference, see
:data:`INTEGRATORS`) and yields ``(t, y)`` after each, so that the caller (the CLI's
stage runner) owns progress bars, checkpoints and files. External forces (the
thrusters and their plume) come from a callback ``external(t, y) -> (ext_f,
ext_body_f, ext_body_torque_b)`` evaluated at the start of each of the
RATE_AVERAGING_SUBSTEPS sub-intervals of a sample (sample / 8 when the step
count allows, else the whole sample) and held over it (zero-order hold); the
callback can ask :func:`hold_interval` how long that is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np

from spinsail.sim.mpm import forces, kernel
from spinsail.sim.mpm.forces import Model, angular_momentum, energy, unpack

External = Callable[[float, np.ndarray], tuple]

# The time integrators: "verlet" (velocity Verlet, one force evaluation per step, the
# default) and "rkg" (Runge-Kutta-Gill, four per step: the paper's method).
INTEGRATORS = ("verlet", "rkg")
DEFAULT_INTEGRATOR = "verlet"


class UnstableStep(RuntimeError):
    """The step is beyond the integrator's stability limit at the present state, or the stiffest
    springs carry a fast oscillation (a step too long whose growth the compression kink caps);
    ``t`` is the time [s] where it was found."""

    def __init__(self, t: float, why: str):
        super().__init__(f"unstable step at t = {t:.6g} s: {why}")
        self.t = t
        self.why = why


class NonFiniteState(RuntimeError):
    """The state went non-finite (unstable step or a blow-up); ``t`` is the last good time [s]."""

    def __init__(self, t: float):
        super().__init__(f"the MPM state became non-finite after t = {t:.6g} s")
        self.t = t


# Body rates are averaged over each sample interval (trapezoid over this many sub-intervals),
# as a rate-integrating gyro does: fast in-plane and tether modes then do not alias into the
# 0 - 0.5 Hz band of a 1 Hz telemetry stream.
RATE_AVERAGING_SUBSTEPS = 8


def steps_per_sample(dt_max: float, sample_period: float,
                     multiple: int = RATE_AVERAGING_SUBSTEPS) -> tuple[int, float]:
    """(steps per sample, step [s]): the largest step <= ``dt_max`` dividing the sample period
    into a multiple of ``multiple`` steps."""
    n = max(1, math.ceil(sample_period / dt_max / multiple - 1e-12)) * multiple
    return n, sample_period / n


def hold_interval(dt: float, nsteps_per_sample: int) -> float:
    """How long [s] :func:`integrate_sampled` holds each external-force evaluation."""
    m = RATE_AVERAGING_SUBSTEPS if nsteps_per_sample % RATE_AVERAGING_SUBSTEPS == 0 else 1
    return nsteps_per_sample // m * dt


def integrate(model: Model, y0: np.ndarray, dt: float, nsteps_per_sample: int, n_samples: int,
              t0: float = 0.0, external: External | None = None, parallel: bool | None = None,
              integrator: str = DEFAULT_INTEGRATOR) -> Iterator[tuple[float, np.ndarray]]:
    """Yield ``(t, y)`` after each of ``n_samples`` intervals of ``nsteps_per_sample`` steps of ``dt``."""
    for t, y, _, _ in integrate_sampled(model, y0, dt, nsteps_per_sample, n_samples, t0, external, parallel,
                                        integrator=integrator):
        yield t, y


def stable_step(model: Model, y: np.ndarray, safety: float, *, integrator: str = DEFAULT_INTEGRATOR,
                damping_ratio: float = 0.0, omega_max: float | None = None) -> float:
    """The step [s] of ``integrator`` at ``safety`` times its stability limit on omega dt.

    Velocity Verlet: limit 2 (sqrt(1 + zeta^2) - zeta) (``damping_ratio`` zeta) over the tangent's
    highest frequency at ``y`` (``omega_max`` if given, :func:`sim.mpm.forces.max_frequency`
    otherwise). RK-Gill: 2 sqrt(2) over the Gershgorin bound (:func:`sim.mpm.forces.stable_step`).
    """
    _check_integrator(integrator)
    if integrator == "rkg":
        return forces.stable_step(model, safety)
    omega = forces.max_frequency(y, model) if omega_max is None else omega_max
    return safety * forces.verlet_limit(damping_ratio) / omega


def start_carry(integrator: str, y: np.ndarray, model: Model) -> np.ndarray | None:
    """What ``integrator`` carries from step to step besides the state, at state ``y``: velocity
    Verlet's internal forces (:func:`sim.mpm.kernel.internal_forces`); nothing for RK-Gill."""
    return kernel.internal_forces(y, model) if integrator == "verlet" else None


def _check_integrator(integrator: str) -> None:
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator {integrator!r}: use one of {', '.join(INTEGRATORS)}")


def integrate_sampled(model: Model, y0: np.ndarray, dt: float, nsteps_per_sample: int, n_samples: int,
                      t0: float = 0.0, external: External | None = None, parallel: bool | None = None,
                      *, integrator: str = DEFAULT_INTEGRATOR, carry: np.ndarray | None = None
                      ) -> Iterator[tuple[float, np.ndarray, np.ndarray, np.ndarray | None]]:
    """As :func:`integrate`, yielding ``(t, y, rates, carry)``: also the body rates averaged over
    each interval [rad/s], and what the integrator carries besides ``y`` (:func:`start_carry`;
    give it back as ``carry`` to continue a run bit for bit, None: computed from ``y0``)."""
    _check_integrator(integrator)
    y = np.array(y0, dtype=np.float64, copy=True)
    if integrator == "verlet" and carry is None:
        carry = start_carry(integrator, y, model)
    t = t0
    m = RATE_AVERAGING_SUBSTEPS if nsteps_per_sample % RATE_AVERAGING_SUBSTEPS == 0 else 1
    sub = nsteps_per_sample // m
    for i in range(1, n_samples + 1):
        acc = 0.5 * y[-3:]
        for j in range(m):
            # External forces are held over each sub-interval (sample / m), not the whole sample.
            t_sub = t0 + ((i - 1) * m + j) * sub * dt
            ext = external(t_sub, y) if external is not None else (None, None, None)
            if integrator == "verlet":
                y_new, carry = kernel.advance_verlet(y, carry, dt, sub, model, *ext, parallel=parallel)
            else:
                y_new = kernel.advance(y, dt, sub, model, *ext, parallel=parallel)
            if not np.all(np.isfinite(y_new)):
                raise NonFiniteState(t)
            y = y_new
            acc = acc + (0.5 if j == m - 1 else 1.0) * y[-3:]
        t = t0 + i * nsteps_per_sample * dt
        yield t, y, acc / m, carry


# The stiffest springs watched for a fast oscillation: those whose spring-mass pair frequency
# is in the top FAST_SPRING_FRACTION of the model's.
FAST_SPRING_FRACTION = 0.05
# A fast oscillation of the stiffest springs, as a strain amplitude (their strain rate over the
# highest frequency, RMS) relative to their RMS strain, beyond which a run fails: a stable run
# keeps it well below, and a step too long for the kink-capped instability of eq. (16) drives it
# above (docs/validation.md, the stability checks).
FAST_STRAIN_LIMIT = 0.01
# The start of a run stretches the sail under its spin, which is fast at first: the fast strain is
# judged from this time [s] on, and only when two checks in a row are beyond the limit.
FAST_STRAIN_SETTLE_S = 20.0


class StabilityMonitor:
    """Watches a run's step against the state it meets.

    At each check: the highest frequency of the tangent at the present state
    (:func:`sim.mpm.forces.max_frequency`) times the step, against the integrator's
    limit on omega dt; and the stiffest springs' fast strain (see FAST_STRAIN_LIMIT and
    FAST_STRAIN_SETTLE_S).
    :meth:`check` returns both as diagnostics columns and raises :class:`UnstableStep`
    beyond either limit. ``limit`` None checks nothing (the values are still recorded).
    """

    def __init__(self, model: Model, dt: float, limit: float | None):
        self.model, self.dt, self.limit = model, dt, limit
        pair = forces.pair_frequencies(model)
        self.stiff = np.flatnonzero(pair >= np.quantile(pair, 1.0 - FAST_SPRING_FRACTION)) if pair.size else pair
        self.beyond = False  # the previous check's fast strain was beyond the limit

    def values(self, y: np.ndarray) -> dict[str, float]:
        m, n = self.model, self.model.n_particles
        omega = forces.max_frequency(y, m)
        x = y[:3 * n].reshape(n, 3)
        v = y[3 * n:6 * n].reshape(n, 3)
        i, j = m.spring_i[self.stiff], m.spring_j[self.stiff]
        d = x[j] - x[i]
        length = np.linalg.norm(d, axis=1)
        ldot = np.einsum("ij,ij->i", d / length[:, None], v[j] - v[i])
        l0 = m.spring_l0[self.stiff]
        strain = float(np.sqrt(np.mean(((length - l0) / l0) ** 2))) if l0.size else 0.0
        fast = float(np.sqrt(np.mean((ldot / (l0 * omega)) ** 2))) if l0.size else 0.0
        return {"omega_max_rad_s": omega, "omega_dt": omega * self.dt,
                "fast_strain_ratio": fast / strain if strain > 0 else 0.0}

    def check(self, t: float, y: np.ndarray) -> dict[str, float]:
        row = self.values(y)
        if self.limit is not None and row["omega_dt"] > self.limit:
            raise UnstableStep(t, f"the highest frequency is now {row['omega_max_rad_s']:.6g} rad/s, and omega dt = "
                                  f"{row['omega_dt']:.4g} is beyond the integrator's limit {self.limit:.4g}; "
                                  "lower safety_factor")
        beyond = t >= FAST_STRAIN_SETTLE_S and row["fast_strain_ratio"] > FAST_STRAIN_LIMIT
        self.beyond, twice = beyond, beyond and self.beyond
        if self.limit is not None and twice:
            raise UnstableStep(t, f"the stiffest springs oscillate at the step's scale (fast strain "
                                  f"{row['fast_strain_ratio']:.3g} of their strain, limit {FAST_STRAIN_LIMIT:g}): "
                                  "the step is too long; lower safety_factor")
        return row


def diagnostics_row(t: float, y: np.ndarray, model: Model, corner_nodes: np.ndarray) -> dict[str, float]:
    """One diagnostics record: angular momentum, energies, tip radius, body rates."""
    h = angular_momentum(y, model)
    kin, ela = energy(y, model)
    x, _, r, _, _, w = unpack(y, model.n_particles)
    tip = np.hypot(x[corner_nodes, 0] - r[0], x[corner_nodes, 1] - r[1])
    return {"t": t, "hx": h[0], "hy": h[1], "hz": h[2], "h_norm": float(np.linalg.norm(h)),
            "kinetic_j": kin, "elastic_j": ela, "energy_j": kin + ela,
            "tip_radius_mean_m": float(tip.mean()), "tip_radius_min_m": float(tip.min()),
            "tip_radius_max_m": float(tip.max()), "tip_height_max_m": float(np.abs(x[corner_nodes, 2] - r[2]).max()),
            "wx": w[0], "wy": w[1], "wz": w[2]}


DIAGNOSTICS_UNITS = {
    "t": "s", "hx": "kg m^2/s", "hy": "kg m^2/s", "hz": "kg m^2/s", "h_norm": "kg m^2/s",
    "kinetic_j": "J", "elastic_j": "J", "energy_j": "J", "tip_radius_mean_m": "m", "tip_radius_min_m": "m",
    "tip_radius_max_m": "m", "tip_height_max_m": "m", "wx": "rad/s", "wy": "rad/s", "wz": "rad/s",
    "omega_max_rad_s": "rad/s", "omega_dt": "1", "fast_strain_ratio": "1",
}
