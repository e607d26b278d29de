"""The compiled MPM kernel: the forces of :mod:`sim.mpm.forces`, in numba nopython mode.

Inside :func:`advance` the state is kept component by component ("structure
of arrays"): ``u[c n : (c + 1) n]`` is component c of every particle (x, y, z,
then vx, vy, vz), the body's 13 entries follow as in ``y``. Loops over
particles then read consecutive memory and numba vectorizes them (4 doubles at
a time); ``y`` is converted on the way in and out.

Springs whose ends are a fixed index offset apart form a *band*: the spring of
slot p joins particles p and p + offset. The mesh numbers its particles ring
by ring within each panel, so nearly every spring lies in one of four bands
(along the ring, across rings, the two diagonals). A band is evaluated by one
loop over consecutive slots, vectorized: a slot with no spring has zero
stiffness and damping and a unit ``pad`` added to its length, so it gives
exactly zero force without a branch. The force of slot p is stored per band;
particle p then collects ``T[p] - T[p - offset]`` from each band. The few
springs that fit no band ("irregular": the wrap of a continuous ring, or any
spring of a model not numbered as a grid) and the tethers are summed one by one.

The particles are split into two parts (index ranges). Each Runge-Kutta-Gill
stage runs the parts side by side, one thread each when ``parallel``: a part
evaluates the band slots its particles need (the slots just below its first
particle are evaluated by both parts, each into its own buffer), its
irregular springs (those crossing to the other part are evaluated by both, in
mirrored order, which gives exactly opposite forces), its tethers, and then
the stage's update of its own particles. No two threads write the same
memory, and the next stage's state goes to another buffer. The body (13
entries, from the parts' tether forces summed in part order) is then done on
one thread. The partition does not depend on the mode or the thread count, so
serial and parallel runs agree bit for bit (a test checks it).

Hot loops index with unsigned integers: with signed ones numba adds its
negative-index wrap to every access, and the loops do not vectorize. They
also call nothing: numba keeps the arrays' reference counting
in a loop that calls a helper with array arguments.

:func:`advance` runs many steps in one call so that Python is not entered per step.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numba as nb
import numpy as np

from spinsail.sim.mpm.forces import GILL_A21, GILL_A31, GILL_A32, GILL_A42, GILL_A43, GILL_B, Model

B1, B2, B3, B4 = GILL_B
N_PARTS = 2
# From this many particles on, advance() uses two threads by default: below it the second
# thread gains little, because the vectorized loops are bound by memory and the divider rather
# than by instruction count (the measurements behind the threshold: docs/performance.md).
PARALLEL_MIN_PARTICLES = 2000
# An offset becomes a band when its springs fill at least this fraction of the band's slot span:
# a vectorized slot costs a small fraction of a spring gathered by index and summed one by one,
# so a band pays for its empty slots down to this fill (docs/decisions.md).
BAND_MIN_FILL = 0.25


@dataclass(frozen=True)
class Layout:
    """The model's springs sorted into bands and irregular springs by part, tethers by part."""

    part_ptr: np.ndarray  # (N_PARTS + 1,) particle ranges
    band_offset: np.ndarray  # (B,) int64: slot p of band b joins particles p and p + band_offset[b]
    band_lo: np.ndarray  # (B,) first slot with a spring
    band_hi: np.ndarray  # (B,) one past the last
    band_prm: np.ndarray  # (B, 5, N) per slot: l0 [m], k, alpha k [N/m], c [N s/m], pad [m] (1: no spring)
    inner_ptr: np.ndarray  # (N_PARTS + 1,) rows of inner_ab: irregular springs with both ends in the part
    inner_ab: np.ndarray  # (S_in, 2) int64
    inner_prm: np.ndarray  # (S_in, 4): l0, k, alpha k, c
    cross_ptr: np.ndarray  # (N_PARTS + 1,) rows of cross_ab: irregular springs with one end in the part
    cross_ab: np.ndarray  # (S_cr, 2) int64: (own end, other end)
    cross_prm: np.ndarray  # (S_cr, 4)
    link_ptr: np.ndarray  # (N_PARTS + 1,) rows of the link arrays: tethers of the part's particles
    link_p: np.ndarray  # (L,) int64
    link_attach_b: np.ndarray  # (L, 3) [m], body frame
    link_prm: np.ndarray  # (L, 4)
    inv_m: np.ndarray  # (N,) [1/kg]

    @property
    def band_springs(self) -> int:
        """How many springs the bands hold."""
        return int(np.count_nonzero(self.band_prm[:, 4, :] == 0.0))

    @property
    def band_slots(self) -> int:
        """How many slots the bands evaluate per stage (springs and empty slots)."""
        return int(np.sum(self.band_hi - self.band_lo))


_LAYOUTS: dict[int, Layout] = {}  # by id(model); an entry leaves with its model


def _packed(l0, k, alpha, c) -> np.ndarray:
    return np.ascontiguousarray(np.stack([l0, k, alpha * k, c], axis=1), dtype=np.float64)


def _bands(n: int, lo_end: np.ndarray, offset: np.ndarray, prm: np.ndarray):
    """(offsets, lo, hi, per-slot parameters, mask of the springs placed in a band)."""
    placed = np.zeros(offset.size, dtype=bool)
    chosen, lo, hi, slots = [], [], [], []
    values, counts = np.unique(offset[offset > 0], return_counts=True)
    for off in values[np.argsort(-counts, kind="stable")]:
        rows = np.flatnonzero((offset == off) & ~placed)
        slot, first = np.unique(lo_end[rows], return_index=True)  # a second spring on a slot stays irregular
        rows = rows[first]
        if rows.size == 0 or rows.size < BAND_MIN_FILL * (slot[-1] + 1 - slot[0]):
            continue
        band = np.zeros((5, n))
        band[4] = 1.0
        band[:4, slot] = prm[rows].T
        band[4, slot] = 0.0
        placed[rows] = True
        chosen.append(int(off))
        lo.append(int(slot[0]))
        hi.append(int(slot[-1]) + 1)
        slots.append(band)
    prm_b = np.ascontiguousarray(np.stack(slots)) if slots else np.zeros((0, 5, n))
    as_i = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
    return as_i(chosen), as_i(lo), as_i(hi), prm_b, placed


def layout(model: Model) -> Layout:
    """The kernel's view of ``model`` (computed once per model)."""
    cached = _LAYOUTS.get(id(model))
    if cached is not None:
        return cached
    n = model.n_particles
    si, sj = model.spring_i, model.spring_j
    prm = _packed(model.spring_l0, model.spring_k, model.spring_alpha, model.spring_c)
    band_offset, band_lo, band_hi, band_prm, placed = _bands(n, np.minimum(si, sj), np.abs(sj - si), prm)
    # Split where half of the spring ends lie below: the parts then carry about equal work.
    ends = np.bincount(np.concatenate([si, sj]), minlength=n).cumsum() if n else np.zeros(0, dtype=np.int64)
    split = int(np.searchsorted(ends, 0.5 * ends[-1])) + 1 if n else 0
    part_ptr = np.array([0, min(split, n), n], dtype=np.int64)
    rest = np.flatnonzero(~placed)
    ri, rj, rprm = si[rest], sj[rest], prm[rest]
    part_i, part_j = (ri >= part_ptr[1]).astype(np.int64), (rj >= part_ptr[1]).astype(np.int64)
    inner_rows, cross_rows, cross_ab, inner_ptr, cross_ptr = [], [], [], [0], [0]
    for t in range(N_PARTS):
        inner = np.flatnonzero((part_i == t) & (part_j == t))
        own_i = np.flatnonzero((part_i == t) & (part_j != t))
        own_j = np.flatnonzero((part_j == t) & (part_i != t))
        inner_rows.append(inner)
        cross_rows.append(np.concatenate([own_i, own_j]))
        cross_ab.append(np.concatenate([np.stack([ri[own_i], rj[own_i]], 1), np.stack([rj[own_j], ri[own_j]], 1)]))
        inner_ptr.append(inner_ptr[-1] + inner.size)
        cross_ptr.append(cross_ptr[-1] + own_i.size + own_j.size)
    inner_rows, cross_rows = np.concatenate(inner_rows), np.concatenate(cross_rows)
    link_part = (model.link_p >= part_ptr[1]).astype(np.int64)
    link_rows = np.argsort(link_part, kind="stable")
    link_ptr = np.concatenate([[0], np.cumsum(np.bincount(link_part, minlength=N_PARTS))])
    out = Layout(
        part_ptr=part_ptr,
        band_offset=band_offset,
        band_lo=band_lo,
        band_hi=band_hi,
        band_prm=band_prm,
        inner_ptr=np.asarray(inner_ptr, dtype=np.int64),
        inner_ab=np.ascontiguousarray(np.stack([ri[inner_rows], rj[inner_rows]], 1), dtype=np.int64).reshape(-1, 2),
        inner_prm=np.ascontiguousarray(rprm[inner_rows]).reshape(-1, 4),
        cross_ptr=np.asarray(cross_ptr, dtype=np.int64),
        cross_ab=np.ascontiguousarray(np.concatenate(cross_ab), dtype=np.int64).reshape(-1, 2),
        cross_prm=np.ascontiguousarray(rprm[cross_rows]).reshape(-1, 4),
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
    """The state vector in the kernel's layout, component by component (a new array)."""
    u = np.empty(6 * n + 13)
    u[: 3 * n] = y[: 3 * n].reshape(n, 3).T.ravel()
    u[3 * n: 6 * n] = y[3 * n: 6 * n].reshape(n, 3).T.ravel()
    u[6 * n:] = y[6 * n:]
    return u


def from_kernel(u: np.ndarray, n: int) -> np.ndarray:
    """The state vector ``y`` (forces.py layout) from the kernel's layout (a new array)."""
    return np.concatenate([u[: 3 * n].reshape(3, n).T.ravel(), u[3 * n: 6 * n].reshape(3, n).T.ravel(), u[6 * n:]])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _tension(ext, ldot, prm, row):
    # eq. (16): full stiffness in tension, alpha times it in compression, damping either way.
    k = prm[row, 1] if ext >= 0.0 else prm[row, 2]
    return k * ext + prm[row, 3] * ldot


@nb.njit(cache=True, error_model="numpy")
def _band_forces(t, z, n, p0, p1, band_offset, band_lo, band_hi, band_prm, base, tb):
    """Force on the lower end of every band slot part t's particles p0..p1 need, into tb[t] [N]."""
    xs = z[0:n]
    ys = z[n:2 * n]
    zs = z[2 * n:3 * n]
    us = z[3 * n:4 * n]
    vs = z[4 * n:5 * n]
    ws = z[5 * n:6 * n]
    for b in range(band_offset.size):
        off = band_offset[b]
        l0 = band_prm[b, 0]
        kt = band_prm[b, 1]
        kc = band_prm[b, 2]
        cc = band_prm[b, 3]
        pad = band_prm[b, 4]
        tx = tb[t, b, 0]
        ty = tb[t, b, 1]
        tz = tb[t, b, 2]
        for s in range(max(band_lo[b], p0 - off), min(band_hi[b], p1)):
            p = nb.uint64(s)
            q = nb.uint64(s + off)
            r = nb.uint64(s + base)
            dx = xs[q] - xs[p]
            dy = ys[q] - ys[p]
            dz = zs[q] - zs[p]
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / (length + pad[p])
            ex = dx * inv
            ey = dy * inv
            ez = dz * inv
            ldot = ex * (us[q] - us[p]) + ey * (vs[q] - vs[p]) + ez * (ws[q] - ws[p])
            ext = length - l0[p]
            k_tension = kt[p]
            k_compression = kc[p]  # both loaded, then selected: a load under a branch stops vectorizing
            f = (k_tension if ext >= 0.0 else k_compression) * ext + cc[p] * ldot
            tx[r] = f * ex
            ty[r] = f * ey
            tz[r] = f * ez


@nb.njit(cache=True, error_model="numpy")
def _collect(t, n, p0, p1, band_offset, base, tb, ext_f, force):
    """force [N] of particles p0..p1 = external force + what each band's slots give them."""
    for c in range(3):
        fc = force[c * n:(c + 1) * n]
        ec = ext_f[c]
        for s in range(p0, p1):
            fc[nb.uint64(s)] = ec[nb.uint64(s)]
    for b in range(band_offset.size):
        off = band_offset[b]
        for c in range(3):
            fc = force[c * n:(c + 1) * n]
            tc = tb[t, b, c]
            for s in range(p0, p1):
                fc[nb.uint64(s)] += tc[nb.uint64(s + base)] - tc[nb.uint64(s + base - off)]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _spring(z, n, a, b, prm, row):
    """Force [N] on end a of the spring a-b, parameters prm[row] (l0, k, alpha k, c)."""
    dx = z[b] - z[a]
    dy = z[n + b] - z[n + a]
    dz = z[2 * n + b] - z[2 * n + a]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1.0 / length
    ex = dx * inv
    ey = dy * inv
    ez = dz * inv
    ldot = ex * (z[3 * n + b] - z[3 * n + a]) + ey * (z[4 * n + b] - z[4 * n + a]) + ez * (z[5 * n + b] - z[5 * n + a])
    f = _tension(length - prm[row, 0], ldot, prm, row)
    return f * ex, f * ey, f * ez


@nb.njit(cache=True, error_model="numpy")
def _irregular_forces(t, z, n, force, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm):
    """The springs outside the bands, one by one: part t's inner springs and its ends of crossing ones."""
    for s in range(inner_ptr[t], inner_ptr[t + 1]):
        a = inner_ab[s, 0]
        b = inner_ab[s, 1]
        fx, fy, fz = _spring(z, n, a, b, inner_prm, s)
        force[a] += fx
        force[n + a] += fy
        force[2 * n + a] += fz
        force[b] -= fx
        force[n + b] -= fy
        force[2 * n + b] -= fz
    for s in range(cross_ptr[t], cross_ptr[t + 1]):
        a = cross_ab[s, 0]
        fx, fy, fz = _spring(z, n, a, cross_ab[s, 1], cross_prm, s)
        force[a] += fx
        force[n + a] += fy
        force[2 * n + a] += fz


@nb.njit(cache=True, error_model="numpy")
def _link_forces(t, z, n, force, link_ptr, link_p, link_attach, link_prm, body_part):
    """Part t's tethers: particle p to a point fixed in the body. Their force and torque on the body
    into body_part[t]; the body's rotation matrix from its quaternion.

    Two passes: each leg's force first (legs are independent, so the CPU overlaps them), then the
    sums in leg order, many legs sharing a particle."""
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
    m0 = link_ptr[t]
    m1 = link_ptr[t + 1]
    leg_f = np.empty((3, m1 - m0))
    for m in range(m0, m1):
        a = link_p[m]
        ax, ay, az = link_attach[m, 0], link_attach[m, 1], link_attach[m, 2]
        # omega x a (body frame), then both rotated to inertial.
        ux = wy * az - wz * ay
        uy = wz * ax - wx * az
        uz = wx * ay - wy * ax
        dx = rx + c00 * ax + c01 * ay + c02 * az - z[a]
        dyy = ry + c10 * ax + c11 * ay + c12 * az - z[n + a]
        dz = rz + c20 * ax + c21 * ay + c22 * az - z[2 * n + a]
        length = math.sqrt(dx * dx + dyy * dyy + dz * dz)
        inv = 1.0 / length
        ex = dx * inv
        ey = dyy * inv
        ez = dz * inv
        ldot = (ex * (vbx + c00 * ux + c01 * uy + c02 * uz - z[3 * n + a])
                + ey * (vby + c10 * ux + c11 * uy + c12 * uz - z[4 * n + a])
                + ez * (vbz + c20 * ux + c21 * uy + c22 * uz - z[5 * n + a]))
        tension = _tension(length - link_prm[m, 0], ldot, link_prm, m)
        leg_f[0, m - m0] = tension * ex
        leg_f[1, m - m0] = tension * ey
        leg_f[2, m - m0] = tension * ez
    fbx = 0.0
    fby = 0.0
    fbz = 0.0
    tbx = 0.0
    tby = 0.0
    tbz = 0.0
    for m in range(m0, m1):
        a = link_p[m]
        ax, ay, az = link_attach[m, 0], link_attach[m, 1], link_attach[m, 2]
        flx = leg_f[0, m - m0]
        fly = leg_f[1, m - m0]
        flz = leg_f[2, m - m0]
        force[a] += flx
        force[n + a] += fly
        force[2 * n + a] += flz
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
def _rk_update(stage, i0, i1, y, z_out, k, rate, rate_shift, dt):
    """Runge-Kutta-Gill for entries i0..i1 at rates dy/dt ``rate[i + rate_shift]``: keep stage
    ``stage``'s increment and form the next stage's state (or, after the last stage, the new y).
    The four loops differ only in the stage's formula and stay written out, one per stage: a hot
    loop that calls a helper with array arguments is many times slower in numba."""
    k0 = k[0]
    k1 = k[1]
    k2 = k[2]
    if stage == 0:
        for s in range(i0, i1):
            i = nb.uint64(s)
            a = dt * rate[nb.uint64(s + rate_shift)]
            k0[i] = a
            z_out[i] = y[i] + GILL_A21 * a
    elif stage == 1:
        for s in range(i0, i1):
            i = nb.uint64(s)
            a = dt * rate[nb.uint64(s + rate_shift)]
            k1[i] = a
            z_out[i] = y[i] + GILL_A31 * k0[i] + GILL_A32 * a
    elif stage == 2:
        for s in range(i0, i1):
            i = nb.uint64(s)
            a = dt * rate[nb.uint64(s + rate_shift)]
            k2[i] = a
            z_out[i] = y[i] + GILL_A42 * k1[i] + GILL_A43 * a
    else:
        for s in range(i0, i1):
            i = nb.uint64(s)
            y[i] = y[i] + B1 * k0[i] + B2 * k1[i] + B3 * k2[i] + B4 * (dt * rate[nb.uint64(s + rate_shift)])


@nb.njit(cache=True, error_model="numpy")
def _rk_particles(stage, n, p0, p1, z, force, inv_m, y, z_out, k, dt):
    """As _rk_update for particles p0..p1, whose rates are the velocities (positions) and force / mass
    (velocities; ``force`` becomes the acceleration)."""
    for c in range(3):
        fc = force[c * n:(c + 1) * n]
        for s in range(p0, p1):
            fc[nb.uint64(s)] *= inv_m[nb.uint64(s)]
    for c in range(3):
        _rk_update(stage, c * n + p0, c * n + p1, y, z_out, k, z, 3 * n, dt)
    for c in range(3, 6):
        _rk_update(stage, c * n + p0, c * n + p1, y, z_out, k, force, -3 * n, dt)


@nb.njit(cache=True, error_model="numpy")
def _part_forces(t, z, n, part_ptr, band_offset, band_lo, band_hi, band_prm, base, tb, inner_ptr, inner_ab, inner_prm,
                 cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, ext_f, force, body_part):
    """Force [N] on part t's particles at state z (external + springs + tethers), into ``force``;
    the part's tether force and torque on the body into ``body_part[t]``."""
    p0 = part_ptr[t]
    p1 = part_ptr[t + 1]
    _band_forces(t, z, n, p0, p1, band_offset, band_lo, band_hi, band_prm, base, tb)
    _collect(t, n, p0, p1, band_offset, base, tb, ext_f, force)
    _irregular_forces(t, z, n, force, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm)
    _link_forces(t, z, n, force, link_ptr, link_p, link_attach, link_prm, body_part)


@nb.njit(cache=True, error_model="numpy")
def _part_stage(t, stage, z, z_out, y, k, force, dt, n, part_ptr, band_offset, band_lo, band_hi, band_prm, base,
                tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach,
                link_prm, inv_m, ext_f, body_part):
    _part_forces(t, z, n, part_ptr, band_offset, band_lo, band_hi, band_prm, base, tb, inner_ptr, inner_ab,
                 inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, ext_f, force,
                 body_part)
    _rk_particles(stage, n, part_ptr[t], part_ptr[t + 1], z, force, inv_m, y, z_out, k, dt)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _parts_parallel(stage, z, z_out, y, k, force, dt, n, part_ptr, band_offset, band_lo, band_hi, band_prm, base,
                    tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p,
                    link_attach, link_prm, inv_m, ext_f, body_part):
    for t in nb.prange(part_ptr.size - 1):
        _part_stage(t, stage, z, z_out, y, k, force, dt, n, part_ptr, band_offset, band_lo, band_hi, band_prm,
                    base, tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p,
                    link_attach, link_prm, inv_m, ext_f, body_part)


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
    _rk_update(stage, o, o + 13, y, z_out, k, d, 0, dt)


@nb.njit(cache=True, error_model="numpy")
def _band_buffers(n, n_parts, band_offset):
    """(base, per-part band slot forces): entries [0, base) stay zero, so that slot p - offset is
    always an index."""
    base = 0
    for b in range(band_offset.size):
        base = max(base, band_offset[b])
    return base, np.zeros((n_parts, band_offset.size, 3, n + base))


@nb.njit(cache=True, error_model="numpy")
def _advance(u, nsteps, dt, part_ptr, band_offset, band_lo, band_hi, band_prm, inner_ptr, inner_ab, inner_prm,
             cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m, body_mass, inertia,
             ext_f, ext_fb, ext_tb, parallel):
    n = inv_m.size
    size = u.size
    n_parts = part_ptr.size - 1
    k = np.empty((3, size))
    d = np.empty(size)
    force = np.empty(3 * n)
    base, tb = _band_buffers(n, n_parts, band_offset)
    za = np.empty(size)
    zb = np.empty(size)
    body_part = np.zeros((n_parts, 6))
    o = 6 * n
    for _ in range(nsteps):
        for stage in range(4):
            # Stage states: u -> za -> zb -> za -> u (a stage never writes the state it reads).
            z = u if stage == 0 else (zb if stage == 2 else za)
            z_out = zb if stage == 1 else za
            if parallel:
                _parts_parallel(stage, z, z_out, u, k, force, dt, n, part_ptr, band_offset, band_lo, band_hi,
                                band_prm, base, tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm,
                                link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, body_part)
            else:
                for t in range(n_parts):
                    _part_stage(t, stage, z, z_out, u, k, force, dt, n, part_ptr, band_offset, band_lo, band_hi,
                                band_prm, base, tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm,
                                link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, body_part)
            _body(stage, z, z_out, u, k, d, dt, n, body_mass, inertia, ext_fb, ext_tb, body_part)
        qn = 1.0 / math.sqrt(u[o + 6] ** 2 + u[o + 7] ** 2 + u[o + 8] ** 2 + u[o + 9] ** 2)
        for i in range(4):
            u[o + 6 + i] *= qn
    return u


def _ext(model: Model, ext_f, ext_body_f, ext_body_torque_b):
    n = model.n_particles
    ef = (np.zeros((3, n)) if ext_f is None
          else np.ascontiguousarray(np.reshape(np.asarray(ext_f, dtype=np.float64), (n, 3)).T))
    eb = np.zeros(3) if ext_body_f is None else np.ascontiguousarray(ext_body_f, dtype=np.float64)
    et = np.zeros(3) if ext_body_torque_b is None else np.ascontiguousarray(ext_body_torque_b, dtype=np.float64)
    return ef, eb, et


def default_parallel(model: Model) -> bool:
    """Whether advance() uses two threads when not told: a large enough model and two numba threads."""
    return model.n_particles >= PARALLEL_MIN_PARTICLES and nb.get_num_threads() >= 2


def advance(y: np.ndarray, dt: float, nsteps: int, model: Model, ext_f=None, ext_body_f=None,
            ext_body_torque_b=None, *, parallel: bool | None = None) -> np.ndarray:
    """``nsteps`` Runge-Kutta-Gill steps of ``dt`` [s] (compiled); returns the new state (a new array).

    ``ext_f`` is the force on each particle (N, 3) [N], ``ext_body_f`` the force on the body (3,)
    [N, inertial], ``ext_body_torque_b`` the torque on it (3,) [N m, body frame]. ``parallel`` runs
    the two parts on two threads (None: :func:`default_parallel`); the result is the same bit for
    bit either way.
    """
    lay = layout(model)
    n = model.n_particles
    if parallel is None:
        parallel = default_parallel(model)
    u = _advance(to_kernel(np.asarray(y, dtype=np.float64), n), int(nsteps), float(dt), lay.part_ptr,
                 lay.band_offset, lay.band_lo, lay.band_hi, lay.band_prm, lay.inner_ptr, lay.inner_ab, lay.inner_prm,
                 lay.cross_ptr, lay.cross_ab, lay.cross_prm, lay.link_ptr, lay.link_p, lay.link_attach_b,
                 lay.link_prm, lay.inv_m, model.body_mass_kg, model.body_inertia_kg_m2,
                 *_ext(model, ext_f, ext_body_f, ext_body_torque_b), bool(parallel))
    return from_kernel(u, n)


# ---- velocity Verlet ------------------------------------------------------------------
#
# One force evaluation per step: kick half a step with the force at the step's start, drift
# a whole step, evaluate the force at the new positions, kick the second half. Damping needs
# a velocity where the force is evaluated; it is taken at the predicted v + dt a (second
# order, the scheme stays explicit). The body's rotation is a free-rigid-body flow split into
# rotations about its principal axes (symmetric, so second order and exactly orthogonal),
# between half kicks of its body-frame angular momentum by the tether and thruster torques.
#
# The internal forces at the state's time (springs and tethers, without the external ones)
# are carried from call to call in ``carry`` (3 N particle forces component by component,
# then the body's force [N, inertial] and torque [N m, body frame]): the external forces may
# change between calls, at the edges of their holds, and each kick adds the held value, so an
# impulse is the hold's force times its length exactly. A checkpoint keeps ``carry`` with the
# state, which makes a resumed run the same bit for bit.
#
# Each step runs the two parts side by side as the Runge-Kutta stages do: a part evaluates
# its particles' forces from the evaluation state ``z`` (positions and predicted velocities
# of every particle, the body's predicted state), finishes their step, and starts the next
# one into the other buffer. The body follows on one thread.

VERLET_PRE, VERLET_MID, VERLET_LAST = 0, 1, 2


@nb.njit(cache=True, error_model="numpy")
def _verlet_particles(mode, n, p0, p1, z_out, u, force, carry, inv_m, ext_f, dt):
    """Particles p0..p1: finish the step with the new internal ``force`` (unless ``mode`` is
    VERLET_PRE, where ``carry`` already holds it), keep it in ``carry``, and unless VERLET_LAST
    kick and drift into the next step, writing its evaluation state into ``z_out``.

    ``u`` holds the positions and, between steps, the half-step velocities."""
    h = 0.5 * dt
    for c in range(3):
        fc = force[c * n:(c + 1) * n]
        cc = carry[c * n:(c + 1) * n]
        ec = ext_f[c]
        xs = u[c * n:(c + 1) * n]
        vs = u[(c + 3) * n:(c + 4) * n]
        zx = z_out[c * n:(c + 1) * n]
        zv = z_out[(c + 3) * n:(c + 4) * n]
        if mode != VERLET_PRE:
            for s in range(p0, p1):
                i = nb.uint64(s)
                cc[i] = fc[i]
        if mode == VERLET_LAST:
            for s in range(p0, p1):
                i = nb.uint64(s)
                vs[i] = vs[i] + h * ((cc[i] + ec[i]) * inv_m[i])
        else:
            for s in range(p0, p1):
                i = nb.uint64(s)
                a = (cc[i] + ec[i]) * inv_m[i]
                v = vs[i] if mode == VERLET_PRE else vs[i] + h * a
                vh = v + h * a
                x = xs[i] + dt * vh
                vs[i] = vh
                xs[i] = x
                zx[i] = x
                zv[i] = vh + h * a


@nb.njit(cache=True, error_model="numpy")
def _verlet_part(t, mode, z, z_out, u, force, carry, dt, n, part_ptr, band_offset, band_lo, band_hi, band_prm, base,
                 tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach,
                 link_prm, inv_m, ext_f, zero_f, body_part):
    if mode != VERLET_PRE:
        _part_forces(t, z, n, part_ptr, band_offset, band_lo, band_hi, band_prm, base, tb, inner_ptr, inner_ab,
                     inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, zero_f,
                     force, body_part)
    _verlet_particles(mode, n, part_ptr[t], part_ptr[t + 1], z_out, u, force, carry, inv_m, ext_f, dt)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _verlet_parts_parallel(mode, z, z_out, u, force, carry, dt, n, part_ptr, band_offset, band_lo, band_hi,
                           band_prm, base, tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm,
                           link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, zero_f, body_part):
    for t in nb.prange(part_ptr.size - 1):
        _verlet_part(t, mode, z, z_out, u, force, carry, dt, n, part_ptr, band_offset, band_lo, band_hi, band_prm,
                     base, tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p,
                     link_attach, link_prm, inv_m, ext_f, zero_f, body_part)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _free_rotation(q, pi, axis, tau, inertia):
    """The free rigid body's flow about principal ``axis`` for ``tau`` [s]: the body-frame angular
    momentum ``pi`` turns by -theta about the axis and the attitude by +theta, theta = tau pi_a / I_a."""
    theta = tau * pi[axis] / inertia[axis]
    c = math.cos(theta)
    s = math.sin(theta)
    j = (axis + 1) % 3
    k = (axis + 2) % 3
    pj = pi[j]
    pk = pi[k]
    pi[j] = c * pj + s * pk
    pi[k] = c * pk - s * pj
    # q <- q (x) (cos theta/2, sin theta/2 e_axis)
    ch = math.cos(0.5 * theta)
    sh = math.sin(0.5 * theta)
    w, x, y, zq = q[0], q[1], q[2], q[3]
    if axis == 0:
        q[0] = w * ch - x * sh
        q[1] = x * ch + w * sh
        q[2] = y * ch + zq * sh
        q[3] = zq * ch - y * sh
    elif axis == 1:
        q[0] = w * ch - y * sh
        q[1] = x * ch - zq * sh
        q[2] = y * ch + w * sh
        q[3] = zq * ch + x * sh
    else:
        q[0] = w * ch - zq * sh
        q[1] = x * ch + y * sh
        q[2] = y * ch - x * sh
        q[3] = zq * ch + w * sh


@nb.njit(cache=True, error_model="numpy")
def _verlet_body(mode, z_out, u, carry, dt, n, body_mass, inertia, ext_fb, ext_tb, body_part):
    """The body as :func:`_verlet_particles` does the particles: its internal force and torque are
    the parts' tether forces summed in part order; between steps ``u`` holds its half-step
    velocity and angular velocity (the angular momentum after the free rotation, over I)."""
    o = 6 * n
    cb = 3 * n
    h = 0.5 * dt
    if mode != VERLET_PRE:
        for c in range(6):
            acc = 0.0
            for t in range(body_part.shape[0]):
                acc += body_part[t, c]
            carry[cb + c] = acc
    f = np.empty(3)
    tq = np.empty(3)
    for c in range(3):
        f[c] = carry[cb + c] + ext_fb[c]
        tq[c] = carry[cb + 3 + c] + ext_tb[c]
    if mode == VERLET_LAST:
        for c in range(3):
            u[o + 3 + c] += h * f[c] / body_mass
            u[o + 10 + c] += h * tq[c] / inertia[c]
        return
    pi = np.empty(3)
    for c in range(3):
        v = u[o + 3 + c] if mode == VERLET_PRE else u[o + 3 + c] + h * f[c] / body_mass
        vh = v + h * f[c] / body_mass
        u[o + 3 + c] = vh
        u[o + c] += dt * vh
        w = u[o + 10 + c] if mode == VERLET_PRE else u[o + 10 + c] + h * tq[c] / inertia[c]
        pi[c] = inertia[c] * w + h * tq[c]
    q = u[o + 6:o + 10]
    _free_rotation(q, pi, 0, h, inertia)
    _free_rotation(q, pi, 1, h, inertia)
    _free_rotation(q, pi, 2, dt, inertia)
    _free_rotation(q, pi, 1, h, inertia)
    _free_rotation(q, pi, 0, h, inertia)
    qn = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for c in range(4):
        q[c] *= qn
        z_out[o + 6 + c] = q[c]
    for c in range(3):
        u[o + 10 + c] = pi[c] / inertia[c]
        z_out[o + c] = u[o + c]
        z_out[o + 3 + c] = u[o + 3 + c] + h * f[c] / body_mass
        z_out[o + 10 + c] = u[o + 10 + c] + h * tq[c] / inertia[c]


@nb.njit(cache=True, error_model="numpy")
def _advance_verlet(u, carry, nsteps, dt, part_ptr, band_offset, band_lo, band_hi, band_prm, inner_ptr, inner_ab,
                    inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m,
                    body_mass, inertia, ext_f, ext_fb, ext_tb, parallel):
    n = inv_m.size
    size = u.size
    n_parts = part_ptr.size - 1
    force = np.empty(3 * n)
    zero_f = np.zeros((3, n))
    base, tb = _band_buffers(n, n_parts, band_offset)
    za = np.empty(size)
    zb = np.empty(size)
    body_part = np.zeros((n_parts, 6))
    for step in range(nsteps + 1):
        mode = VERLET_PRE if step == 0 else (VERLET_LAST if step == nsteps else VERLET_MID)
        # Evaluation states alternate between two buffers: a part never writes the one it reads.
        z = za if step % 2 == 1 else zb
        z_out = zb if step % 2 == 1 else za
        if parallel:
            _verlet_parts_parallel(mode, z, z_out, u, force, carry, dt, n, part_ptr, band_offset, band_lo, band_hi,
                                   band_prm, base, tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab,
                                   cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, zero_f,
                                   body_part)
        else:
            for t in range(n_parts):
                _verlet_part(t, mode, z, z_out, u, force, carry, dt, n, part_ptr, band_offset, band_lo, band_hi,
                             band_prm, base, tb, inner_ptr, inner_ab, inner_prm, cross_ptr, cross_ab, cross_prm,
                             link_ptr, link_p, link_attach, link_prm, inv_m, ext_f, zero_f, body_part)
        _verlet_body(mode, z_out, u, carry, dt, n, body_mass, inertia, ext_fb, ext_tb, body_part)
    return u, carry


def _kernel_args(model: Model):
    lay = layout(model)
    return (lay.part_ptr, lay.band_offset, lay.band_lo, lay.band_hi, lay.band_prm, lay.inner_ptr, lay.inner_ab,
            lay.inner_prm, lay.cross_ptr, lay.cross_ab, lay.cross_prm, lay.link_ptr, lay.link_p, lay.link_attach_b,
            lay.link_prm, lay.inv_m, model.body_mass_kg, model.body_inertia_kg_m2)


def internal_forces(y: np.ndarray, model: Model) -> np.ndarray:
    """The ``carry`` of :func:`advance_verlet` at state ``y``: springs' and tethers' forces on the
    particles [N] (component by component), the body's force [N, inertial] and torque [N m, body frame],
    with the velocities of ``y`` in the damping."""
    n = model.n_particles
    carry = np.zeros(3 * n + 6)
    u = to_kernel(np.asarray(y, dtype=np.float64), n)
    _internal_forces(u, carry, *_kernel_args(model)[:16])  # the evaluation state is u itself
    return carry


@nb.njit(cache=True, error_model="numpy")
def _internal_forces(z, carry, part_ptr, band_offset, band_lo, band_hi, band_prm, inner_ptr, inner_ab, inner_prm,
                     cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, inv_m):
    n = inv_m.size
    n_parts = part_ptr.size - 1
    zero_f = np.zeros((3, n))
    base, tb = _band_buffers(n, n_parts, band_offset)
    body_part = np.zeros((n_parts, 6))
    force = np.empty(3 * n)
    for t in range(n_parts):
        _part_forces(t, z, n, part_ptr, band_offset, band_lo, band_hi, band_prm, base, tb, inner_ptr, inner_ab,
                     inner_prm, cross_ptr, cross_ab, cross_prm, link_ptr, link_p, link_attach, link_prm, zero_f,
                     force, body_part)
    carry[:3 * n] = force
    for c in range(6):
        acc = 0.0
        for t in range(n_parts):
            acc += body_part[t, c]
        carry[3 * n + c] = acc


def advance_verlet(y: np.ndarray, carry: np.ndarray, dt: float, nsteps: int, model: Model, ext_f=None,
                   ext_body_f=None, ext_body_torque_b=None, *, parallel: bool | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``nsteps`` velocity-Verlet steps of ``dt`` [s] (compiled) from state ``y`` with its internal
    forces ``carry`` (:func:`internal_forces`); returns the new state and its ``carry`` (new arrays).

    External forces as :func:`advance`, held over the call; the result is the same bit for bit on
    one thread or two.
    """
    n = model.n_particles
    if parallel is None:
        parallel = default_parallel(model)
    u, c = _advance_verlet(to_kernel(np.asarray(y, dtype=np.float64), n), np.array(carry, dtype=np.float64),
                           int(nsteps), float(dt), *_kernel_args(model),
                           *_ext(model, ext_f, ext_body_f, ext_body_torque_b), bool(parallel))
    return from_kernel(u, n), c
