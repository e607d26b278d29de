"""Time stepping in chunks, with the samples and diagnostics a run records.

:func:`integrate` is a generator: it advances the state one output sample at
a time (many fixed Runge-Kutta-Gill steps per sample, in the compiled
kernel) and yields ``(t, y)`` after each, so that the caller (the CLI's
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

from spinsail.sim.mpm import kernel
from spinsail.sim.mpm.forces import Model, angular_momentum, energy, unpack

External = Callable[[float, np.ndarray], tuple]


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
              t0: float = 0.0, external: External | None = None, parallel: bool | None = None
              ) -> Iterator[tuple[float, np.ndarray]]:
    """Yield ``(t, y)`` after each of ``n_samples`` intervals of ``nsteps_per_sample`` steps of ``dt``."""
    for t, y, _ in integrate_sampled(model, y0, dt, nsteps_per_sample, n_samples, t0, external, parallel):
        yield t, y


def integrate_sampled(model: Model, y0: np.ndarray, dt: float, nsteps_per_sample: int, n_samples: int,
                      t0: float = 0.0, external: External | None = None, parallel: bool | None = None
                      ) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
    """As :func:`integrate`, also yielding the body rates averaged over each interval [rad/s]."""
    y = np.array(y0, dtype=np.float64, copy=True)
    t = t0
    m = RATE_AVERAGING_SUBSTEPS if nsteps_per_sample % RATE_AVERAGING_SUBSTEPS == 0 else 1
    sub = nsteps_per_sample // m
    for i in range(1, n_samples + 1):
        acc = 0.5 * y[-3:]
        for j in range(m):
            # External forces are held over each sub-interval (sample / m), not the whole sample.
            t_sub = t0 + ((i - 1) * m + j) * sub * dt
            ext = external(t_sub, y) if external is not None else (None, None, None)
            y_new = kernel.advance(y, dt, sub, model, *ext, parallel=parallel)
            if not np.all(np.isfinite(y_new)):
                raise NonFiniteState(t)
            y = y_new
            acc = acc + (0.5 if j == m - 1 else 1.0) * y[-3:]
        t = t0 + i * nsteps_per_sample * dt
        yield t, y, acc / m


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
}
