"""The compiled MPM kernel: the forces of :mod:`sim.mpm.forces`, in numba nopython mode.

In parallel mode springs are evaluated once each (a parallel loop over
springs writes one force per spring), then every particle gathers the forces
of its own springs through the CSR lists (a parallel loop over particles): no
two threads ever write the same memory, so the result does not depend on the
thread count. In serial mode each spring adds its force to both ends directly
(fewer memory passes). Links (tethers, stays) are few and are summed
serially, in order.

:func:`advance` runs many Runge-Kutta-Gill steps in one call so that Python
is not entered per step.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from sim.mpm.forces import GILL_A21, GILL_A31, GILL_A32, GILL_A42, GILL_A43, GILL_B, Model

B1, B2, B3, B4 = GILL_B


@nb.njit(cache=True, inline="always", error_model="numpy")
def _tension(ext, ldot, k, alpha, c):
    # eq. (16): full stiffness in tension, alpha times it in compression, damping either way.
    if ext >= 0.0:
        return k * ext + c * ldot
    return alpha * k * ext + c * ldot


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _springs_gather(y, dy, n, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign, ext_f, fs):
    """Spring forces, threads over springs then over particles (race-free gather)."""
    va = 3 * n
    for s in nb.prange(si.size):
        a = si[s]
        b = sj[s]
        dx = y[3 * b] - y[3 * a]
        dyy = y[3 * b + 1] - y[3 * a + 1]
        dz = y[3 * b + 2] - y[3 * a + 2]
        length = math.sqrt(dx * dx + dyy * dyy + dz * dz)
        ex = dx / length
        ey = dyy / length
        ez = dz / length
        ldot = (ex * (y[va + 3 * b] - y[va + 3 * a]) + ey * (y[va + 3 * b + 1] - y[va + 3 * a + 1])
                + ez * (y[va + 3 * b + 2] - y[va + 3 * a + 2]))
        t = _tension(length - l0[s], ldot, k[s], alpha[s], c[s])
        fs[s, 0] = t * ex
        fs[s, 1] = t * ey
        fs[s, 2] = t * ez
    for p in nb.prange(n):
        gx = ext_f[p, 0]
        gy = ext_f[p, 1]
        gz = ext_f[p, 2]
        for idx in range(ptr[p], ptr[p + 1]):
            s = csr_s[idx]
            sg = csr_sign[idx]
            gx += sg * fs[s, 0]
            gy += sg * fs[s, 1]
            gz += sg * fs[s, 2]
        dy[3 * p] = y[va + 3 * p]
        dy[3 * p + 1] = y[va + 3 * p + 1]
        dy[3 * p + 2] = y[va + 3 * p + 2]
        dy[va + 3 * p] = gx
        dy[va + 3 * p + 1] = gy
        dy[va + 3 * p + 2] = gz


@nb.njit(cache=True, error_model="numpy")
def _springs_scatter(y, dy, n, si, sj, l0, k, c, alpha, ext_f):
    """Spring forces on one thread: each spring adds to both its ends (same order as numpy's add.at)."""
    va = 3 * n
    for p in range(n):
        dy[3 * p] = y[va + 3 * p]
        dy[3 * p + 1] = y[va + 3 * p + 1]
        dy[3 * p + 2] = y[va + 3 * p + 2]
        dy[va + 3 * p] = ext_f[p, 0]
        dy[va + 3 * p + 1] = ext_f[p, 1]
        dy[va + 3 * p + 2] = ext_f[p, 2]
    for s in range(si.size):
        a = si[s]
        b = sj[s]
        dx = y[3 * b] - y[3 * a]
        dyy = y[3 * b + 1] - y[3 * a + 1]
        dz = y[3 * b + 2] - y[3 * a + 2]
        length = math.sqrt(dx * dx + dyy * dyy + dz * dz)
        inv = 1.0 / length
        ex = dx * inv
        ey = dyy * inv
        ez = dz * inv
        ldot = (ex * (y[va + 3 * b] - y[va + 3 * a]) + ey * (y[va + 3 * b + 1] - y[va + 3 * a + 1])
                + ez * (y[va + 3 * b + 2] - y[va + 3 * a + 2]))
        t = _tension(length - l0[s], ldot, k[s], alpha[s], c[s])
        dy[va + 3 * a] += t * ex
        dy[va + 3 * a + 1] += t * ey
        dy[va + 3 * a + 2] += t * ez
        dy[va + 3 * b] -= t * ex
        dy[va + 3 * b + 1] -= t * ey
        dy[va + 3 * b + 2] -= t * ez


@nb.njit(cache=True, error_model="numpy")
def _links_body(y, dy, n, inv_m, lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_fb, ext_tb, fl):
    """Links (serially, in order), particle accelerations from forces, and the rigid body."""
    o = 6 * n
    # Rotation matrix of the normalised quaternion.
    qw, qx, qy, qz = y[o + 6], y[o + 7], y[o + 8], y[o + 9]
    qn = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw *= qn
    qx *= qn
    qy *= qn
    qz *= qn
    c00 = 1 - 2 * (qy * qy + qz * qz)
    c01 = 2 * (qx * qy - qw * qz)
    c02 = 2 * (qx * qz + qw * qy)
    c10 = 2 * (qx * qy + qw * qz)
    c11 = 1 - 2 * (qx * qx + qz * qz)
    c12 = 2 * (qy * qz - qw * qx)
    c20 = 2 * (qx * qz - qw * qy)
    c21 = 2 * (qy * qz + qw * qx)
    c22 = 1 - 2 * (qx * qx + qy * qy)
    wx, wy, wz = y[o + 10], y[o + 11], y[o + 12]
    # Links, serially and in order (same summation order as the numpy reference).
    rx, ry, rz = y[o], y[o + 1], y[o + 2]
    vbx, vby, vbz = y[o + 3], y[o + 4], y[o + 5]
    fbx = 0.0
    fby = 0.0
    fbz = 0.0
    tbx = 0.0
    tby = 0.0
    tbz = 0.0
    for m in range(lp.size):
        p = lp[m]
        ax, ay, az = la[m, 0], la[m, 1], la[m, 2]
        # omega x a (body frame), then both rotated to inertial.
        ux = wy * az - wz * ay
        uy = wz * ax - wx * az
        uz = wx * ay - wy * ax
        awx = rx + c00 * ax + c01 * ay + c02 * az
        awy = ry + c10 * ax + c11 * ay + c12 * az
        awz = rz + c20 * ax + c21 * ay + c22 * az
        vax = vbx + c00 * ux + c01 * uy + c02 * uz
        vay = vby + c10 * ux + c11 * uy + c12 * uz
        vaz = vbz + c20 * ux + c21 * uy + c22 * uz
        dx = awx - y[3 * p]
        dyy = awy - y[3 * p + 1]
        dz = awz - y[3 * p + 2]
        length = math.sqrt(dx * dx + dyy * dyy + dz * dz)
        ex = dx / length
        ey = dyy / length
        ez = dz / length
        va = 3 * n + 3 * p
        ldot = ex * (vax - y[va]) + ey * (vay - y[va + 1]) + ez * (vaz - y[va + 2])
        t = _tension(length - ll0[m], ldot, lk[m], lalpha[m], lc[m])
        fl[m, 0] = t * ex
        fl[m, 1] = t * ey
        fl[m, 2] = t * ez
        fbx -= t * ex
        fby -= t * ey
        fbz -= t * ez
        # Torque in the body frame: a x (C^T f_body).
        gx = -(c00 * fl[m, 0] + c10 * fl[m, 1] + c20 * fl[m, 2])
        gy = -(c01 * fl[m, 0] + c11 * fl[m, 1] + c21 * fl[m, 2])
        gz = -(c02 * fl[m, 0] + c12 * fl[m, 1] + c22 * fl[m, 2])
        tbx += ay * gz - az * gy
        tby += az * gx - ax * gz
        tbz += ax * gy - ay * gx
    va = 3 * n
    for p in range(n):
        dy[va + 3 * p] *= inv_m[p]
        dy[va + 3 * p + 1] *= inv_m[p]
        dy[va + 3 * p + 2] *= inv_m[p]
    for m in range(lp.size):
        p = lp[m]
        dy[3 * n + 3 * p] += fl[m, 0] * inv_m[p]
        dy[3 * n + 3 * p + 1] += fl[m, 1] * inv_m[p]
        dy[3 * n + 3 * p + 2] += fl[m, 2] * inv_m[p]
    fbx += ext_fb[0]
    fby += ext_fb[1]
    fbz += ext_fb[2]
    tbx += ext_tb[0]
    tby += ext_tb[1]
    tbz += ext_tb[2]
    dy[o] = vbx
    dy[o + 1] = vby
    dy[o + 2] = vbz
    dy[o + 3] = fbx / body_mass
    dy[o + 4] = fby / body_mass
    dy[o + 5] = fbz / body_mass
    pw, px, py, pz = y[o + 6], y[o + 7], y[o + 8], y[o + 9]
    dy[o + 6] = 0.5 * (-px * wx - py * wy - pz * wz)
    dy[o + 7] = 0.5 * (pw * wx + py * wz - pz * wy)
    dy[o + 8] = 0.5 * (pw * wy + pz * wx - px * wz)
    dy[o + 9] = 0.5 * (pw * wz + px * wy - py * wx)
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    # Euler's equations: I w' = tau - w x (I w).
    dy[o + 10] = (tbx - (wy * iz * wz - wz * iy * wy)) / ix
    dy[o + 11] = (tby - (wz * ix * wx - wx * iz * wz)) / iy
    dy[o + 12] = (tbz - (wx * iy * wy - wy * ix * wx)) / iz


@nb.njit(cache=True, error_model="numpy")
def _deriv(y, dy, n, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign,
           lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_f, ext_fb, ext_tb, fs, fl, gather):
    if gather:
        _springs_gather(y, dy, n, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign, ext_f, fs)
    else:
        _springs_scatter(y, dy, n, si, sj, l0, k, c, alpha, ext_f)
    _links_body(y, dy, n, inv_m, lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_fb, ext_tb, fl)


def _advance(y, nsteps, dt, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign,
             lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_f, ext_fb, ext_tb, gather):
    n = inv_m.size
    size = y.size
    k1 = np.empty(size)
    k2 = np.empty(size)
    k3 = np.empty(size)
    k4 = np.empty(size)
    z = np.empty(size)
    fs = np.empty((si.size, 3))
    fl = np.empty((lp.size, 3))
    o = 6 * n
    for _ in range(nsteps):
        _deriv(y, k1, n, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign,
               lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_f, ext_fb, ext_tb, fs, fl, gather)
        for i in range(size):
            k1[i] *= dt
            z[i] = y[i] + GILL_A21 * k1[i]
        _deriv(z, k2, n, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign,
               lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_f, ext_fb, ext_tb, fs, fl, gather)
        for i in range(size):
            k2[i] *= dt
            z[i] = y[i] + GILL_A31 * k1[i] + GILL_A32 * k2[i]
        _deriv(z, k3, n, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign,
               lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_f, ext_fb, ext_tb, fs, fl, gather)
        for i in range(size):
            k3[i] *= dt
            z[i] = y[i] + GILL_A42 * k2[i] + GILL_A43 * k3[i]
        _deriv(z, k4, n, inv_m, si, sj, l0, k, c, alpha, ptr, csr_s, csr_sign,
               lp, la, ll0, lk, lc, lalpha, body_mass, inertia, ext_f, ext_fb, ext_tb, fs, fl, gather)
        for i in range(size):
            y[i] = y[i] + B1 * k1[i] + B2 * k2[i] + B3 * k3[i] + B4 * (dt * k4[i])
        qn = 1.0 / math.sqrt(y[o + 6] ** 2 + y[o + 7] ** 2 + y[o + 8] ** 2 + y[o + 9] ** 2)
        for i in range(4):
            y[o + 6 + i] *= qn
    return y


_advance = nb.njit(cache=True, error_model="numpy")(_advance)


def _ext(model: Model, ext_f, ext_body_f, ext_body_torque_b):
    n = model.n_particles
    ef = np.zeros((n, 3)) if ext_f is None else np.ascontiguousarray(ext_f, dtype=np.float64).reshape(n, 3)
    eb = np.zeros(3) if ext_body_f is None else np.ascontiguousarray(ext_body_f, dtype=np.float64)
    et = np.zeros(3) if ext_body_torque_b is None else np.ascontiguousarray(ext_body_torque_b, dtype=np.float64)
    return ef, eb, et


def _args(model: Model):
    return (1.0 / model.mass, model.spring_i, model.spring_j, model.spring_l0, model.spring_k, model.spring_c,
            model.spring_alpha, model.csr_ptr, model.csr_spring, model.csr_sign, model.link_p,
            model.link_attach_b, model.link_l0, model.link_k, model.link_c, model.link_alpha,
            model.body_mass_kg, model.body_inertia_kg_m2)


def advance(y: np.ndarray, dt: float, nsteps: int, model: Model, ext_f=None, ext_body_f=None,
            ext_body_torque_b=None, *, parallel: bool = False) -> np.ndarray:
    """``nsteps`` Runge-Kutta-Gill steps of ``dt`` [s] (compiled); returns the new state (a copy).

    ``parallel=True`` spreads the spring forces over numba's threads; on the
    2-core target machine it is slower than one thread up to several thousand
    particles (thread hand-off costs more than a stage's spring loop), so the
    serial loop is the default. ``make bench-mpm`` measures both.
    """
    out = np.array(y, dtype=np.float64, copy=True)
    return _advance(out, int(nsteps), float(dt), *_args(model),
                    *_ext(model, ext_f, ext_body_f, ext_body_torque_b), parallel)


def derivatives(y: np.ndarray, model: Model, ext_f=None, ext_body_f=None, ext_body_torque_b=None,
                *, parallel: bool = False) -> np.ndarray:
    """dy/dt (compiled), for comparison with :func:`sim.mpm.forces.derivatives`."""
    dy = np.empty_like(y)
    fs = np.empty((model.spring_i.size, 3))
    fl = np.empty((model.link_p.size, 3))
    _deriv(np.ascontiguousarray(y, dtype=np.float64), dy, model.n_particles, *_args(model),
           *_ext(model, ext_f, ext_body_f, ext_body_torque_b), fs, fl, parallel)
    return dy
