"""The MPM sail mesh: particles, springs and tethers from plain geometric parameters.

The square membrane (corners at ``half_diagonal_m`` from the spin axis, a
circular hole of radius ``attachment_radius_m``) is meshed on a polar-square
grid: ``4 * resolution`` radial lines from the hole to the square's edge, each
cut into ``resolution`` equal segments. Radial lines are mesh lines (the FMM's
hinged lines, docs/model.md section 1), the corners are nodes and the hole's edge
is a circle. Each grid cell is split into two triangles; the springs are the
triangles' edges.

With ``hub_grading`` (off by default: docs/validation.md) the rings near the
hole carry fewer radial lines. A triangle's highest frequency goes as sqrt(E / rho) / L_min, so the
uniform grid's step is set by the short circumferential edges of its innermost
ring (2 pi ra / (4 n) against radial edges of (r_edge - ra) / n). The rule
(:func:`ring_strides`): ring i keeps every 2^k-th radial line, k the smallest
integer that makes its circumferential spacing at least the grid's shortest
radial spacing; k never grows outward, steps by at most one between rings (2:1
transitions), and leaves an even number of columns per quarter panel, at least
``MIN_HUB_COLUMNS``, so each panel stays mirror-symmetric about its centre line
and its hinge ring keeps room for the tethers' bridles. A transition cell between a
coarse pair a, b and the fine c, m, d outside it is cut into (a, m, c), (a, b, m),
(b, d, m). Every node still lies on a radial line of the uniform grid.

With ``split_quadrants`` the membrane is four quarter panels, each carrying
one corner and its tip mass, with the seams between them (the radial lines to
the edge midpoints) duplicated and not joined: the second-stage deployment
needs panels that can be gathered into the first stage's cross independently.

Masses are lumped: each triangle gives a third of its membrane mass to each
vertex; patches (solar cells, steering devices) are sampled on a fine grid of
points whose mass is shared bilinearly among the four nodes of the uniform grid's
cell holding the point (on a graded ring, a node the ring lacks passes its share
to the ring's nodes either side); tip masses sit on the corner nodes; each tether is a
four-legged bridle (see ``build_mesh``) and half of each leg's mass goes to
its membrane node, half to the main body.

Spring constants (eq. 16's K) follow from virtual work on each triangle with
a diagonal elasticity: the stress along a spring depends only on the strain
along it, the element's volume is shared equally by its three edges, and the
one modulus is fixed by matching the continuum's strain energy under an
isotropic in-plane strain, E/(1 - nu) per unit of 2 V eps^2 / 2. That gives a
triangle's contribution ``k_i = 2 E h A / (3 (1 - nu) L_i^2)`` to edge i.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Patches are sampled on this many points per side to lump their mass; fine
# enough that the lumped first and second moments do not depend on it.
PATCH_SAMPLES_PER_SIDE = 24
# The hub grading leaves every ring at least this many columns per quarter panel: the hole's
# ring is the panel's hinge line, held by its tethers' bridles (8 tethers per panel for IKAROS);
# with 2 columns a panel's hinge has one node between its seams, the bridles pile onto it and the
# load path to the tethers changes (docs/validation.md, "Mesh: the hub grading").
MIN_HUB_COLUMNS = 4


@dataclass(frozen=True)
class PatchGeometry:
    """One rectangle of extra areal mass along a ray (all copies listed separately)."""

    azimuth_rad: float
    r_in_m: float
    r_out_m: float
    width_m: float
    areal_density_kg_m2: float


@dataclass(frozen=True)
class SailGeometry:
    """Plain geometric and mass parameters of the craft, as the MPM needs them (SI)."""

    half_diagonal_m: float
    corner_azimuth_rad: float
    attachment_radius_m: float
    membrane_areal_density_kg_m2: float
    membrane_eh_n_m: float  # Young's modulus times thickness [N/m]
    poisson_ratio: float
    tip_mass_kg: float
    patches: tuple[PatchGeometry, ...]
    tether_count: int
    tether_mass_kg: float
    tether_axial_stiffness_n: float  # EA [N]
    body_mass_kg: float
    body_radius_m: float
    body_height_m: float
    body_ix_kg_m2: float
    body_iz_kg_m2: float


@dataclass(frozen=True)
class Mesh:
    """The particles, springs and tethers of one MPM model (reference, deployed configuration)."""

    x0: np.ndarray  # (N, 3) particle positions [m], sail plane z = 0
    mass: np.ndarray  # (N,) particle masses [kg]
    triangles: np.ndarray  # (T, 3) particle indices
    springs: np.ndarray  # (S, 2) particle indices
    spring_l0: np.ndarray  # (S,) natural lengths [m]
    spring_k: np.ndarray  # (S,) spring constants at full membrane stiffness [N/m]
    quadrant: np.ndarray  # (N,) quarter panel 0..3 of each particle
    arm_azimuth_rad: np.ndarray  # (4,) azimuth of each panel's corner (its arm in the cross)
    ring: np.ndarray  # (N,) radial index, 0 at the hole's edge
    corner_nodes: np.ndarray  # (4,) the tip-mass particles
    tether_node: np.ndarray  # (n_legs,) membrane end of each tether leg
    tether_attach_b: np.ndarray  # (n_legs, 3) body end of each leg, body frame [m]
    tether_l0: np.ndarray  # (n_legs,) [m]
    tether_k: np.ndarray  # (n_legs,) (EA / 2) / L0 [N/m]
    body_mass_kg: float  # including the tethers' body halves
    body_inertia_kg_m2: np.ndarray  # (3,) principal inertia (Ix, Iy, Iz) incl. tether halves
    attachment_radius_m: float


def square_edge_radius(theta: np.ndarray, half_diagonal: float, corner_azimuth: float) -> np.ndarray:
    """Distance [m] from the centre to the square's edge along azimuth ``theta`` [rad]."""
    # Angle from the nearest edge normal (normals lie half-way between corners).
    d = np.mod(theta - corner_azimuth, math.pi / 2) - math.pi / 4
    return half_diagonal / math.sqrt(2.0) / np.cos(d)


def _grid_point(g: SailGeometry, s: np.ndarray, theta: np.ndarray) -> np.ndarray:
    r_edge = square_edge_radius(theta, g.half_diagonal_m, g.corner_azimuth_rad)
    r = g.attachment_radius_m + s * (r_edge - g.attachment_radius_m)
    return np.stack([r * np.cos(theta), r * np.sin(theta), np.zeros_like(r)], axis=-1)


def ring_strides(resolution: int, attachment_radius_m: float, half_diagonal_m: float,
                 hub_grading: bool = True) -> np.ndarray:
    """(resolution + 1,) column stride of each ring: ring i carries every ``strides[i]``-th radial line.

    All ones without ``hub_grading``. With it, the rule of the module docstring: the stride
    is the smallest power of two whose circumferential spacing on the ring is at least the
    shortest radial spacing of the grid. Both are taken on the edge-midpoint ray, where the
    ring is closest to the hole and the radial lines are shortest (the stiffest place).
    """
    n = resolution
    out = np.ones(n + 1, dtype=np.int64)
    if not hub_grading:
        return out
    r_mid = half_diagonal_m / math.sqrt(2.0)  # the square's edge midpoint: its closest point
    radial = (r_mid - attachment_radius_m) / n
    r_ring = attachment_radius_m + np.arange(n + 1) / n * (r_mid - attachment_radius_m)
    circ = 2.0 * r_ring * math.sin(math.pi / (4 * n))  # chord between neighbouring radial lines
    # (A spacing equal to the radial one within rounding counts as reaching it.)
    k = np.maximum(np.ceil(np.log2(radial / circ) - 1e-12), 0).astype(np.int64)
    # An even number of columns per panel (mirror symmetry): 2^k must divide n / 2; and at
    # least MIN_HUB_COLUMNS of them, so the hinge ring keeps its bridle points apart.
    k_max = 0
    while (n // 2) % (2 ** (k_max + 1)) == 0 and n // 2 ** (k_max + 1) >= MIN_HUB_COLUMNS:
        k_max += 1
    k = np.minimum(k, k_max)
    k = np.minimum.accumulate(k)  # never coarser outward
    k[n] = 0  # the outer ring holds the corners (tip masses) and the edge: always the full grid
    for i in range(n - 1, -1, -1):  # 2:1 transitions: at most one level per ring
        k[i] = min(k[i], k[i + 1] + 1)
    out[:] = 2**k
    return out


def node_count(strides: np.ndarray, split_quadrants: bool) -> int:
    """Particles of a mesh with these ring strides (see :func:`ring_strides`)."""
    n = strides.size - 1
    per_panel = n // strides  # columns per quarter panel on each ring
    return int(np.sum(4 * per_panel + (4 if split_quadrants else 0)))


def build_mesh(g: SailGeometry, resolution: int, *, split_quadrants: bool = False,
               hub_grading: bool = False) -> Mesh:
    """Mesh the sail of ``g`` with ``4 * resolution`` radial lines and ``resolution`` rings of cells.

    ``resolution`` must be even (>= 2) so that the edge midpoints, where the
    quarter panels meet, are radial lines of the grid. Without ``hub_grading`` the
    particle count is ``(resolution + 1) * 4 * resolution`` (plus ``4 * (resolution + 1)``
    seam duplicates with ``split_quadrants``); with it the rings near the hole carry
    fewer lines (:func:`ring_strides`, :func:`node_count`).
    """
    if resolution < 2 or resolution % 2:
        raise ValueError(f"resolution must be an even integer >= 2; got {resolution}")
    n = resolution
    n_theta = 4 * n
    n_ring = n + 1
    half = n // 2
    stride = ring_strides(n, g.attachment_radius_m, g.half_diagonal_m, hub_grading)
    # Node keys: (ring i, global column j in [0, n_theta)) for a continuous membrane;
    # split panels own their seam columns, so the key carries the panel as well.
    ids: dict[tuple[int, int, int], int] = {}
    s_list, th_list, quad_list, ring_list = [], [], [], []

    def node(q: int, i: int, jl: int) -> int:
        j = q * n - half + jl  # global column, may be negative or >= n_theta before wrapping
        jw = j % n_theta
        key = (q if split_quadrants else -1, i, jw)
        if key not in ids:
            ids[key] = len(s_list)
            s_list.append(i / n)
            th_list.append(g.corner_azimuth_rad + 2 * math.pi * j / n_theta)
            quad_list.append(q)
            ring_list.append(i)
        return ids[key]

    # Number the nodes ring by ring (within each panel when split), each ring in column order:
    # the springs along a ring, across rings and on the cells' diagonals then join particles a
    # fixed index offset apart, which the kernel evaluates as vectorized bands (kernel.py).
    # A node keeps the panel and column of the first panel that reaches it, as when created
    # while triangulating.
    for q in range(4) if split_quadrants else ():
        for i in range(n_ring):
            for jl in range(0, n + 1, stride[i]):
                node(q, i, jl)
    for i in range(n_ring) if not split_quadrants else ():
        # n / 2 is a multiple of every stride, so a panel's local columns keep the ring's stride.
        for jw in range(0, n_theta, stride[i]):
            q = next(q for q in range(4) if (jw - q * n + half) % n_theta <= n)
            node(q, i, (jw - q * n + half) % n_theta)

    tris = []
    for q in range(4):
        for i in range(n):
            tris += _band_triangles(lambda ii, jl, q=q: node(q, ii, jl), i, n, int(stride[i]), int(stride[i + 1]))
    s = np.asarray(s_list)
    theta = np.asarray(th_list)
    x0 = _grid_point(g, s, theta)
    triangles = np.asarray(tris, dtype=np.int64)
    n_p = len(x0)

    # Membrane mass and spring constants by triangle.
    p0, p1, p2 = x0[triangles[:, 0]], x0[triangles[:, 1]], x0[triangles[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    mass = np.zeros(n_p)
    for c in range(3):
        np.add.at(mass, triangles[:, c], g.membrane_areal_density_kg_m2 * area / 3.0)
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    edge_area = np.concatenate([area, area, area])
    edges = np.sort(edges, axis=1)
    springs, inverse = np.unique(edges, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    l0 = np.linalg.norm(x0[springs[:, 1]] - x0[springs[:, 0]], axis=1)
    k = np.zeros(len(springs))
    np.add.at(k, inverse, 2.0 * g.membrane_eh_n_m * edge_area / (3.0 * (1.0 - g.poisson_ratio)))
    k /= l0**2

    # Patches: bilinear lumping of sample points on the (s, theta) grid.
    for p in g.patches:
        m = PATCH_SAMPLES_PER_SIDE
        u = (np.arange(m) + 0.5) / m
        along = p.r_in_m + u * (p.r_out_m - p.r_in_m)
        across = (u - 0.5) * p.width_m
        aa, cc = np.meshgrid(along, across, indexing="ij")
        px = aa * math.cos(p.azimuth_rad) - cc * math.sin(p.azimuth_rad)
        py = aa * math.sin(p.azimuth_rad) + cc * math.cos(p.azimuth_rad)
        dm = p.areal_density_kg_m2 * p.width_m * (p.r_out_m - p.r_in_m) / px.size
        _lump_points(g, n, stride, px.ravel(), py.ravel(), dm, ids, split_quadrants, mass)

    quadrant = np.asarray(quad_list, dtype=np.int64)
    ring = np.asarray(ring_list, dtype=np.int64)
    corner_nodes = np.asarray([node(q, n, half) for q in range(4)], dtype=np.int64)
    mass[corner_nodes] += g.tip_mass_kg
    arm = g.corner_azimuth_rad + np.arange(4) * math.pi / 2

    # Tethers: evenly spaced from the corner azimuths. Each is a bridle of four legs, from
    # the top and bottom edges of the body's rim to the two hole-edge nodes either side of
    # its azimuth: both nodes are then held in 3-D, so a panel flaps about the tangential
    # line through them (the FMM's hinge at ra) and cannot swing in-plane about one point.
    inner = np.nonzero(ring == 0)[0]
    spread = max(1, round(n / 8))  # columns either side: about +-11 degrees
    t_node, t_att = [], []
    for t in range(g.tether_count):
        phi = g.corner_azimuth_rad + 2 * math.pi * t / g.tether_count
        for side in (-1, 1):
            target = phi + side * spread * 2 * math.pi / n_theta
            # The uniform grid keeps its nodes as they always were (ties fall by rounding).
            node_id = int(inner[_nearest_azimuth(theta[inner], target, phi if hub_grading else None)])
            for z in (0.5 * g.body_height_m, -0.5 * g.body_height_m):
                t_node.append(node_id)
                t_att.append((g.body_radius_m * math.cos(phi), g.body_radius_m * math.sin(phi), z))
    t_node_a = np.asarray(t_node, dtype=np.int64)
    t_att_a = np.asarray(t_att, dtype=np.float64).reshape(-1, 3)
    t_l0 = np.linalg.norm(x0[t_node_a] - t_att_a, axis=1) if len(t_node) else np.zeros(0)
    # A leg carries a quarter of its tether's mass; the two legs to one node share its EA.
    t_k = 0.5 * g.tether_axial_stiffness_n / t_l0 if len(t_node) else np.zeros(0)
    leg_mass = 0.25 * g.tether_mass_kg
    np.add.at(mass, t_node_a, 0.5 * leg_mass)
    body_mass = g.body_mass_kg + 0.5 * leg_mass * t_node_a.size
    half_t = 0.5 * leg_mass
    ix = g.body_ix_kg_m2 + half_t * float(np.sum(t_att_a[:, 1] ** 2 + t_att_a[:, 2] ** 2))
    iy = g.body_ix_kg_m2 + half_t * float(np.sum(t_att_a[:, 0] ** 2 + t_att_a[:, 2] ** 2))
    iz = g.body_iz_kg_m2 + half_t * float(np.sum(t_att_a[:, 0] ** 2 + t_att_a[:, 1] ** 2))
    return Mesh(x0=x0, mass=mass, triangles=triangles, springs=springs.astype(np.int64), spring_l0=l0,
                spring_k=k, quadrant=quadrant, arm_azimuth_rad=arm, ring=ring, corner_nodes=corner_nodes,
                tether_node=t_node_a, tether_attach_b=t_att_a, tether_l0=t_l0, tether_k=t_k,
                body_mass_kg=body_mass, body_inertia_kg_m2=np.array([ix, iy, iz]),
                attachment_radius_m=g.attachment_radius_m)


def _band_triangles(node, i: int, n: int, f_in: int, f_out: int) -> list[tuple[int, int, int]]:
    """Triangles of one panel between rings i and i + 1 of strides ``f_in`` and ``f_out``.

    ``node(ring, local column)`` gives a particle; a panel's local columns run 0..n.
    """
    half = n // 2
    tris = []
    if f_in == f_out:
        for jl in range(0, n, f_in):
            a, b = node(i, jl), node(i, jl + f_in)
            c, d = node(i + 1, jl), node(i + 1, jl + f_in)
            # Mirror the cell diagonal about the panel's centre line so each panel is symmetric.
            if jl < half:
                tris += [(a, b, c), (b, d, c)]
            else:
                tris += [(a, b, d), (a, d, c)]
        return tris
    if f_in != 2 * f_out:
        raise ValueError(f"ring {i}: strides {f_in} -> {f_out}; only 2:1 transitions are meshed")
    for jl in range(0, n, f_in):
        # A coarse pair a, b and the fine c, m, d outside it: a fan about m, symmetric about
        # the cell's own centre line, so the panel stays mirror-symmetric whatever the column.
        # Vertices in the uniform cells' order (one orientation: the triangles' normals agree).
        a, b = node(i, jl), node(i, jl + f_in)
        c, m, d = node(i + 1, jl), node(i + 1, jl + f_out), node(i + 1, jl + f_in)
        tris += [(a, m, c), (a, b, m), (b, d, m)]
    return tris


def _nearest_azimuth(theta: np.ndarray, target: float, away_from: float | None) -> int:
    """Index of the azimuth in ``theta`` nearest ``target`` (the first of coincident ones); of two
    places equally near, either side of the target, the one farther from ``away_from`` (a
    tether's own azimuth), so that a bridle's two legs never meet on one node when the target
    falls half-way between two coarse hub nodes. ``away_from=None``: the first nearest, ties
    decided by rounding."""
    wrap = lambda a: np.abs(np.angle(np.exp(1j * a)))  # noqa: E731
    d = wrap(theta - target)
    best = int(np.argmin(d))
    if away_from is None:
        return best
    # Ties within rounding (azimuths are multiples of one column, computed in floating point),
    # at another place than the nearest: the target is half-way between two nodes.
    other = np.flatnonzero((d <= d[best] + 1e-9) & (wrap(theta - theta[best]) > 1e-9))
    if other.size and wrap(theta[other[0]] - away_from) > wrap(theta[best] - away_from):
        return int(other[0])
    return best


def _lump_points(g: SailGeometry, n: int, stride: np.ndarray, px: np.ndarray, py: np.ndarray, dm: float,
                 ids: dict, split: bool, mass: np.ndarray) -> None:
    """Add mass ``dm`` at each point, shared bilinearly among the four nodes of its cell of the
    uniform grid; on a ring of stride > 1 the share of a grid node the ring does not carry goes
    to the ring's two nodes either side of it, linearly in the column (as the ring's springs
    interpolate it). On the uniform grid this is plain bilinear lumping."""
    n_theta = 4 * n
    half = n // 2
    theta = np.arctan2(py, px)
    r = np.hypot(px, py)
    r_edge = square_edge_radius(theta, g.half_diagonal_m, g.corner_azimuth_rad)
    s = np.clip((r - g.attachment_radius_m) / (r_edge - g.attachment_radius_m), 0.0, 1.0) * n
    jf = np.mod(theta - g.corner_azimuth_rad, 2 * math.pi) / (2 * math.pi) * n_theta
    for si, ji in zip(s, jf):
        i0 = min(int(si), n - 1)
        j0 = int(ji) % n_theta
        fs, fj = si - i0, ji - int(ji)
        # The panel owning column j0's cell: cells j0..j0+1 lie within one panel.
        q = ((j0 + half) // n) % 4
        jl0 = (j0 + half) % n
        for di, wi in ((0, 1 - fs), (1, fs)):
            f = int(stride[i0 + di])
            for dj, wj in ((0, 1 - fj), (1, fj)):
                jl = jl0 + dj
                lo, rest = divmod(jl, f)
                if rest == 0:
                    mass[ids[_key(q, i0 + di, jl, n, split)]] += dm * wi * wj
                    continue
                # Not on this ring: shared by the ring's nodes at lo f and (lo + 1) f, which lie
                # in the same panel (n / 2 is a multiple of every stride).
                u = rest / f
                mass[ids[_key(q, i0 + di, lo * f, n, split)]] += dm * wi * wj * (1 - u)
                mass[ids[_key(q, i0 + di, (lo + 1) * f, n, split)]] += dm * wi * wj * u


def _key(q: int, i: int, jl: int, n: int, split: bool) -> tuple[int, int, int]:
    """The node key of ``build_mesh`` for panel q's local column jl on ring i."""
    return (q if split else -1, i, (q * n - n // 2 + jl) % (4 * n))
