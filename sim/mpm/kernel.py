"""The compiled MPM kernel: the forces of :mod:`sim.mpm.forces`, in numba nopython mode.

Inside :func:`advance` the particles' state is kept interleaved per particle,
``u[6p : 6p+3]`` position and ``u[6p+3 : 6p+6]`` velocity (the body's 13 entries
follow, as in ``y``), so that a spring reads its two ends from two places
rather than four; ``y`` is converted on the way in and out.

The particles are split into two parts (index ranges) with about the same
number of springs. Each Runge-Kutta-Gill stage runs the parts side by side,
one thread each when ``parallel``: a part evaluates the springs with both ends
in it (adding to both), the springs that cross to the other part (adding only
to its own end; a crossing spring is evaluated by both parts, in mirrored
order, which gives exactly opposite forces), its tethers, and then the stage's
update of its own particles. No two threads write the same memory, and the
next stage's state goes to another buffer, so a part never reads a
neighbour's entry that is being overwritten. The body (13 entries, from the
parts' tether forces summed in part order) is then done on one thread. The
partition does not depend on the mode or the thread count, so serial and
parallel runs agree bit for bit (a test checks it).

:func:`advance` runs many steps in one call so that Python is not entered per step.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numba as nb
import numpy as np

from sim.mpm.forces import GILL_A21, GILL_A31, GILL_A32, GILL_A42, GILL_A43, GILL_B, Model

B1, B2, B3, B4 = GILL_B
N_PARTS = 2
# From this many particles on, advance() uses two threads by default: below it a stage is shorter
# than handing work to a second thread costs (make bench-mpm measures both).
PARALLEL_MIN_PARTICLES = 300


@dataclass(frozen=True)
class Layout:
    """The model's springs and tethers sorted by part, parameters packed per row (l0, k, alpha k, c)."""

    part_ptr: np.ndarray  # (N_PARTS + 1,) particle ranges
    inner_ptr: np.ndarray  # (N_PARTS + 1,) rows of inner_ab: springs with both ends in the part
    inner_ab: np.ndarray  # (S_in, 2) int64
    inner_prm: np.ndarray  # (S_in, 4)
    cross_ptr: np.ndarray  # (N_PARTS + 1,) rows of cross_ab: springs with one end in the part
    cross_ab: np.ndarray  # (S_cr, 2) int64: (own end, other end)
    cross_prm: np.ndarray  # (S_cr, 4)
    link_ptr: np.ndarray  # (N_PARTS + 1,) rows of the link arrays: tethers of the part's particles
    link_p: np.ndarray  # (L,) int64
    link_attach_b: np.ndarray  # (L, 3) [m], body frame
    link_prm: np.ndarray  # (L, 4)
    inv_m: np.ndarray  # (N,) [1/kg]


_LAYOUTS: dict[int, Layout] = {}  # by id(model); an entry leaves with its model


def _packed(l0, k, alpha, c) -> np.ndarray:
    return np.ascontiguousarray(np.stack([l0, k, alpha * k, c], axis=1), dtype=np.float64)


def layout(model: Model) -> Layout:
    """The kernel's view of ``model`` (computed once per model)."""
    cached = _LAYOUTS.get(id(model))
    if cached is not None:
        return cached
    n = model.n_particles
    si, sj = model.spring_i, model.spring_j
    # Split where half of the spring ends lie below: the parts then carry about equal work.
    ends = np.bincount(np.concatenate([si, sj]), minlength=n).cumsum() if n else np.zeros(0, dtype=np.int64)
    split = int(np.searchsorted(ends, 0.5 * ends[-1])) + 1 if n else 0
    part_ptr = np.array([0, min(split, n), n], dtype=np.int64)
    part_i, part_j = (si >= part_ptr[1]).astype(np.int64), (sj >= part_ptr[1]).astype(np.int64)
    prm = _packed(model.spring_l0, model.spring_k, model.spring_alpha, model.spring_c)
    inner_rows, cross_rows, cross_ab, inner_ptr, cross_ptr = [], [], [], [0], [0]
    for t in range(N_PARTS):
        inner = np.flatnonzero((part_i == t) & (part_j == t))
        own_i = np.flatnonzero((part_i == t) & (part_j != t))
        own_j = np.flatnonzero((part_j == t) & (part_i != t))
        inner_rows.append(inner)
        cross_rows.append(np.concatenate([own_i, own_j]))
        cross_ab.append(np.concatenate([np.stack([si[own_i], sj[own_i]], 1), np.stack([sj[own_j], si[own_j]], 1)]))
        inner_ptr.append(inner_ptr[-1] + inner.size)
        cross_ptr.append(cross_ptr[-1] + own_i.size + own_j.size)
    inner_rows, cross_rows = np.concatenate(inner_rows), np.concatenate(cross_rows)
    link_part = (model.link_p >= part_ptr[1]).astype(np.int64)
    link_rows = np.argsort(link_part, kind="stable")
    link_ptr = np.concatenate([[0], np.cumsum(np.bincount(link_part, minlength=N_PARTS))])
    out = Layout(
        part_ptr=part_ptr,
        inner_ptr=np.asarray(inner_ptr, dtype=np.int64),
        inner_ab=np.ascontiguousarray(np.stack([si[inner_rows], sj[inner_rows]], 1), dtype=np.int64).reshape(-1, 2),
        inner_prm=np.ascontiguousarray(prm[inner_rows]).reshape(-1, 4),
        cross_ptr=np.asarray(cross_ptr, dtype=np.int64),
        cross_ab=np.ascontiguousarray(np.concatenate(cross_ab), dtype=np.int64).reshape(-1, 2),
        cross_prm=np.ascontiguousarray(prm[cross_rows]).reshape(-1, 4),
        link_ptr=link_ptr.astype(np.int64),
        link_p=np.ascontiguousarray(model.link_p[link_rows], dtype=np.int64),
        link_attach_b=np.ascontiguousarray(model.link_attach_b[link_rows]).reshape(-1, 3),
        link_prm=_packed(model.link_l0, model.link_k, model.link_alpha, model.link_c)[link_rows].reshape(-1, 4),
        inv_m=1.0 / model.mass,
    )
    _LAYOUTS[id(model)] = out
    weakref.finalize(model, _LAYOUTS.pop, id(model), None)
    return out


def to_kernel(y: np.ndarray, n: int) -> np.ndarray:
    """The state vector in the kernel's interleaved layout (a new array)."""
    u = np.empty(6 * n + 13)
    u[: 6 * n] = np.hstack([y[: 3 * n].reshape(n, 3), y[3 * n : 6 * n].reshape(n, 3)]).ravel()
    u[6 * n :] = y[6 * n :]
    return u


def from_kernel(u: np.ndarray, n: int) -> np.ndarray:
    """The state vector ``y`` (forces.py layout) from the kernel's layout (a new array)."""
    pv = u[: 6 * n].reshape(n, 6)
    return np.concatenate([pv[:, :3].ravel(), pv[:, 3:].ravel(), u[6 * n :]])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _tension(ext, ldot, prm, row):
    # eq. (16): full stiffness in tension, alpha times it in compression, damping either way.
    k = prm[row, 1] if ext >= 0.0 else prm[row, 2]
    return k * ext + prm[row, 3] * ldot


@nb.njit(cache=True, inline="always", error_model="numpy")
def _spring(z, a, b, prm, row):
    """Force on end a of the spring a-b [N] (ends as offsets 6 p into the kernel layout)."""
    dx = z[b] - z[a]
    dy = z[b + 1] - z[a + 1]
    dz = z[b + 2] - z[a + 2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1.0 / length
    ex = dx * inv
    ey = dy * inv
    ez = dz * inv
    ldot = ex * (z[b + 3] - z[a + 3]) + ey * (z[b + 4] - z[a + 4]) + ez * (z[b + 5] - z[a + 5])
    t = _tension(length - prm[row, 0], ldot, prm, row)
    return t * ex, t * ey, t * ez


@nb.njit(cache=True, error_model="numpy")
def _part_forces(t, z, d, n, lay_part, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm,
                 link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, body_part):
    """The forces [N] on part t's particles into d (at their velocity entries); its tethers' force and
    torque on the body into body_part[t]."""
    p0 = lay_part[t]
    p1 = lay_part[t + 1]
    for p in range(p0, p1):
        d[6 * p + 3] = ext_f[3 * p]
        d[6 * p + 4] = ext_f[3 * p + 1]
        d[6 * p + 5] = ext_f[3 * p + 2]
    for s in range(inner_ptr[t], inner_ptr[t + 1]):
        a = 6 * inner_ab[s, 0]
        b = 6 * inner_ab[s, 1]
        fx, fy, fz = _spring(z, a, b, inner_prm, s)
        d[a + 3] += fx
        d[a + 4] += fy
        d[a + 5] += fz
        d[b + 3] -= fx
        d[b + 4] -= fy
        d[b + 5] -= fz
    for s in range(cross_ptr[t], cross_ptr[t + 1]):
        a = 6 * cross_ab[s, 0]
        fx, fy, fz = _spring(z, a, 6 * cross_ab[s, 1], cross_prm, s)
        d[a + 3] += fx
        d[a + 4] += fy
        d[a + 5] += fz
    # Tethers: particle p to a point fixed in the body; the body's rotation matrix from its quaternion.
    o = 6 * n
    qw, qx, qy, qz = z[o + 6], z[o + 7], z[o + 8], z[o + 9]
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
    wx, wy, wz = z[o + 10], z[o + 11], z[o + 12]
    rx, ry, rz = z[o], z[o + 1], z[o + 2]
    vbx, vby, vbz = z[o + 3], z[o + 4], z[o + 5]
    fbx = 0.0
    fby = 0.0
    fbz = 0.0
    tbx = 0.0
    tby = 0.0
    tbz = 0.0
    for m in range(link_ptr[t], link_ptr[t + 1]):
        a = 6 * link_p[m]
        ax, ay, az = link_attach[m, 0], link_attach[m, 1], link_attach[m, 2]
        # omega x a (body frame), then both rotated to inertial.
        ux = wy * az - wz * ay
        uy = wz * ax - wx * az
        uz = wx * ay - wy * ax
        dx = rx + c00 * ax + c01 * ay + c02 * az - z[a]
        dyy = ry + c10 * ax + c11 * ay + c12 * az - z[a + 1]
        dz = rz + c20 * ax + c21 * ay + c22 * az - z[a + 2]
        length = math.sqrt(dx * dx + dyy * dyy + dz * dz)
        ex = dx / length
        ey = dyy / length
        ez = dz / length
        ldot = (ex * (vbx + c00 * ux + c01 * uy + c02 * uz - z[a + 3])
                + ey * (vby + c10 * ux + c11 * uy + c12 * uz - z[a + 4])
                + ez * (vbz + c20 * ux + c21 * uy + c22 * uz - z[a + 5]))
        tension = _tension(length - link_prm[m, 0], ldot, link_prm, m)
        flx = tension * ex
        fly = tension * ey
        flz = tension * ez
        d[a + 3] += flx
        d[a + 4] += fly
        d[a + 5] += flz
        fbx -= flx
        fby -= fly
        fbz -= flz
        # Torque in the body frame: a x (C^T f_body), f_body = -f_link.
        gx = -(c00 * flx + c10 * fly + c20 * flz)
        gy = -(c01 * flx + c11 * fly + c21 * flz)
        gz = -(c02 * flx + c12 * fly + c22 * flz)
        tbx += ay * gz - az * gy
        tby += az * gx - ax * gz
        tbz += ax * gy - ay * gx
    body_part[t, 0] = fbx
    body_part[t, 1] = fby
    body_part[t, 2] = fbz
    body_part[t, 3] = tbx
    body_part[t, 4] = tby
    body_part[t, 5] = tbz


@nb.njit(cache=True, error_model="numpy")
def _rk_update(stage, i0, i1, y, z_out, k, rate, dt):
    """Runge-Kutta-Gill for entries i0..i1 at rates dy/dt ``rate``: keep stage ``stage``'s increment and
    form the next stage's state (or, after the last stage, the new y). One loop per stage: the loops
    are the hot path, so they call nothing."""
    if stage == 0:
        for i in range(i0, i1):
            k[0, i] = dt * rate[i]
            z_out[i] = y[i] + GILL_A21 * k[0, i]
    elif stage == 1:
        for i in range(i0, i1):
            k[1, i] = dt * rate[i]
            z_out[i] = y[i] + GILL_A31 * k[0, i] + GILL_A32 * k[1, i]
    elif stage == 2:
        for i in range(i0, i1):
            k[2, i] = dt * rate[i]
            z_out[i] = y[i] + GILL_A42 * k[1, i] + GILL_A43 * k[2, i]
    else:
        for i in range(i0, i1):
            y[i] = y[i] + B1 * k[0, i] + B2 * k[1, i] + B3 * k[2, i] + B4 * (dt * rate[i])


@nb.njit(cache=True, error_model="numpy")
def _rk_particles(stage, p0, p1, z, force, inv_m, y, z_out, k, dt):
    """As _rk_update for particles p0..p1, whose rates are the velocity (positions) and force / mass
    (velocities; ``force`` holds the forces at the velocity entries).

    The four loops differ only in the stage's formula and stay written out: a helper called per
    entry made this 30x slower (numba keeps the arrays' reference counting in the hot loop), and
    forming the rates in a pass of their own before _rk_update cost 9 % of a step at 1088 particles.
    """
    if stage == 0:
        for p in range(p0, p1):
            w = inv_m[p]
            for c in range(6):
                i = 6 * p + c
                k[0, i] = dt * (z[i + 3] if c < 3 else force[i] * w)
                z_out[i] = y[i] + GILL_A21 * k[0, i]
    elif stage == 1:
        for p in range(p0, p1):
            w = inv_m[p]
            for c in range(6):
                i = 6 * p + c
                k[1, i] = dt * (z[i + 3] if c < 3 else force[i] * w)
                z_out[i] = y[i] + GILL_A31 * k[0, i] + GILL_A32 * k[1, i]
    elif stage == 2:
        for p in range(p0, p1):
            w = inv_m[p]
            for c in range(6):
                i = 6 * p + c
                k[2, i] = dt * (z[i + 3] if c < 3 else force[i] * w)
                z_out[i] = y[i] + GILL_A42 * k[1, i] + GILL_A43 * k[2, i]
    else:
        for p in range(p0, p1):
            w = inv_m[p]
            for c in range(6):
                i = 6 * p + c
                y[i] = y[i] + B1 * k[0, i] + B2 * k[1, i] + B3 * k[2, i] + B4 * (dt * (z[i + 3] if c < 3 else force[i] * w))


@nb.njit(cache=True, error_model="numpy")
def _part_stage(t, stage, z, z_out, y, k, d, dt, n, lay_part, inner_ptr, inner_ab, inner_prm, cross_ptr,
                cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, body_part):
    _part_forces(t, z, d, n, lay_part, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm,
                 link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, body_part)
    _rk_particles(stage, lay_part[t], lay_part[t + 1], z, d, inv_m, y, z_out, k, dt)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _parts_parallel(stage, z, z_out, y, k, d, dt, n, lay_part, inner_ptr, inner_ab, inner_prm, cross_ptr,
                    cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, body_part):
    for t in nb.prange(lay_part.size - 1):
        _part_stage(t, stage, z, z_out, y, k, d, dt, n, lay_part, inner_ptr, inner_ab, inner_prm, cross_ptr,
                    cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, body_part)


@nb.njit(cache=True, error_model="numpy")
def _body(stage, z, z_out, y, k, d, dt, n, body_mass, inertia, ext_fb, ext_tb, body_part):
    """The body's 13 entries: derivative from the parts' tether forces (in part order), and the update."""
    o = 6 * n
    fbx, fby, fbz = ext_fb[0], ext_fb[1], ext_fb[2]
    tbx, tby, tbz = ext_tb[0], ext_tb[1], ext_tb[2]
    for t in range(body_part.shape[0]):
        fbx += body_part[t, 0]
        fby += body_part[t, 1]
        fbz += body_part[t, 2]
        tbx += body_part[t, 3]
        tby += body_part[t, 4]
        tbz += body_part[t, 5]
    d[o] = z[o + 3]
    d[o + 1] = z[o + 4]
    d[o + 2] = z[o + 5]
    d[o + 3] = fbx / body_mass
    d[o + 4] = fby / body_mass
    d[o + 5] = fbz / body_mass
    pw, px, py, pz = z[o + 6], z[o + 7], z[o + 8], z[o + 9]
    wx, wy, wz = z[o + 10], z[o + 11], z[o + 12]
    d[o + 6] = 0.5 * (-px * wx - py * wy - pz * wz)
    d[o + 7] = 0.5 * (pw * wx + py * wz - pz * wy)
    d[o + 8] = 0.5 * (pw * wy + pz * wx - px * wz)
    d[o + 9] = 0.5 * (pw * wz + px * wy - py * wx)
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    # Euler's equations: I w' = tau - w x (I w).
    d[o + 10] = (tbx - (wy * iz * wz - wz * iy * wy)) / ix
    d[o + 11] = (tby - (wz * ix * wx - wx * iz * wz)) / iy
    d[o + 12] = (tbz - (wx * iy * wy - wy * ix * wx)) / iz
    _rk_update(stage, o, o + 13, y, z_out, k, d, dt)


@nb.njit(cache=True, error_model="numpy")
def _advance(u, nsteps, dt, lay_part, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm,
             link_ptr, link_p, link_attach, link_prm, inv_m, body_mass, inertia, ext_f, ext_fb, ext_tb, parallel):
    n = inv_m.size
    size = u.size
    k = np.empty((3, size))
    d = np.empty(size)
    za = np.empty(size)
    zb = np.empty(size)
    body_part = np.zeros((lay_part.size - 1, 6))
    o = 6 * n
    for _ in range(nsteps):
        for stage in range(4):
            # Stage states: u -> za -> zb -> za -> u (a stage never writes the state it reads).
            z = u if stage == 0 else (zb if stage == 2 else za)
            z_out = zb if stage == 1 else za
            if parallel:
                _parts_parallel(stage, z, z_out, u, k, d, dt, n, lay_part, inner_ptr, inner_ab, inner_prm,
                                cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m,
                                ext_f, body_part)
            else:
                for t in range(lay_part.size - 1):
                    _part_stage(t, stage, z, z_out, u, k, d, dt, n, lay_part, inner_ptr, inner_ab, inner_prm,
                                cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m,
                                ext_f, body_part)
            _body(stage, z, z_out, u, k, d, dt, n, body_mass, inertia, ext_fb, ext_tb, body_part)
        qn = 1.0 / math.sqrt(u[o + 6] ** 2 + u[o + 7] ** 2 + u[o + 8] ** 2 + u[o + 9] ** 2)
        for i in range(4):
            u[o + 6 + i] *= qn
    return u


def _ext(model: Model, ext_f, ext_body_f, ext_body_torque_b):
    n = model.n_particles
    ef = np.zeros(3 * n) if ext_f is None else np.ascontiguousarray(ext_f, dtype=np.float64).reshape(3 * n)
    eb = np.zeros(3) if ext_body_f is None else np.ascontiguousarray(ext_body_f, dtype=np.float64)
    et = np.zeros(3) if ext_body_torque_b is None else np.ascontiguousarray(ext_body_torque_b, dtype=np.float64)
    return ef, eb, et


def default_parallel(model: Model) -> bool:
    """Whether advance() uses two threads when not told: a large enough model and two numba threads."""
    return model.n_particles >= PARALLEL_MIN_PARTICLES and nb.get_num_threads() >= 2


def advance(y: np.ndarray, dt: float, nsteps: int, model: Model, ext_f=None, ext_body_f=None,
            ext_body_torque_b=None, *, parallel: bool | None = None) -> np.ndarray:
    """``nsteps`` Runge-Kutta-Gill steps of ``dt`` [s] (compiled); returns the new state (a new array).

    ``parallel`` runs the two parts on two threads (None: :func:`default_parallel`); the
    result is the same bit for bit either way.
    """
    lay = layout(model)
    n = model.n_particles
    if parallel is None:
        parallel = default_parallel(model)
    u = _advance(to_kernel(np.asarray(y, dtype=np.float64), n), int(nsteps), float(dt), lay.part_ptr,
                 lay.inner_ptr, lay.inner_ab, lay.inner_prm, lay.cross_ptr, lay.cross_ab, lay.cross_prm,
                 lay.link_ptr, lay.link_p, lay.link_attach_b, lay.link_prm, lay.inv_m, model.body_mass_kg,
                 model.body_inertia_kg_m2, *_ext(model, ext_f, ext_body_f, ext_body_torque_b), bool(parallel))
    return from_kernel(u, n)
