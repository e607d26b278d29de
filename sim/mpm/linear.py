"""Small out-of-plane oscillations of the MPM about its spinning state, and the prestressed FMM.

The MPM's sail spins flat about the body's Z axis at a relative equilibrium: every
particle at rest in the frame turning at Omega, its springs stretched just enough to
hold its centrifugal load (:func:`relative_equilibrium`). About that state the
out-of-plane motion decouples from the in-plane one to first order (the sail is flat
and the tether bridles are symmetric top and bottom), and it is linear in the
particles' heights ``w`` and the body's transverse rates (wx, wy). In the body frame:

    m_p (w_p'' + wx' y_p - wy' x_p + Omega (wx x_p + wy y_p)) = -(K w)_p         (particles)
    Ix_c wx' + (J - Iy_c) Omega wy + sum_p m_p y_p (w_p'' + Omega^2 w_p) = 0       (body x)
    Iy_c wy' - (J - Ix_c) Omega wx - sum_p m_p x_p (w_p'' + Omega^2 w_p) = 0       (body y)

with ``Ix_c``, ``Iy_c``, ``J`` the whole craft's moments of inertia and ``K`` the
geometric stiffness of the prestress: a spring of tension T and length L between p
and q stores ``T / (2 L) (w_p - w_q)^2``; a tether leg adds ``k e_z^2 + T / L (1 - e_z^2)``
at its particle (e_z: the leg's slope towards the body's top or bottom rim). Centrifugal
force has no out-of-plane part, so ``K`` is the sail's only out-of-plane stiffness.

:func:`out_of_plane_modes` solves this for every particle's height (the MPM's own
small-oscillation modes, no time stepping). :func:`prestressed_fmm` solves it in a
few shapes ``g_k(r) sin(theta)``, ``-g_k(r) cos(theta)`` with ``g_k = (r - ra)^k``: with one
shape it is the FMM's exact hinged-line form, eqs. (1)-(4), with its flap stiffness
``I2 Omega^2`` replaced by the prestress's, ``kappa I2 Omega^2``
(:func:`flap_stiffness_ratio`). When the whole centrifugal load reaches the hinge
line along radial lines (separate quarter panels) ``kappa`` is 1 and the model is the
FMM; a continuous sheet carries part of its load in hoop tension, ``kappa < 1``, and
all three modes move down (docs/mpm-continuous-membrane.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from spinsail.sim.mpm.forces import Model
from spinsail.sim.mpm.mesh import Mesh, SailGeometry, build_mesh
from spinsail.sim.mpm.scenario import Scenario, build_model

# Newton on the in-plane equilibrium stops when every particle's force residual is below this
# fraction of the largest centrifugal load on one particle.
EQUILIBRIUM_RTOL = 1e-9
EQUILIBRIUM_MAX_ITER = 60


class NoEquilibrium(RuntimeError):
    """Newton's method found no spinning equilibrium of the model."""


def _spring_state(x, i, j, l0, k, alpha):
    d = x[j] - x[i]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    e = d / length[:, None]
    ext = length - l0
    kt = np.where(ext >= 0.0, k, alpha * k)
    return e, length, kt, kt * ext


def _inplane_residual_and_tangent(model: Model, xy: np.ndarray, spin: float):
    """Net in-plane force [N] on each particle (springs, tethers, centrifugal) and its Jacobian."""
    n = model.n_particles
    x = np.zeros((n, 3))
    x[:, :2] = xy.reshape(n, 2)
    force = np.zeros((n, 3))
    rows, cols, vals = [], [], []

    def add_block(a, b, blk):  # d(force on a)/d(x_b) += blk (2 x 2 per entry)
        for r in range(2):
            for c in range(2):
                rows.append(2 * a + r)
                cols.append(2 * b + c)
                vals.append(blk[:, r, c])

    e, length, kt, t = _spring_state(x, model.spring_i, model.spring_j, model.spring_l0, model.spring_k,
                                     model.spring_alpha)
    fs = t[:, None] * e
    np.add.at(force, model.spring_i, fs)
    np.add.at(force, model.spring_j, -fs)
    exy = e[:, :2]
    eye = np.eye(2)[None]
    blk = kt[:, None, None] * exy[:, :, None] * exy[:, None, :] + (t / length)[:, None, None] * (
        eye - exy[:, :, None] * exy[:, None, :])
    # Force on i is +t e; d/dx_j = +blk, d/dx_i = -blk; and the reverse for j.
    add_block(model.spring_i, model.spring_j, blk)
    add_block(model.spring_i, model.spring_i, -blk)
    add_block(model.spring_j, model.spring_i, blk)
    add_block(model.spring_j, model.spring_j, -blk)
    # Links: particle p to the body point a (body at the origin, not tilted).
    d = model.link_attach_b - x[model.link_p]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    e = d / length[:, None]
    ext = length - model.link_l0
    kt = np.where(ext >= 0.0, model.link_k, model.link_alpha * model.link_k)
    t = kt * ext
    np.add.at(force, model.link_p, t[:, None] * e)
    exy = e[:, :2]
    blk = kt[:, None, None] * exy[:, :, None] * exy[:, None, :] + (t / length)[:, None, None] * (
        eye - exy[:, :, None] * exy[:, None, :])
    add_block(model.link_p, model.link_p, -blk)
    resid = force[:, :2] + model.mass[:, None] * spin**2 * x[:, :2]
    diag = np.repeat(model.mass * spin**2, 2)
    jac = sp.coo_matrix((np.concatenate(vals), (np.concatenate([np.broadcast_to(r, v.shape) for r, v in
                                                                zip(rows, vals)]),
                                                np.concatenate([np.broadcast_to(c, v.shape) for c, v in
                                                                zip(cols, vals)]))),
                        shape=(2 * n, 2 * n)).tocsc() + sp.diags(diag)
    return resid.ravel(), jac


def relative_equilibrium(model: Model, x0: np.ndarray, spin_rad_s: float) -> np.ndarray:
    """Particle positions (N, 3) [m] of the flat sail spinning steadily at ``spin_rad_s`` [rad/s].

    Newton's method on the in-plane positions from ``x0`` (the unstretched mesh), with the
    analytic tangent stiffness of springs and tethers (eq. 16 without damping) and a
    backtracking line search; the body sits at the origin, untilted. Raises
    :class:`NoEquilibrium` if the residual does not fall below ``EQUILIBRIUM_RTOL`` of the
    largest particle's centrifugal load.
    """
    n = model.n_particles
    xy = np.asarray(x0, dtype=float)[:, :2].ravel().copy()
    scale = float(np.max(model.mass * spin_rad_s**2 * np.hypot(x0[:, 0], x0[:, 1])))
    res, jac = _inplane_residual_and_tangent(model, xy, spin_rad_s)
    norm = float(np.max(np.abs(res)))
    for _ in range(EQUILIBRIUM_MAX_ITER):
        if norm <= EQUILIBRIUM_RTOL * scale:
            out = np.zeros((n, 3))
            out[:, :2] = xy.reshape(n, 2)
            return out
        step = spla.spsolve(jac, -res)
        lam = 1.0
        while True:
            trial = xy + lam * step
            res_t, jac_t = _inplane_residual_and_tangent(model, trial, spin_rad_s)
            norm_t = float(np.max(np.abs(res_t)))
            if norm_t < norm or lam < 1e-6:
                break
            lam *= 0.5
        xy, res, jac, norm = trial, res_t, jac_t, norm_t
    raise NoEquilibrium(f"no spinning equilibrium found: force residual {norm:.3g} N after "
                        f"{EQUILIBRIUM_MAX_ITER} Newton steps (largest centrifugal load {scale:.3g} N)")


@dataclass(frozen=True)
class Prestress:
    """What the out-of-plane motion needs from the equilibrium: geometry, masses, stiffness."""

    x: np.ndarray  # (N, 3) equilibrium positions [m]
    mass: np.ndarray  # (N,) [kg]
    spring_i: np.ndarray
    spring_j: np.ndarray
    spring_t_over_l: np.ndarray  # (S,) tension / length [N/m]
    link_p: np.ndarray
    link_kz: np.ndarray  # (L,) out-of-plane stiffness of each tether leg at its particle [N/m]
    body_inertia_kg_m2: np.ndarray  # (3,)
    spin_rad_s: float


def prestress(model: Model, x_eq: np.ndarray, spin_rad_s: float) -> Prestress:
    """Tensions and tether stiffnesses of ``model`` at the equilibrium positions ``x_eq`` [m]."""
    e, length, kt, t = _spring_state(x_eq, model.spring_i, model.spring_j, model.spring_l0, model.spring_k,
                                     model.spring_alpha)
    d = model.link_attach_b - x_eq[model.link_p]
    lt = np.sqrt(np.einsum("ij,ij->i", d, d))
    ext = lt - model.link_l0
    kl = np.where(ext >= 0.0, model.link_k, model.link_alpha * model.link_k)
    ez = d[:, 2] / lt
    kz = kl * ez**2 + kl * ext / lt * (1.0 - ez**2)
    return Prestress(x_eq, model.mass, model.spring_i, model.spring_j, t / length, model.link_p, kz,
                     model.body_inertia_kg_m2, float(spin_rad_s))


def load_split(model: Model, x_eq: np.ndarray, spin_rad_s: float) -> tuple[float, float]:
    """(inward pull of all tethers on the sail [N], sum of the particles' centrifugal loads [N]).

    Their ratio is the share of the sail's centrifugal load that reaches the body along
    the tethers; the rest is carried round the sail in hoop tension.
    """
    d = model.link_attach_b - x_eq[model.link_p]
    lt = np.sqrt(np.einsum("ij,ij->i", d, d))
    ext = lt - model.link_l0
    t = np.where(ext >= 0.0, model.link_k, model.link_alpha * model.link_k) * ext
    xp = x_eq[model.link_p, :2]
    outward = xp / np.hypot(xp[:, 0], xp[:, 1])[:, None]
    inward = -float(np.sum(t * np.sum(d[:, :2] * outward, axis=1) / lt))  # d points to the body
    r = np.hypot(x_eq[:, 0], x_eq[:, 1])
    return inward, float(np.sum(model.mass * spin_rad_s**2 * r))


def flap_stiffness_ratio(ps: Prestress, ra_m: float) -> float:
    """kappa: the prestress's stiffness for the FMM shape w = (r - ra) sin(theta), over I2 Omega^2 / 2.

    ``I2 Omega^2 / 2`` is that shape's stiffness for hinged radial lines, each carrying
    its own centrifugal load to the hinge at ``ra_m`` (the FMM, eq. 1).
    """
    x = ps.x
    r = np.hypot(x[:, 0], x[:, 1])
    s = (r - ra_m) * x[:, 1] / r
    k = _stiffness_matrix(ps, s[None, :])[0, 0]
    ref = ps.spin_rad_s**2 * float(np.sum(ps.mass * r * (r - ra_m) * (x[:, 1] / r) ** 2))
    return float(k / ref)


@dataclass(frozen=True)
class SpinningSail:
    """A scenario's sail spinning steadily: its mesh, model, equilibrium and prestress."""

    mesh: Mesh
    model: Model
    x: np.ndarray  # (N, 3) equilibrium positions [m]
    prestress: Prestress


def spinning_sail(geom: SailGeometry, scenario: Scenario, spin_rate_hz: float) -> SpinningSail:
    """The mesh and model of ``scenario`` (resolution, panels, stiffness scales) for the sail
    ``geom``, at its relative equilibrium spinning at ``spin_rate_hz`` [Hz], with its prestress."""
    mesh = build_mesh(geom, scenario.resolution, split_quadrants=scenario.split_quadrants,
                      hub_grading=scenario.hub_grading)
    model = build_model(mesh, scenario)
    om = 2.0 * math.pi * spin_rate_hz
    x = relative_equilibrium(model, mesh.x0, om)
    return SpinningSail(mesh, model, x, prestress(model, x, om))


def _stiffness_matrix(ps: Prestress, shapes: np.ndarray) -> np.ndarray:
    ds = shapes[:, ps.spring_j] - shapes[:, ps.spring_i]
    st = shapes[:, ps.link_p]
    return (ds * ps.spring_t_over_l) @ ds.T + (st * ps.link_kz) @ st.T


@dataclass(frozen=True)
class OutOfPlaneModes:
    """Body-frame frequencies of the out-of-plane modes [multiples of the spin] and how much
    of each an initial transverse rate puts into wx [1: per unit initial wx]."""

    nu: np.ndarray  # (M,) increasing
    wx_response: np.ndarray  # (M,)

    def strongest(self, count: int = 3) -> np.ndarray:
        """The ``count`` frequencies with the largest wx response, in increasing order."""
        order = np.argsort(-self.wx_response)[:count]
        return np.sort(self.nu[order])


def modes_in_shapes(ps: Prestress, shapes: np.ndarray) -> OutOfPlaneModes:
    """Out-of-plane modes with the sail's heights restricted to ``shapes`` (K, N) [m per unit]."""
    x, m, om = ps.x, ps.mass, ps.spin_rad_s
    kq = _stiffness_matrix(ps, shapes)
    mq = (shapes * m) @ shapes.T
    cy = shapes @ (m * x[:, 1])
    cx = shapes @ (m * x[:, 0])
    ib = ps.body_inertia_kg_m2
    ix = ib[0] + float(np.sum(m * x[:, 1] ** 2))
    iy = ib[1] + float(np.sum(m * x[:, 0] ** 2))
    jz = ib[2] + float(np.sum(m * (x[:, 0] ** 2 + x[:, 1] ** 2)))
    k = shapes.shape[0]
    nd = 2 + k
    # Generalised velocities v = (wx, wy, q'), coordinates q: M v' + G v + F q = 0, q' = v[2:].
    mm = np.zeros((nd, nd))
    g = np.zeros((nd, nd))
    f = np.zeros((nd, k))
    mm[0, 0], mm[0, 2:], g[0, 1], f[0] = ix, cy, (jz - iy) * om, cy * om**2
    mm[1, 1], mm[1, 2:], g[1, 0], f[1] = iy, -cx, -(jz - ix) * om, -cx * om**2
    mm[2:, 0], mm[2:, 1], mm[2:, 2:] = cy, -cx, mq
    g[2:, 0], g[2:, 1] = cx * om, cy * om
    f[2:] = kq
    a = np.zeros((nd + k, nd + k))
    a[:nd, :nd] = -np.linalg.solve(mm, g)
    a[:nd, nd:] = -np.linalg.solve(mm, f)
    a[nd:, 2:nd] = np.eye(k)
    lam, vec = np.linalg.eig(a)
    z0 = np.zeros(nd + k)
    z0[0] = 1.0
    coef = np.linalg.solve(vec, z0)
    keep = lam.imag > 1e-9 * om
    nu = lam.imag[keep] / om
    resp = 2.0 * np.abs(coef[keep] * vec[0, keep])
    order = np.argsort(nu)
    return OutOfPlaneModes(nu[order], resp[order])


def out_of_plane_modes(ps: Prestress) -> OutOfPlaneModes:
    """The MPM's own small out-of-plane modes: every particle's height free."""
    return modes_in_shapes(ps, np.eye(ps.mass.size))


def radial_shapes(ps: Prestress, ra_m: float, count: int) -> np.ndarray:
    """(2 count, N) shapes g_k(r) sin(theta), -g_k(r) cos(theta), g_k = (r - ra)^k / (rb - ra)^(k-1), k = 1..count."""
    x = ps.x
    r = np.hypot(x[:, 0], x[:, 1])
    span = float(r.max() - ra_m)
    g = np.stack([(r - ra_m) * ((r - ra_m) / span) ** (k - 1) for k in range(1, count + 1)])
    return np.concatenate([g * (x[:, 1] / r), -g * (x[:, 0] / r)])


def prestressed_fmm(ps: Prestress, ra_m: float, shapes: int = 3) -> tuple[float, float, float]:
    """(B0, B1, B2) [multiples of the spin] of the FMM in ``shapes`` radial shapes with the prestress's stiffness.

    ``shapes = 1`` is the FMM's exact hinged-line form with flap stiffness kappa I2 Omega^2.
    """
    m = modes_in_shapes(ps, radial_shapes(ps, ra_m, shapes))
    return tuple(float(v) for v in m.nu[:3])


def fmm_cubic_with_flap_stiffness(q: float, nsc: float, a: float, flap_over_i2: float, kappa: float
                                  ) -> tuple[float, float, float]:
    """(B0, B1, B2) of the FMM cubic with the flap stiffness I2 Omega^2 of eqs. (1)-(2) times ``kappa``.

    ``(kappa - f nu^2)(c1 nu - c0) + g (nu - 1)^2 (nu + 1) = 0`` with f = Iflap/I2,
    c1 = 1 + a/2, c0 = Nsc - 1 + a/2, g = a q / 2 (sim/fmm.py for kappa = 1). Raises
    ValueError if two roots are complex (the flap is then too soft for a steady spin).
    """
    c1, c0, g = 1.0 + a / 2.0, nsc - 1.0 + a / 2.0, a * q / 2.0
    f = flap_over_i2
    coef = np.array([g - f * c1, f * c0 - g, kappa * c1 - g, g - kappa * c0])
    r = np.roots(coef)
    if np.max(np.abs(r.imag)) > 1e-9 * np.max(np.abs(r)):
        raise ValueError(f"kappa = {kappa:g}: the cubic has complex roots (no steady first-mode oscillation)")
    b = np.sort(np.abs(r.real))
    return float(b[0]), float(b[1]), float(b[2])
