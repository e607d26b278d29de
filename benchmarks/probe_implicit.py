"""Probe: implicit, adaptive time stepping of the MPM (TR-BDF2 in a frame that turns with the spin).

A prototype kept outside the package: it measures what an implicit integrator of the MPM
meets (``make bench-implicit-probe``), and it is where the next attempt starts. The
findings and what they mean for the design are in docs/decisions.md ("An implicit
integrator for the MPM"); the figures go to docs/performance.md.

RK-Gill (:mod:`sim.mpm.kernel`) is explicit: its step is bounded by the stiffest in-plane
spring, some ten thousand times shorter than the periods of the modes B0, B1 and B2. This
module takes steps set by accuracy on the motion that matters instead.

The scheme
----------
TR-BDF2 (Bank et al. 1985; Hosea and Shampine 1996): a trapezoidal stage to
``t + gamma h`` and a BDF2 stage to ``t + h``, ``gamma = 2 - sqrt(2)``. It is second
order and L-stable, so the in-plane and tether oscillations that a step of a tenth of a
second cannot follow are damped out instead of ringing or growing, while a mode of
angular frequency omega loses only about ``0.0037 (omega h)^4`` of its amplitude per step
(docs/decisions.md). Both stages solve with the same Newton matrix ``I - d h J``
(``d = gamma / 2``), so one sparse LU factorisation serves both and is kept over many
steps (modified Newton). It is a one-step method: a restart at every thruster force hold
costs nothing, where a multistep method (BDF) loses its order and step history there.

The step is chosen by an embedded third-order error estimate (quadrature weights on the
three stage derivatives), filtered through the Newton matrix as Hosea and Shampine do so
that the damped stiff components do not drive it, and measured in a weighted RMS norm with
tolerances per kind of component (:class:`Tolerances`).

The rotating frame
------------------
The state is integrated in a frame turning at the scenario's spin rate ``Omega0`` about
the inertial Z axis (positions and velocities of particles and body rotated and taken
relative to the frame; the attitude quaternion relative to it; body rates unchanged, they
are in the body frame). In that frame the steadily spinning sail is nearly at rest: the
spin is not an oscillation that the scheme's damping would wear down, and the Jacobian
stays valid for many steps instead of turning with the sail. The fictitious forces are
linear in the state: Coriolis ``-2 Omega0 x v`` and centrifugal ``-Omega0 x (Omega0 x x)``.
Spring forces and their damping depend only on relative positions and on the stretch rate,
which is the same in both frames.

The Jacobian
------------
``J = df/dy`` is the analytic tangent of the springs (eq. 16: stiffness along the spring,
prestress across it, damping along it) and the frame's constant terms, assembled
in compiled code, plus the columns of the tethers' particles and of the body's 13 entries,
taken by finite differences of the tether-and-body part of ``f`` alone (cheap: it is the
few tethers, not the membrane).
"""

from __future__ import annotations

import math
from pathlib import Path
from dataclasses import dataclass, field, fields

import numba as nb
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from spinsail.sim.mpm.forces import Model

CONFIG = Path(__file__).resolve().parents[1] / "sim" / "configs" / "ikaros.toml"

GAMMA = 2.0 - math.sqrt(2.0)
D = GAMMA / 2.0  # the diagonal coefficient of both stages: (1 - gamma) / (2 - gamma) = gamma / 2
BDF2_YG = 1.0 / (GAMMA * (2.0 - GAMMA))  # second stage: y1 = BDF2_YG y_g - BDF2_YN y_n + d h f1
BDF2_YN = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
# The solution's weights on (f_n, f_g, f_1) are ((1 - d) / 2, (1 - d) / 2, d); a third-order
# quadrature on the nodes (0, gamma, 1) has the weights below; their difference estimates the error.
_B2_HAT = 1.0 / (6.0 * GAMMA * (1.0 - GAMMA))
_B3_HAT = 0.5 - GAMMA * _B2_HAT
_B1_HAT = 1.0 - _B2_HAT - _B3_HAT
ERR_WEIGHTS = (_B1_HAT - (1.0 - D) / 2.0, _B2_HAT - (1.0 - D) / 2.0, _B3_HAT - D)

NEWTON_MAX_ITER = 10
# Newton stops when the update's weighted RMS norm (tolerance units, see Tolerances) is below
# this: a fraction of the error allowed per step, so that the iteration's error stays well
# inside the truncation error the step controller accepts.
NEWTON_TOL = 0.05
# A contraction rate above this makes the iteration too slow: the Jacobian is refreshed
# (or, if fresh, the step is cut).
NEWTON_SLOW_RATE = 0.5
# Step size controller: h_new = h * clip(SAFETY err^(-1/3), MIN_FACTOR, MAX_FACTOR).
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 4.0
# The Newton matrix depends on h: a change of h by less than this factor keeps the old step
# (and the factorisation) rather than refactoring for a small gain.
H_KEEP = 1.25
MIN_STEP_S = 1e-7
# The strain within which a compressed spring counts as taut in the Jacobian (see _membrane_jacobian).
KINK_BAND = 0.0
# Springs whose branch differs from the Jacobian's are corrected by a low-rank (Woodbury) update of
# the factorisation; beyond this many, the Jacobian is rebuilt instead.
MAX_CORRECTIONS = 80
# Newton-Krylov (NewtonKrylov): GMRES iterations before a stage fails, the linear residual
# GMRES stops at (a fraction of the Newton residual), the growth of a Newton update taken as
# divergence, and the size of the difference step of J v relative to the state's scale.
GMRES_MAX_ITER = 30
GMRES_FORCING = 0.1
NK_DIVERGENCE = 2.0
FD_RELATIVE_STEP = 1e-7


@dataclass(frozen=True)
class Tolerances:
    """Error tolerances per kind of component: ``atol + rtol |y|`` is one unit of error.

    In the turning frame the sail lies nearly in the X-Y plane. Its in-plane motion
    (particles' X and Y) carries the stiff membrane and tether oscillations, which the scheme
    damps and which do not enter the modes compared: their tolerances are loose, so that they
    do not set the step. The out-of-plane motion (Z), which carries B0, B1 and B2, and the
    body, whose rates the telemetry records, are held tightly.
    """

    rtol: float = 1e-6
    in_plane_position_m: float = 1e-3
    in_plane_velocity_m_s: float = 1e-2
    out_of_plane_position_m: float = 1e-5
    out_of_plane_velocity_m_s: float = 1e-5
    body_position_m: float = 1e-5
    body_velocity_m_s: float = 1e-5
    quaternion: float = 1e-8
    rate_rad_s: float = 1e-8

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"Tolerances.{f.name}: must be a finite number > 0; got {value!r}")

    def absolute(self, n: int) -> np.ndarray:
        """The absolute tolerance of every entry of a state of ``n`` particles."""
        atol = np.empty(6 * n + 13)
        atol[0:3 * n] = np.tile([self.in_plane_position_m, self.in_plane_position_m, self.out_of_plane_position_m], n)
        atol[3 * n:6 * n] = np.tile([self.in_plane_velocity_m_s, self.in_plane_velocity_m_s,
                                     self.out_of_plane_velocity_m_s], n)
        atol[6 * n:6 * n + 3] = self.body_position_m
        atol[6 * n + 3:6 * n + 6] = self.body_velocity_m_s
        atol[6 * n + 6:6 * n + 10] = self.quaternion
        atol[6 * n + 10:] = self.rate_rad_s
        return atol

    def relative(self, n: int) -> np.ndarray:
        """The relative tolerance of every entry: none on the in-plane motion (its atol is loose enough)."""
        rtol = np.full(6 * n + 13, self.rtol)
        rtol[0:6 * n].reshape(-1, 3)[:, :2] = 0.0
        return rtol


@dataclass
class Stats:
    """Counts of what the integrator did (diagnostics and benchmarks)."""

    steps: int = 0
    rejected: int = 0
    rhs: int = 0
    jacobians: int = 0
    factorizations: int = 0
    newton_iterations: int = 0
    h_min_s: float = math.inf
    h_max_s: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {"steps": self.steps, "rejected": self.rejected, "rhs": self.rhs, "jacobians": self.jacobians,
                "factorizations": self.factorizations, "newton_iterations": self.newton_iterations,
                "h_min_s": self.h_min_s if self.steps else math.nan,
                "h_max_s": self.h_max_s if self.steps else math.nan}


class StepFailed(RuntimeError):
    """Newton's method did not converge even at the smallest step; ``t`` is the last good time [s]."""

    def __init__(self, t: float, why: str):
        super().__init__(f"the implicit integrator failed after t = {t:.6g} s: {why}")
        self.t = t


# ---- the rotating frame ----------------------------------------------------------------


def _rot_z(v: np.ndarray, angle: float) -> np.ndarray:
    """Rows of ``v`` (..., 3) turned by ``angle`` [rad] about Z."""
    c, s = math.cos(angle), math.sin(angle)
    out = np.array(v, dtype=np.float64, copy=True)
    out[..., 0] = c * v[..., 0] - s * v[..., 1]
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    return out


def _quat_z(angle: float) -> np.ndarray:
    return np.array([math.cos(0.5 * angle), 0.0, 0.0, math.sin(0.5 * angle)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def to_frame(y: np.ndarray, n: int, omega0: float, angle: float) -> np.ndarray:
    """The inertial state ``y`` seen from the frame turned by ``angle`` [rad] and turning at ``omega0`` [rad/s]."""
    out = np.empty_like(y)
    w = np.array([0.0, 0.0, omega0])
    for lo, vlo, k in ((0, 3 * n, n), (6 * n, 6 * n + 3, 1)):
        x = _rot_z(y[lo:lo + 3 * k].reshape(k, 3), -angle)
        v = _rot_z(y[vlo:vlo + 3 * k].reshape(k, 3), -angle) - np.cross(w, x)
        out[lo:lo + 3 * k] = x.ravel()
        out[vlo:vlo + 3 * k] = v.ravel()
    out[6 * n + 6:6 * n + 10] = _quat_mul(_quat_z(-angle), y[6 * n + 6:6 * n + 10])
    out[6 * n + 10:] = y[6 * n + 10:]
    return out


def from_frame(u: np.ndarray, n: int, omega0: float, angle: float) -> np.ndarray:
    """The inverse of :func:`to_frame`."""
    out = np.empty_like(u)
    w = np.array([0.0, 0.0, omega0])
    for lo, vlo, k in ((0, 3 * n, n), (6 * n, 6 * n + 3, 1)):
        x = u[lo:lo + 3 * k].reshape(k, 3)
        v = u[vlo:vlo + 3 * k].reshape(k, 3) + np.cross(w, x)
        out[lo:lo + 3 * k] = _rot_z(x, angle).ravel()
        out[vlo:vlo + 3 * k] = _rot_z(v, angle).ravel()
    out[6 * n + 6:6 * n + 10] = _quat_mul(_quat_z(angle), u[6 * n + 6:6 * n + 10])
    out[6 * n + 10:] = u[6 * n + 10:]
    return out


# ---- compiled right-hand side and Jacobian ------------------------------------------------


@nb.njit(cache=True, error_model="numpy")
def _membrane(u, n, si, sj, sprm, inv_m, w0, ef, out, branch, frozen):
    """Particle rows of f without the tethers: x' = v; v' = springs, external force and the
    frame's fictitious forces. ``ef`` (n, 3) is the external force in the frame [N]."""
    for p in range(n):
        for c in range(3):
            out[3 * p + c] = u[3 * n + 3 * p + c]
    acc = np.zeros((n, 3))
    for p in range(n):
        acc[p, 0] = ef[p, 0]
        acc[p, 1] = ef[p, 1]
        acc[p, 2] = ef[p, 2]
    for s in range(si.size):
        i = si[s]
        j = sj[s]
        dx = u[3 * j] - u[3 * i]
        dy = u[3 * j + 1] - u[3 * i + 1]
        dz = u[3 * j + 2] - u[3 * i + 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        ex = dx / length
        ey = dy / length
        ez = dz / length
        o = 3 * n
        ldot = (ex * (u[o + 3 * j] - u[o + 3 * i]) + ey * (u[o + 3 * j + 1] - u[o + 3 * i + 1])
                + ez * (u[o + 3 * j + 2] - u[o + 3 * i + 2]))
        ext = length - sprm[s, 0]
        if not frozen:
            branch[s] = 0 if ext >= 0.0 else 1
        k = sprm[s, 1 + branch[s]]  # eq. (16): tension or compression
        t = k * ext + sprm[s, 3] * ldot
        acc[i, 0] += t * ex
        acc[i, 1] += t * ey
        acc[i, 2] += t * ez
        acc[j, 0] -= t * ex
        acc[j, 1] -= t * ey
        acc[j, 2] -= t * ez
    w2 = w0 * w0
    for p in range(n):
        o = 3 * n + 3 * p
        out[o] = acc[p, 0] * inv_m[p] + w2 * u[3 * p] + 2.0 * w0 * u[o + 1]
        out[o + 1] = acc[p, 1] * inv_m[p] + w2 * u[3 * p + 1] - 2.0 * w0 * u[o]
        out[o + 2] = acc[p, 2] * inv_m[p]


@nb.njit(cache=True, error_model="numpy")
def _tethers_and_body(u, n, lp, la, lprm, inv_m, body_mass, inertia, w0, eb, et, out, branch, frozen):
    """What the tethers add to their particles' accelerations (added to ``out``), and the body's
    13 rows of f (written), in the frame. ``eb`` is the external force on the body in the frame
    [N], ``et`` the external torque [N m, body frame]."""
    o = 6 * n
    qw, qx, qy, qz = u[o + 6], u[o + 7], u[o + 8], u[o + 9]
    qn = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    aw, ax_, ay_, az_ = qw * qn, qx * qn, qy * qn, qz * qn
    c00 = 1 - 2 * (ay_ * ay_ + az_ * az_)
    c01 = 2 * (ax_ * ay_ - aw * az_)
    c02 = 2 * (ax_ * az_ + aw * ay_)
    c10 = 2 * (ax_ * ay_ + aw * az_)
    c11 = 1 - 2 * (ax_ * ax_ + az_ * az_)
    c12 = 2 * (ay_ * az_ - aw * ax_)
    c20 = 2 * (ax_ * az_ - aw * ay_)
    c21 = 2 * (ay_ * az_ + aw * ax_)
    c22 = 1 - 2 * (ax_ * ax_ + ay_ * ay_)
    wx, wy, wz = u[o + 10], u[o + 11], u[o + 12]
    rx, ry, rz = u[o], u[o + 1], u[o + 2]
    vbx, vby, vbz = u[o + 3], u[o + 4], u[o + 5]
    fbx, fby, fbz = eb[0], eb[1], eb[2]
    tbx, tby, tbz = et[0], et[1], et[2]
    for m in range(lp.size):
        p = lp[m]
        bx, by, bz = la[m, 0], la[m, 1], la[m, 2]
        # The attachment point in the frame, and its velocity there: V + C (w x a) - Omega0 x (C a).
        gx = c00 * bx + c01 * by + c02 * bz
        gy = c10 * bx + c11 * by + c12 * bz
        gz = c20 * bx + c21 * by + c22 * bz
        ux = wy * bz - wz * by
        uy = wz * bx - wx * bz
        uz = wx * by - wy * bx
        vax = vbx + c00 * ux + c01 * uy + c02 * uz + w0 * gy
        vay = vby + c10 * ux + c11 * uy + c12 * uz - w0 * gx
        vaz = vbz + c20 * ux + c21 * uy + c22 * uz
        dx = rx + gx - u[3 * p]
        dy = ry + gy - u[3 * p + 1]
        dz = rz + gz - u[3 * p + 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        ex = dx / length
        ey = dy / length
        ez = dz / length
        q = 3 * n + 3 * p
        ldot = ex * (vax - u[q]) + ey * (vay - u[q + 1]) + ez * (vaz - u[q + 2])
        ext = length - lprm[m, 0]
        if not frozen:
            branch[m] = 0 if ext >= 0.0 else 1
        k = lprm[m, 1 + branch[m]]
        t = k * ext + lprm[m, 3] * ldot
        flx = t * ex
        fly = t * ey
        flz = t * ez
        out[q] += flx * inv_m[p]
        out[q + 1] += fly * inv_m[p]
        out[q + 2] += flz * inv_m[p]
        fbx -= flx
        fby -= fly
        fbz -= flz
        # Torque in the body frame: a x (C^T f_body), f_body = -f_link.
        hx = -(c00 * flx + c10 * fly + c20 * flz)
        hy = -(c01 * flx + c11 * fly + c21 * flz)
        hz = -(c02 * flx + c12 * fly + c22 * flz)
        tbx += by * hz - bz * hy
        tby += bz * hx - bx * hz
        tbz += bx * hy - by * hx
    w2 = w0 * w0
    out[o] = vbx
    out[o + 1] = vby
    out[o + 2] = vbz
    out[o + 3] = fbx / body_mass + w2 * rx + 2.0 * w0 * vby
    out[o + 4] = fby / body_mass + w2 * ry - 2.0 * w0 * vbx
    out[o + 5] = fbz / body_mass
    # q' = q (0, w) / 2 - (0, Omega0 z) q / 2: the body's turn less the frame's.
    out[o + 6] = 0.5 * (-qx * wx - qy * wy - qz * wz) + 0.5 * w0 * qz
    out[o + 7] = 0.5 * (qw * wx + qy * wz - qz * wy) + 0.5 * w0 * qy
    out[o + 8] = 0.5 * (qw * wy + qz * wx - qx * wz) - 0.5 * w0 * qx
    out[o + 9] = 0.5 * (qw * wz + qx * wy - qy * wx) - 0.5 * w0 * qw
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    out[o + 10] = (tbx - (wy * iz * wz - wz * iy * wy)) / ix  # Euler: I w' = tau - w x (I w)
    out[o + 11] = (tby - (wz * ix * wx - wx * iz * wz)) / iy
    out[o + 12] = (tbz - (wx * iy * wy - wy * ix * wx)) / iz


@nb.njit(cache=True, error_model="numpy")
def _rhs(u, n, si, sj, sprm, lp, la, lprm, inv_m, body_mass, inertia, w0, ef, eb, et, out, sbranch, lbranch,
         frozen):
    _membrane(u, n, si, sj, sprm, inv_m, w0, ef, out, sbranch, frozen)
    _tethers_and_body(u, n, lp, la, lprm, inv_m, body_mass, inertia, w0, eb, et, out, lbranch, frozen)


@nb.njit(cache=True, error_model="numpy")
def _membrane_jacobian(u, n, si, sj, sprm, inv_m, w0, rows, cols, vals, band):
    """COO triplets of d(membrane rows of f)/du: x' = v, the springs' tangent, the frame's terms."""
    e = 0
    for r in range(3 * n):
        rows[e] = r
        cols[e] = 3 * n + r
        vals[e] = 1.0
        e += 1
    for p in range(n):  # centrifugal and Coriolis
        o = 3 * n + 3 * p
        rows[e] = o
        cols[e] = 3 * p
        vals[e] = w0 * w0
        rows[e + 1] = o + 1
        cols[e + 1] = 3 * p + 1
        vals[e + 1] = w0 * w0
        rows[e + 2] = o
        cols[e + 2] = o + 1
        vals[e + 2] = 2.0 * w0
        rows[e + 3] = o + 1
        cols[e + 3] = o
        vals[e + 3] = -2.0 * w0
        e += 4
    a = np.empty((3, 3))
    b = np.empty((3, 3))
    for s in range(si.size):
        i = si[s]
        j = sj[s]
        d0 = u[3 * j] - u[3 * i]
        d1 = u[3 * j + 1] - u[3 * i + 1]
        d2 = u[3 * j + 2] - u[3 * i + 2]
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        ev = (d0 / length, d1 / length, d2 / length)
        o = 3 * n
        dv = (u[o + 3 * j] - u[o + 3 * i], u[o + 3 * j + 1] - u[o + 3 * i + 1], u[o + 3 * j + 2] - u[o + 3 * i + 2])
        ldot = ev[0] * dv[0] + ev[1] * dv[1] + ev[2] * dv[2]
        ext = length - sprm[s, 0]
        # Within ``band`` (a strain) of its kink a compressed spring counts as taut: if it goes
        # into tension during the step, the Newton matrix is then not too soft along it.
        k = sprm[s, 1] if ext >= -band * sprm[s, 0] else sprm[s, 2]
        c = sprm[s, 3]
        t = k * ext + c * ldot
        # dv across the spring: (I - e e^T) dv / L, the rate at which e turns.
        perp = (dv[0] - ldot * ev[0], dv[1] - ldot * ev[1], dv[2] - ldot * ev[2])
        for r in range(3):
            for q in range(3):
                eye = 1.0 if r == q else 0.0
                # d(force on i)/d(x_j) = e (k e + c perp / L)^T + t (I - e e^T) / L
                a[r, q] = ev[r] * (k * ev[q] + c * perp[q] / length) + t * (eye - ev[r] * ev[q]) / length
                b[r, q] = c * ev[r] * ev[q]  # d(force on i)/d(v_j)
        for end in range(2):
            p = i if end == 0 else j
            sign = 1.0 if end == 0 else -1.0  # force on j is minus that on i
            for other in range(2):
                q_ = j if other == 0 else i
                sgn = sign if other == 0 else -sign
                for r in range(3):
                    for q in range(3):
                        rows[e] = 3 * n + 3 * p + r
                        cols[e] = 3 * q_ + q
                        vals[e] = sgn * a[r, q] * inv_m[p]
                        rows[e + 1] = 3 * n + 3 * p + r
                        cols[e + 1] = 3 * n + 3 * q_ + q
                        vals[e + 1] = sgn * b[r, q] * inv_m[p]
                        e += 2
    return e


@nb.njit(cache=True, error_model="numpy")
def _tethers_and_body_jacobian(u, n, lp, la, lprm, inv_m, body_mass, inertia, w0, eb, et, cols, rows):
    """d(tether-and-body part of f)/du at the columns ``cols`` and rows ``rows``, by forward
    differences (a dense block)."""
    size = u.size
    base = np.zeros(size)
    # Every tether taut in the Jacobian: a tether that goes slack in the step then makes the
    # Newton matrix too stiff along it (the iteration still contracts), never too soft (it would
    # overshoot across the kink and back, without converging).
    branch = np.zeros(lp.size, dtype=np.int64)
    _tethers_and_body(u, n, lp, la, lprm, inv_m, body_mass, inertia, w0, eb, et, base, branch, True)
    block = np.empty((rows.size, cols.size))
    work = u.copy()
    pert = np.zeros(size)
    for k in range(cols.size):
        c = cols[k]
        h = 1.5e-8 * max(abs(u[c]), 1.0)
        work[c] = u[c] + h
        for r in range(rows.size):
            pert[rows[r]] = 0.0
        _tethers_and_body(work, n, lp, la, lprm, inv_m, body_mass, inertia, w0, eb, et, pert, branch, True)
        work[c] = u[c]
        for r in range(rows.size):
            block[r, k] = (pert[rows[r]] - base[rows[r]]) / h
    return block


# ---- the integrator ----------------------------------------------------------------------


class _TooManyFlips(Exception):
    """More springs are on another branch than the Jacobian's than a low-rank update should carry."""


@dataclass
class _Factor:
    h: float
    lu: object
    fresh: bool  # the Jacobian was computed at the current step's start


@dataclass
class TRBDF2:
    """TR-BDF2 for one MPM model in the frame turning at ``omega0`` [rad/s] about Z.

    :meth:`advance` takes an inertial state and returns the inertial state ``span`` seconds
    later, with external forces held over the span (the same interface as RK-Gill's
    :func:`sim.mpm.kernel.advance`). Step sizes, the Jacobian and its factorisation carry
    over from one call to the next.
    """

    model: Model
    omega0: float
    tolerances: Tolerances = field(default_factory=Tolerances)
    h_max_s: float = math.inf
    stats: Stats = field(default_factory=Stats)

    def __post_init__(self):
        m = self.model
        n = self.n = m.n_particles
        self._si = np.ascontiguousarray(m.spring_i)
        self._sj = np.ascontiguousarray(m.spring_j)
        self._sprm = np.ascontiguousarray(np.stack([m.spring_l0, m.spring_k, m.spring_alpha * m.spring_k,
                                                    m.spring_c], axis=1))
        self._lp = np.ascontiguousarray(m.link_p)
        self._la = np.ascontiguousarray(m.link_attach_b.reshape(-1, 3))
        self._lprm = np.ascontiguousarray(np.stack([m.link_l0, m.link_k, m.link_alpha * m.link_k, m.link_c],
                                                   axis=1).reshape(-1, 4))
        self._inv_m = 1.0 / m.mass
        self._inertia = np.ascontiguousarray(m.body_inertia_kg_m2, dtype=np.float64)
        size = m.state_size
        tethered = np.unique(self._lp)
        body = np.arange(6 * n, size)
        self._fd_cols = np.concatenate([(3 * tethered[:, None] + np.arange(3)).ravel(),
                                        (3 * n + 3 * tethered[:, None] + np.arange(3)).ravel(), body])
        self._fd_rows = np.concatenate([(3 * n + 3 * tethered[:, None] + np.arange(3)).ravel(), body])
        self._nnz = 3 * n + 4 * n + 72 * self._si.size
        self._atol = self.tolerances.absolute(n)
        self._rtol = self.tolerances.relative(n)
        self._sbranch = np.zeros(self._si.size, dtype=np.int64)
        self._lbranch = np.zeros(self._lp.size, dtype=np.int64)
        self._h = None
        self._factor: _Factor | None = None
        self._jac = None

    # -- pieces --

    def _f(self, u, ef, eb, et, frozen: bool = False) -> np.ndarray:
        """f(u); each spring's and tether's branch of eq. (16) (tension or compression) is taken
        from u and recorded, or, if ``frozen``, the recorded one is used."""
        out = np.empty_like(u)
        _rhs(u, self.n, self._si, self._sj, self._sprm, self._lp, self._la, self._lprm, self._inv_m,
             self.model.body_mass_kg, self._inertia, self.omega0, ef, eb, et, out, self._sbranch, self._lbranch,
             frozen)
        self.stats.rhs += 1
        return out

    def _jacobian(self, u, eb, et) -> sp.csc_matrix:
        n, size = self.n, u.size
        self._f(u, np.zeros((n, 3)), eb, et)  # records every spring's branch at u
        self._jac_branch = self._sbranch.copy()
        self._jac_u = u.copy()
        self._corr = {}
        rows = np.empty(self._nnz, dtype=np.int64)
        cols = np.empty(self._nnz, dtype=np.int64)
        vals = np.empty(self._nnz)
        used = _membrane_jacobian(u, n, self._si, self._sj, self._sprm, self._inv_m, self.omega0, rows, cols, vals,
                                  KINK_BAND)
        block = _tethers_and_body_jacobian(u, n, self._lp, self._la, self._lprm, self._inv_m,
                                           self.model.body_mass_kg, self._inertia, self.omega0, eb, et,
                                           self._fd_cols, self._fd_rows)
        br = np.repeat(self._fd_rows, self._fd_cols.size)
        bc = np.tile(self._fd_cols, self._fd_rows.size)
        keep = block.ravel() != 0.0
        jac = sp.csc_matrix((np.concatenate([vals[:used], block.ravel()[keep]]),
                             (np.concatenate([rows[:used], br[keep]]), np.concatenate([cols[:used], bc[keep]]))),
                            shape=(size, size))
        self.stats.jacobians += 1
        return jac

    def _factorize(self, h: float, fresh: bool) -> _Factor:
        size = self._jac.shape[0]
        w = (sp.identity(size, format="csc") - (D * h) * self._jac).tocsc()
        self.stats.factorizations += 1
        # No pivoting, a symmetric ordering: the matrix is I minus a small multiple of a Jacobian
        # whose stiffness blocks are nearly symmetric, so the diagonal is a safe pivot and the
        # factors stay far sparser than with column pivoting.
        lu = spla.splu(w, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self._corr = {}
        self._flipped = np.zeros(0, dtype=np.int64)
        return _Factor(h, lu, fresh)

    def _spring_correction(self, s: int):
        """(u_s, g_s): the change of J when spring s is on the other branch than in the Jacobian,
        d(acceleration)/dx = u_s g_s^T (g_s: the stretch's gradient), and W^-1 u_s."""
        n = self.n
        i, j = int(self._si[s]), int(self._sj[s])
        x = self._jac_u
        e = x[3 * j:3 * j + 3] - x[3 * i:3 * i + 3]
        e = e / np.linalg.norm(e)
        dk = self._sprm[s, 1 + self._sbranch[s]] - self._sprm[s, 1 + self._jac_branch[s]]
        rows = np.concatenate([3 * n + 3 * i + np.arange(3), 3 * n + 3 * j + np.arange(3)])
        uvals = np.concatenate([dk * e * self._inv_m[i], -dk * e * self._inv_m[j]])
        gcols = np.concatenate([3 * i + np.arange(3), 3 * j + np.arange(3)])
        gvals = np.concatenate([-e, e])
        full = np.zeros(self._jac.shape[0])
        full[rows] = uvals
        return gcols, gvals, self._factor.lu.solve(full)

    def _solve(self, r: np.ndarray) -> np.ndarray:
        """W^-1 r for the current branches: the factorisation, corrected (Woodbury) for the springs
        whose branch differs from the Jacobian's."""
        x0 = self._factor.lu.solve(r)
        flipped = np.flatnonzero(self._sbranch != self._jac_branch)
        if flipped.size == 0:
            return x0
        if flipped.size > MAX_CORRECTIONS:
            raise _TooManyFlips
        key = tuple(flipped.tolist()) + tuple(self._sbranch[flipped].tolist())
        if key != getattr(self, "_corr_key", None):
            parts = [self._corr.get((int(s), int(self._sbranch[s]))) for s in flipped]
            for k, s in enumerate(flipped):
                if parts[k] is None:
                    parts[k] = self._corr[(int(s), int(self._sbranch[s]))] = self._spring_correction(int(s))
            z = np.stack([p[2] for p in parts], axis=1)
            gtz = np.stack([z[p[0]].T @ p[1] for p in parts], axis=0)  # (m, m): g_k^T Z
            a = D * self._factor.h
            self._corr_key = key
            self._corr_z = z
            self._corr_parts = parts
            self._corr_small = np.linalg.inv(np.eye(flipped.size) / a - gtz)
        gx = np.array([x0[p[0]] @ p[1] for p in self._corr_parts])
        return x0 + self._corr_z @ (self._corr_small @ gx)

    def _norm(self, v: np.ndarray, u: np.ndarray) -> float:
        return float(np.sqrt(np.mean((v / (self._atol + self._rtol * np.abs(u))) ** 2)))

    def _newton(self, z, rhs_const, coef, t_ext, u_scale):
        """Solve z = rhs_const + coef f(z) from the guess z; None if it does not converge.

        Eq. (16) has a kink where a spring goes from tension to compression, and a wrinkled
        membrane has many springs near it: Newton's method that re-evaluates every branch at
        every iterate jumps back and forth across the kinks without converging. So each
        spring's and tether's branch is taken at the guess and held while the (then smooth)
        equations are solved. A spring that crosses its kink within the step has the wrong
        stiffness for part of it; the error estimate, made from the derivatives with the
        true branches at the stage solutions, sees that and shortens the step if it matters.
        """
        prev = None
        for k in range(NEWTON_MAX_ITER):
            fz = self._f(z, *t_ext)
            delta = self._solve(rhs_const + coef * fz - z)
            self.stats.newton_iterations += 1
            size = self._norm(delta, u_scale)
            if not math.isfinite(size):
                return None
            z = z + delta
            if size < NEWTON_TOL:
                return z
            if prev is not None and size > NEWTON_SLOW_RATE * prev:
                return None
            prev = size
        return None

    def _try_step(self, u, f0, h, ext_at):
        """One TR-BDF2 step from u (f0 = f(u)); (u1, f1, err) or None if Newton failed."""
        c = D * h
        ext_g = ext_at(GAMMA * h)
        stage = self._newton(u + GAMMA * h * f0, u + c * f0, c, ext_g, u)
        if stage is None:
            return None
        ug = stage
        fg = self._f(ug, *ext_g)
        ext_1 = ext_at(h)
        const = BDF2_YG * ug - BDF2_YN * u
        stage = self._newton(u + (ug - u) / GAMMA, const, c, ext_1, u)
        if stage is None:
            return None
        u1 = stage
        f1 = self._f(u1, *ext_1)
        est = h * (ERR_WEIGHTS[0] * f0 + ERR_WEIGHTS[1] * fg + ERR_WEIGHTS[2] * f1)
        err = self._norm(self._solve(est), u)
        return u1, f1, err

    def advance(self, y: np.ndarray, t0: float, span: float, ext_f=None, ext_body_f=None,
                ext_body_torque_b=None) -> np.ndarray:
        """The inertial state ``span`` [s] after ``y`` at time ``t0`` [s], external loads held:
        ``ext_f`` (N, 3) [N] and ``ext_body_f`` (3,) [N] inertial, ``ext_body_torque_b`` (3,) [N m] body frame."""
        n = self.n
        w0 = self.omega0
        ef_in = np.zeros((n, 3)) if ext_f is None else np.asarray(ext_f, dtype=np.float64).reshape(n, 3)
        eb_in = np.zeros(3) if ext_body_f is None else np.asarray(ext_body_f, dtype=np.float64)
        et = np.zeros(3) if ext_body_torque_b is None else np.ascontiguousarray(ext_body_torque_b, dtype=np.float64)
        loaded = ext_f is not None or ext_body_f is not None

        def ext_at(dt_from_start):  # loads fixed in inertial space turn backwards in the frame
            angle = -w0 * (t0 + dt_from_start)
            if not loaded:
                return ef_in, eb_in, et
            return np.ascontiguousarray(_rot_z(ef_in, angle)), _rot_z(eb_in, angle), et

        u = to_frame(np.asarray(y, dtype=np.float64), n, w0, w0 * t0)
        t = 0.0
        h = min(self._h or span, self.h_max_s, span)
        f0 = self._f(u, *ext_at(0.0))
        while t < span * (1 - 1e-12):
            # Steps of equal length to the end of the span: no short landing step, no refactorisation.
            h_try = (span - t) / math.ceil((span - t) / h - 1e-9)
            if self._jac is None:
                self._jac = self._jacobian(u, *ext_at(t)[1:])
                self._factor = self._factorize(h_try, True)
            elif not math.isclose(self._factor.h, h_try, rel_tol=1e-12):
                self._factor = self._factorize(h_try, self._factor.fresh)

            def shifted(dt, base=t):
                return ext_at(base + dt)
            try:
                result = self._try_step(u, f0, h_try, shifted)
            except _TooManyFlips:
                self._jac = self._jacobian(u, *ext_at(t)[1:])
                self._factor = self._factorize(h_try, True)
                continue
            if result is None:  # Newton failed: a fresh Jacobian first, then a shorter step
                self.stats.rejected += 1
                if not self._factor.fresh:
                    self._jac = self._jacobian(u, *ext_at(t)[1:])
                    self._factor = self._factorize(h_try, True)
                    continue
                h = h_try * 0.25
                if h < MIN_STEP_S:
                    raise StepFailed(t0 + t, "Newton's method does not converge at the smallest step")
                continue
            u1, f1, err = result
            if err > 1.0:
                self.stats.rejected += 1
                h = h_try * max(MIN_FACTOR, SAFETY * err ** (-1.0 / 3.0))
                if h < MIN_STEP_S:
                    raise StepFailed(t0 + t, "the error test fails at the smallest step")
                continue
            q = u1[6 * n + 6:6 * n + 10]
            u1[6 * n + 6:6 * n + 10] = q / math.sqrt(float(q @ q))
            u, f0, t = u1, f1, t + h_try
            self._factor.fresh = False
            st = self.stats
            st.steps += 1
            st.h_min_s = min(st.h_min_s, h_try)
            st.h_max_s = max(st.h_max_s, h_try)
            grow = min(MAX_FACTOR, SAFETY * err ** (-1.0 / 3.0)) if err > 0 else MAX_FACTOR
            proposal = min(h_try * grow, self.h_max_s)
            if proposal < h / H_KEEP or proposal > H_KEEP * h:
                h = proposal
        self._h = h
        return from_frame(u, n, w0, w0 * (t0 + span))


class NewtonKrylov(TRBDF2):
    """TR-BDF2 whose stages are solved by Newton-Krylov: GMRES on the true Newton matrix.

    The product of ``I - c J(z)`` with a vector is a forward difference of f at the current
    iterate, so every spring's branch of eq. (16) and every spring's direction is the current
    one; the stale LU factorisation of the Newton matrix only preconditions (on the right).
    GMRES works in the tolerance-weighted norm and stops when the linear residual is
    ``GMRES_FORCING`` of the Newton residual (inexact Newton). A Newton iteration whose update
    grows more than ``NK_DIVERGENCE`` times, or GMRES that does not converge in
    ``GMRES_MAX_ITER`` iterations, fails the stage, and :meth:`TRBDF2.advance` refreshes the
    Jacobian or cuts the step. ``failures`` counts the two kinds.
    """

    def __post_init__(self):
        super().__post_init__()
        self.gmres_iterations = 0
        self.failures = {"gmres": 0, "newton": 0}

    def _solve(self, r: np.ndarray) -> np.ndarray:  # the error filter: the preconditioner alone
        return self._factor.lu.solve(r)

    def _newton(self, z, rhs_const, coef, t_ext, u_scale):
        weights = 1.0 / (self._atol + self._rtol * np.abs(u_scale))
        prev = None
        for _ in range(NEWTON_MAX_ITER):
            fz = self._f(z, *t_ext)
            delta = self._gmres(z, fz, rhs_const + coef * fz - z, coef, t_ext, weights)
            self.stats.newton_iterations += 1
            if delta is None:
                self.failures["gmres"] += 1
                return None
            size = float(np.sqrt(np.mean((delta * weights) ** 2)))
            if not math.isfinite(size):
                return None
            z = z + delta
            if size < NEWTON_TOL:
                return z
            if prev is not None and size > NK_DIVERGENCE * prev:
                self.failures["newton"] += 1
                return None
            prev = size
        self.failures["newton"] += 1
        return None

    def _gmres(self, z, fz, residual, coef, t_ext, weights):
        """d with ``(I - coef J(z)) d = residual`` to the forcing term, or None (right-preconditioned
        GMRES without restarts, in the weighted variables ``weights * d``)."""
        lu = self._factor.lu
        scale = np.abs(z) + 1.0 / weights

        def newton_matrix_times(v):
            eps = FD_RELATIVE_STEP / float(np.max(np.abs(v) / scale))
            return v - coef * (self._f(z + eps * v, *t_ext) - fz) / eps

        b = residual * weights
        beta = float(np.linalg.norm(b))
        if beta == 0.0:
            return np.zeros_like(residual)
        basis = np.empty((GMRES_MAX_ITER + 1, b.size))
        directions = np.empty((GMRES_MAX_ITER, b.size))
        hess = np.zeros((GMRES_MAX_ITER + 1, GMRES_MAX_ITER))
        basis[0] = b / beta
        for j in range(GMRES_MAX_ITER):
            directions[j] = lu.solve(basis[j] / weights)
            w = newton_matrix_times(directions[j]) * weights
            for i in range(j + 1):  # modified Gram-Schmidt
                hess[i, j] = w @ basis[i]
                w -= hess[i, j] * basis[i]
            hess[j + 1, j] = np.linalg.norm(w)
            self.gmres_iterations += 1
            rhs = np.zeros(j + 2)
            rhs[0] = beta
            coeffs = np.linalg.lstsq(hess[:j + 2, :j + 1], rhs, rcond=None)[0]
            if (np.linalg.norm(hess[:j + 2, :j + 1] @ coeffs - rhs) <= GMRES_FORCING * beta
                    or hess[j + 1, j] <= 1e-14 * beta):
                return directions[:j + 1].T @ coeffs
            basis[j + 1] = w / hess[j + 1, j]
        return None


# ---- the probe ---------------------------------------------------------------------------


def _probe_scenario(linear: bool, duration_s: float, resolution: int = 4, stiffness: float | None = None,
                    equilibrium: bool = False):
    """The free oscillation, small; ``equilibrium``: its in-plane positions moved to the spinning
    relative equilibrium (:func:`sim.mpm.linear.relative_equilibrium`), so that no start-up stretch
    rings through the membrane."""
    from dataclasses import replace

    from spinsail.sim.mpm.forces import pack, unpack
    from spinsail.sim.mpm.linear import relative_equilibrium
    from spinsail.sim.mpm.scenario import load_scenario, with_overrides
    from spinsail.sim.mpm.stage import prepare

    scale = {} if stiffness is None else {"stiffness_scale": stiffness, "tether_stiffness_scale": stiffness}
    sc = with_overrides(load_scenario("free_oscillation"), resolution=resolution, duration_s=duration_s,
                        **({"compression_alpha": 1.0} if linear else {}), **scale)
    p = prepare(CONFIG, sc, force=True)
    model = replace(p.model, link_alpha=np.ones_like(p.model.link_alpha)) if linear else p.model
    y0 = p.y0
    if equilibrium:
        x, _, r, vb, q, w = (np.array(a) for a in unpack(p.y0, model.n_particles))
        x[:, :2] = relative_equilibrium(model, p.mesh.x0, p.spin0_rad_s)[:, :2]
        y0 = pack(x, np.cross(w, x), r, vb, q, w)
    return p, model, y0


def compare_with_rk_gill(linear: bool, duration_s: float, integrator: type = None, resolution: int = 4,
                         stiffness: float | None = None, equilibrium: bool = False,
                         rk_gill: bool = True) -> dict[str, float]:
    """An implicit integrator (TR-BDF2 with modified Newton unless ``integrator`` says otherwise)
    against RK-Gill on a free oscillation: wall times, step counts, the RMS difference of wx and
    wy relative to their RMS, and angular momentum drift. ``rk_gill``: False skips RK-Gill."""
    import time

    from spinsail.sim.mpm import forces, kernel

    p, model, y0 = _probe_scenario(linear, duration_s, resolution, stiffness, equilibrium)
    hold = 1.0 / p.scenario.sample_rate_hz / 8
    integ = (integrator or TRBDF2)(model, 2.0 * math.pi * p.spin_rate_hz, h_max_s=hold)
    start = time.perf_counter()
    y, rates = y0.copy(), []
    for k in range(int(round(duration_s / hold))):
        y = integ.advance(y, k * hold, hold)
        if k % 8 == 7:
            rates.append(y[-3:].copy())
    wall_implicit = time.perf_counter() - start
    h0 = forces.angular_momentum(y0, model)
    drift = lambda z: float(np.linalg.norm(forces.angular_momentum(z, model) - h0) / np.linalg.norm(h0))  # noqa: E731
    out = {"wall_s": wall_implicit, "steps": integ.stats.steps, "rejected": integ.stats.rejected,
           "jacobians": integ.stats.jacobians, "momentum_drift_rel": drift(y),
           **{f"{k}_failures": v for k, v in getattr(integ, "failures", {}).items()}}
    if not rk_gill:
        return out
    kernel.advance(y0, p.dt_s, 1, model)  # compile outside the timing
    start = time.perf_counter()
    yr, rates_rk = y0.copy(), []
    for _ in range(p.n_samples):
        yr = kernel.advance(yr, p.dt_s, p.steps_per_sample, model)
        rates_rk.append(yr[-3:].copy())
    out["wall_rk_gill_s"] = time.perf_counter() - start
    w, wr = np.array(rates)[:, :2], np.array(rates_rk)[:, :2]
    out["rates_rms_diff_rel"] = float(np.sqrt(np.mean((w - wr) ** 2)) / np.sqrt(np.mean(wr ** 2)))
    out["momentum_drift_rk_gill_rel"] = drift(yr)
    return out


def linear_algebra_costs(resolution: int) -> dict[str, float]:
    """Jacobian assembly, sparse LU (SuperLU, symmetric mode) and one solve of the Newton matrix of the
    deployment mesh at the real stiffness, and one right-hand side [ms]."""
    import time

    from spinsail.sim.mpm.scenario import load_scenario, with_overrides
    from spinsail.sim.mpm.stage import prepare

    sc = with_overrides(load_scenario("deployment"), resolution=resolution, stiffness_scale=1.0,
                        tether_stiffness_scale=1.0)
    p = prepare(CONFIG, sc, force=True)
    integ = TRBDF2(p.model, 2.0 * math.pi * p.spin_rate_hz)
    u = to_frame(p.y0, p.model.n_particles, integ.omega0, 0.0)
    zero3, zero_f = np.zeros(3), np.zeros((p.model.n_particles, 3))
    integ._jacobian(u, zero3, zero3)
    start = time.perf_counter()
    integ._jac = integ._jacobian(u, zero3, zero3)
    t_jac = time.perf_counter() - start
    start = time.perf_counter()
    factor = integ._factorize(1.0 / 8, True)
    t_lu = time.perf_counter() - start
    r = np.ones(u.size)
    start = time.perf_counter()
    for _ in range(10):
        factor.lu.solve(r)
    t_solve = (time.perf_counter() - start) / 10
    integ._f(u, zero_f, zero3, zero3)
    start = time.perf_counter()
    for _ in range(100):
        integ._f(u, zero_f, zero3, zero3)
    t_rhs = (time.perf_counter() - start) / 100
    return {"unknowns": u.size, "jacobian_ms": 1e3 * t_jac, "lu_ms": 1e3 * t_lu, "solve_ms": 1e3 * t_solve,
            "rhs_ms": 1e3 * t_rhs, "lu_nnz": factor.lu.L.nnz + factor.lu.U.nnz}



def main() -> None:
    for resolution in (12, 16):
        costs = linear_algebra_costs(resolution)
        print(f"deployment mesh, resolution {resolution}, real stiffness: {costs['unknowns']} unknowns, "
              f"LU with {costs['lu_nnz']} non-zeros")
        for key in ("jacobian_ms", "lu_ms", "solve_ms", "rhs_ms"):
            print(f"BENCH implicit_{key[:-3]}_res{resolution} {costs[key]:.3g} ms")
    for linear, label in ((False, "eq16"), (True, "linear")):
        r = compare_with_rk_gill(linear, duration_s=20.0)
        print(f"free oscillation, resolution 4, 1 % stiffness, 20 s, springs {label}: "
              f"{r['steps']} steps, {r['rejected']} rejected, {r['jacobians']} Jacobians")
        print(f"BENCH implicit_probe_wall_{label} {r['wall_s']:.3g} s")
        print(f"BENCH rk_gill_probe_wall_{label} {r['wall_rk_gill_s']:.3g} s")
        print(f"BENCH implicit_probe_steps_{label} {r['steps']} steps")
        print(f"BENCH implicit_probe_rejected_{label} {r['rejected']} steps")
        print(f"BENCH implicit_probe_rates_rms_diff_{label} {r['rates_rms_diff_rel']:.3g} 1")
        print(f"BENCH implicit_probe_momentum_drift_{label} {r['momentum_drift_rel']:.3g} 1")
        print(f"BENCH rk_gill_probe_momentum_drift_{label} {r['momentum_drift_rk_gill_rel']:.3g} 1")
    # Newton-Krylov: eq. (16) at 1 % stiffness (resolution 4, then the deployment's 16), and at
    # the real stiffness from the spinning equilibrium (resolution 12, the first 2 s).
    for resolution, stiffness, span, rk in ((4, None, 20.0, True), (16, None, 10.0, True), (12, 1.0, 2.0, False)):
        label = f"res{resolution}_{'real' if stiffness == 1.0 else '1pct'}"
        r = compare_with_rk_gill(False, span, NewtonKrylov, resolution, stiffness, equilibrium=stiffness == 1.0,
                                 rk_gill=rk)
        print(f"Newton-Krylov, free oscillation, resolution {resolution}, {label.split('_')[1]} stiffness, "
              f"{span:g} s: {r['steps']} steps, {r['rejected']} rejected ({r['gmres_failures']} GMRES, "
              f"{r['newton_failures']} Newton failures), {r['jacobians']} Jacobians")
        print(f"BENCH nk_wall_per_simulated_s_{label} {r['wall_s'] / span:.3g} s/s")
        print(f"BENCH nk_mean_step_{label} {span / r['steps']:.3g} s")
        if rk:
            print(f"BENCH rk_gill_wall_per_simulated_s_{label} {r['wall_rk_gill_s'] / span:.3g} s/s")
            print(f"BENCH nk_speedup_vs_rk_gill_{label} {r['wall_rk_gill_s'] / r['wall_s']:.3g} x")
            print(f"BENCH nk_rates_rms_diff_{label} {r['rates_rms_diff_rel']:.3g} 1")
        print(f"BENCH nk_momentum_drift_{label} {r['momentum_drift_rel']:.3g} 1")


if __name__ == "__main__":
    main()
