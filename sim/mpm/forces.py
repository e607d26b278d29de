"""MPM forces and equations of motion: the plain numpy reference.

State vector ``y`` (float64, length ``6 N + 13``), all inertial-frame SI unless said:

    y[0 : 3N]        particle positions x [m]
    y[3N : 6N]       particle velocities v [m/s]
    y[6N : 6N+3]     main body centre of mass R [m]
    y[6N+3 : 6N+6]   main body velocity V [m/s]
    y[6N+6 : 6N+10]  attitude quaternion q = (w, x, y, z), body -> inertial
    y[6N+10 : 6N+13] body angular velocity omega, BODY frame [rad/s]

Forces: membrane springs between particles (eq. 16: tension K (L - L0),
compression alpha K (L - L0), plus damping c dL/dt along the spring) and
"links" between a particle and a point fixed in the main body (the tethers,
and in the rigid-check scenario the stays that stiffen the sail out of
plane), with the same law. External forces (the thrusters and their
plume, :mod:`sim.mpm.thrusters`) enter as arrays: a force per particle (N, 3) [N], a force on the body (3,)
[N, inertial] and a torque on the body (3,) [N m, body frame].

:mod:`sim.mpm.kernel` is the compiled version of exactly these functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Runge-Kutta-Gill (Gill 1951): the classical 4th-order tableau with Gill's sqrt(2) weights.
SQRT_HALF = math.sqrt(0.5)
GILL_A21 = 0.5
GILL_A31 = -0.5 + SQRT_HALF
GILL_A32 = 1.0 - SQRT_HALF
GILL_A42 = -SQRT_HALF
GILL_A43 = 1.0 + SQRT_HALF
GILL_B = (1.0 / 6.0, (1.0 - SQRT_HALF) / 3.0, (1.0 + SQRT_HALF) / 3.0, 1.0 / 6.0)
# RK4's stability interval on the imaginary axis (undamped oscillators): |omega dt| <= 2 sqrt(2).
RK4_IMAGINARY_LIMIT = 2.0 * math.sqrt(2.0)


@dataclass(frozen=True)
class Model:
    """Everything the equations of motion need, as flat arrays (the kernel's arguments)."""

    mass: np.ndarray  # (N,) [kg]
    spring_i: np.ndarray  # (S,) int64
    spring_j: np.ndarray  # (S,) int64
    spring_l0: np.ndarray  # (S,) [m]
    spring_k: np.ndarray  # (S,) [N/m], as used (stiffness scale applied)
    spring_c: np.ndarray  # (S,) damping [N s/m]
    spring_alpha: np.ndarray  # (S,) compression coefficient [1]
    link_p: np.ndarray  # (L,) int64 particle of each body link
    link_attach_b: np.ndarray  # (L, 3) body-frame point [m]
    link_l0: np.ndarray  # (L,) [m]
    link_k: np.ndarray  # (L,) [N/m]
    link_c: np.ndarray  # (L,) [N s/m]
    link_alpha: np.ndarray  # (L,) [1]
    body_mass_kg: float
    body_inertia_kg_m2: np.ndarray  # (3,) principal, body frame

    @property
    def n_particles(self) -> int:
        return int(self.mass.size)

    @property
    def state_size(self) -> int:
        return 6 * self.n_particles + 13


def make_model(mass, spring_i, spring_j, spring_l0, spring_k, spring_c, spring_alpha,
               link_p, link_attach_b, link_l0, link_k, link_c, link_alpha,
               body_mass_kg: float, body_inertia_kg_m2) -> Model:
    """A :class:`Model`; arrays are copied as contiguous float64/int64."""
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    i = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
    return Model(f(mass), i(spring_i), i(spring_j), f(spring_l0), f(spring_k), f(spring_c), f(spring_alpha),
                 i(link_p), f(link_attach_b).reshape(-1, 3), f(link_l0), f(link_k), f(link_c), f(link_alpha),
                 float(body_mass_kg), f(body_inertia_kg_m2))


def unpack(y: np.ndarray, n: int):
    """Views (x, v, R, V, q, omega_b) of the state vector."""
    return (y[:3 * n].reshape(n, 3), y[3 * n:6 * n].reshape(n, 3), y[6 * n:6 * n + 3],
            y[6 * n + 3:6 * n + 6], y[6 * n + 6:6 * n + 10], y[6 * n + 10:6 * n + 13])


def pack(x, v, r, vb, q, w) -> np.ndarray:
    """The state vector from its parts."""
    return np.concatenate([np.ravel(x), np.ravel(v), r, vb, q, w]).astype(np.float64)


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """Body-to-inertial rotation matrix of the quaternion (w, x, y, z), normalised first."""
    w, x, y, z = q / math.sqrt(float(q @ q))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _tension(ext: np.ndarray, ldot: np.ndarray, k: np.ndarray, alpha: np.ndarray, c: np.ndarray) -> np.ndarray:
    # eq. (16): full stiffness in tension, alpha times it in compression, damping either way.
    return np.where(ext >= 0.0, k, alpha * k) * ext + c * ldot


def derivatives(y: np.ndarray, model: Model, ext_f: np.ndarray | None = None,
                ext_body_f: np.ndarray | None = None, ext_body_torque_b: np.ndarray | None = None) -> np.ndarray:
    """dy/dt of the state ``y`` (numpy reference)."""
    n = model.n_particles
    x, v, r, vb, q, w = unpack(y, n)
    c_bi = rotation_matrix(q)
    force = np.zeros((n, 3)) if ext_f is None else np.array(ext_f, dtype=np.float64).reshape(n, 3)
    d = x[model.spring_j] - x[model.spring_i]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    e = d / length[:, None]
    ldot = np.einsum("ij,ij->i", e, v[model.spring_j] - v[model.spring_i])
    t = _tension(length - model.spring_l0, ldot, model.spring_k, model.spring_alpha, model.spring_c)
    fs = t[:, None] * e
    np.add.at(force, model.spring_i, fs)
    np.add.at(force, model.spring_j, -fs)
    # Links: particle p to the body point a (body frame).
    a_rel = model.link_attach_b @ c_bi.T
    va = vb + np.cross(w, model.link_attach_b) @ c_bi.T
    d = r + a_rel - x[model.link_p]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    e = d / length[:, None]
    ldot = np.einsum("ij,ij->i", e, va - v[model.link_p])
    t = _tension(length - model.link_l0, ldot, model.link_k, model.link_alpha, model.link_c)
    fl = t[:, None] * e
    np.add.at(force, model.link_p, fl)
    body_f = -fl.sum(axis=0)
    torque_b = np.cross(model.link_attach_b, (-fl) @ c_bi).sum(axis=0)
    if ext_body_f is not None:
        body_f = body_f + ext_body_f
    if ext_body_torque_b is not None:
        torque_b = torque_b + ext_body_torque_b
    inertia = model.body_inertia_kg_m2
    dw = (torque_b - np.cross(w, inertia * w)) / inertia
    qw, qx, qy, qz = q
    dq = 0.5 * np.array([-qx * w[0] - qy * w[1] - qz * w[2],
                         qw * w[0] + qy * w[2] - qz * w[1],
                         qw * w[1] + qz * w[0] - qx * w[2],
                         qw * w[2] + qx * w[1] - qy * w[0]])
    return np.concatenate([v.ravel(), (force / model.mass[:, None]).ravel(), vb, body_f / model.body_mass_kg,
                           dq, dw])


def rk_gill_step(y: np.ndarray, dt: float, model: Model, ext_f=None, ext_body_f=None,
                 ext_body_torque_b=None) -> np.ndarray:
    """One Runge-Kutta-Gill step of ``dt`` [s]; the quaternion is renormalised after the step."""
    f = lambda z: derivatives(z, model, ext_f, ext_body_f, ext_body_torque_b)  # noqa: E731
    k1 = dt * f(y)
    k2 = dt * f(y + GILL_A21 * k1)
    k3 = dt * f(y + GILL_A31 * k1 + GILL_A32 * k2)
    k4 = dt * f(y + GILL_A42 * k2 + GILL_A43 * k3)
    out = y + GILL_B[0] * k1 + GILL_B[1] * k2 + GILL_B[2] * k3 + GILL_B[3] * k4
    n = model.n_particles
    qs = slice(6 * n + 6, 6 * n + 10)
    out[qs] /= math.sqrt(float(out[qs] @ out[qs]))
    return out


def advance(y: np.ndarray, dt: float, nsteps: int, model: Model, ext_f=None, ext_body_f=None,
            ext_body_torque_b=None) -> np.ndarray:
    """``nsteps`` Runge-Kutta-Gill steps (numpy reference); returns the new state."""
    for _ in range(nsteps):
        y = rk_gill_step(y, dt, model, ext_f, ext_body_f, ext_body_torque_b)
    return y


# ---- conserved quantities and the step size ------------------------------------------


def angular_momentum(y: np.ndarray, model: Model) -> np.ndarray:
    """Total angular momentum about the inertial origin [kg m^2/s], inertial frame."""
    x, v, r, vb, q, w = unpack(y, model.n_particles)
    h = np.sum(model.mass[:, None] * np.cross(x, v), axis=0)
    h += model.body_mass_kg * np.cross(r, vb)
    return h + rotation_matrix(q) @ (model.body_inertia_kg_m2 * w)


def _stored(ext: np.ndarray, k: np.ndarray, alpha: np.ndarray) -> float:
    return float(np.sum(0.5 * np.where(ext >= 0.0, k, alpha * k) * ext**2))


def energy(y: np.ndarray, model: Model) -> tuple[float, float]:
    """(kinetic, elastic) energy [J]: particles, body translation and rotation; springs and links."""
    x, v, r, vb, q, w = unpack(y, model.n_particles)
    kinetic = 0.5 * float(np.sum(model.mass * np.einsum("ij,ij->i", v, v)))
    kinetic += 0.5 * model.body_mass_kg * float(vb @ vb) + 0.5 * float(w @ (model.body_inertia_kg_m2 * w))
    length = np.linalg.norm(x[model.spring_j] - x[model.spring_i], axis=1)
    elastic = _stored(length - model.spring_l0, model.spring_k, model.spring_alpha)
    a_w = r + model.link_attach_b @ rotation_matrix(q).T
    length = np.linalg.norm(a_w - x[model.link_p], axis=1)
    elastic += _stored(length - model.link_l0, model.link_k, model.link_alpha)
    return kinetic, elastic


def pair_frequencies(model: Model) -> np.ndarray:
    """Each spring's spring-mass pair frequency sqrt(k (1/m_i + 1/m_j)) [rad/s]."""
    m = model.mass
    return np.sqrt(model.spring_k * (1.0 / m[model.spring_i] + 1.0 / m[model.spring_j]))


def stability_omega(model: Model) -> tuple[float, float]:
    """(stiffest spring-mass pair, Gershgorin bound) on the highest angular frequency [rad/s].

    The pair estimate is ``sqrt(k (1/m_i + 1/m_j))`` maximised over springs
    (links: the body counts as infinitely heavy). The bound adds, per particle,
    every spring touching it, ``sum k (1/m_i + 1/sqrt(m_i m_j))``: a particle
    on several stiff springs is what really limits an explicit step.
    """
    m = model.mass
    ki, kj = model.spring_i, model.spring_j
    k = model.spring_k
    pair = k * (1.0 / m[ki] + 1.0 / m[kj])
    lpair = model.link_k / m[model.link_p]
    pair_max = float(max(pair.max(initial=0.0), lpair.max(initial=0.0)))
    cross = k / np.sqrt(m[ki] * m[kj])
    row = np.zeros(m.size)
    np.add.at(row, ki, k / m[ki] + cross)
    np.add.at(row, kj, k / m[kj] + cross)
    np.add.at(row, model.link_p, lpair)
    return math.sqrt(pair_max), math.sqrt(float(row.max()))


def stable_step(model: Model, safety: float) -> float:
    """Fixed RK-Gill step [s]: ``safety * 2 sqrt(2) / omega_max`` with the Gershgorin bound."""
    return safety * RK4_IMAGINARY_LIMIT / stability_omega(model)[1]



def tangent_stiffness(y: np.ndarray, model: Model):
    """The tangent stiffness [N/m] of the particles at state ``y``, a sparse (3N, 3N) matrix, with
    every spring on its tension branch and the body held fixed.

    A spring contributes ``k e e^T + (T / L) (I - e e^T)`` (its axial stiffness and the geometric
    stiffness of its tension T >= 0); a tether or stay ``k e e^T`` at its particle. The tension
    branch is taken whatever a spring's present strain: a slack spring that comes taut is what an
    explicit step must still resolve. The body is some thousand times heavier than a particle, so
    holding it fixed moves the highest frequencies by a negligible amount.
    """
    import scipy.sparse as sp

    n = model.n_particles
    x, _, r, _, q, _ = unpack(np.asarray(y, dtype=np.float64), n)
    i, j = model.spring_i, model.spring_j
    d = x[j] - x[i]
    length = np.linalg.norm(d, axis=1)
    e = d / length[:, None]
    g = np.maximum(model.spring_k * (length - model.spring_l0), 0.0) / length
    blocks = (model.spring_k - g)[:, None, None] * e[:, :, None] * e[:, None, :] + g[:, None, None] * np.eye(3)
    d = r + model.link_attach_b @ rotation_matrix(q).T - x[model.link_p]
    e = d / np.linalg.norm(d, axis=1)[:, None]
    link_blocks = model.link_k[:, None, None] * e[:, :, None] * e[:, None, :]
    r3, c3 = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    rows, cols, vals = [], [], []
    for a, b, blk in ((i, i, blocks), (j, j, blocks), (i, j, -blocks), (j, i, -blocks),
                      (model.link_p, model.link_p, link_blocks)):
        rows.append((3 * a[:, None, None] + r3).ravel())
        cols.append((3 * b[:, None, None] + c3).ravel())
        vals.append(blk.ravel())
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n))


# Relative tolerance of the Lanczos estimate of the largest eigenvalue.
LANCZOS_TOL = 1e-6


def max_frequency(y: np.ndarray, model: Model) -> float:
    """The highest angular frequency [rad/s] of the particles' small oscillations about state ``y``:
    the square root of the largest eigenvalue of M^-1/2 K M^-1/2, K from :func:`tangent_stiffness`
    (Lanczos, scipy's ``eigsh``)."""
    from scipy.sparse import diags
    from scipy.sparse.linalg import eigsh

    w = diags(np.repeat(1.0 / np.sqrt(model.mass), 3))
    a = (w @ tangent_stiffness(y, model) @ w).tocsr()
    # A fixed start vector: the estimate, and so the step, is the same on every run.
    v0 = np.random.default_rng(0).standard_normal(a.shape[0])
    lam = eigsh(a, k=1, which="LA", tol=LANCZOS_TOL, v0=v0, return_eigenvectors=False)
    return math.sqrt(float(lam[0]))


# Velocity Verlet's stability limit on omega dt for an undamped linear oscillator.
VERLET_LIMIT = 2.0
# On the nonlinear sail, undamped Verlet pumps energy into its fast modes well below that limit,
# at its nonlinear resonances (3:1 at omega dt = sqrt(3), 4:1 at sqrt(2)); the springs' damping
# removes them. Without damping the limit is the 4:1 resonance, and it rises to the linear limit
# as the damping ratio reaches VERLET_RESONANCE_DAMPING (measured: docs/validation.md).
VERLET_RESONANCE_LIMIT = math.sqrt(2.0)
VERLET_RESONANCE_DAMPING = 0.02


def verlet_limit(damping_ratio: float) -> float:
    """The largest omega dt velocity Verlet is given at ``damping_ratio``: the damped oscillator's
    2 (sqrt(1 + zeta^2) - zeta), capped below VERLET_RESONANCE_DAMPING by the nonlinear resonances."""
    linear = VERLET_LIMIT * (math.sqrt(1.0 + damping_ratio**2) - damping_ratio)
    ramp = min(1.0, damping_ratio / VERLET_RESONANCE_DAMPING)
    return min(linear, VERLET_RESONANCE_LIMIT + (VERLET_LIMIT - VERLET_RESONANCE_LIMIT) * ramp)
