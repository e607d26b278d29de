"""Mass model: the inertias the FMM needs, from the one spacecraft description.

Paper section 2.2, eqs. (5)-(6), written as sums over mass elements dm at radius r
from the spin axis (docs/model.md section 1):

- ``I1 = sum dm r^2``            (the sail's moment of inertia about Z),
- ``I2 = sum dm r (r - ra)``     (coupling of the first flap mode to the body),
- ``I3 = sum dm (r - ra)^2``     (the exact hinged-line flap inertia; the paper's
  FMM uses ``I2^2 / I1`` in its place, which is exact only when the sail mass sits at
  one radius or ra = 0; ``I3 >= I2^2 / I1`` always, by Cauchy-Schwarz).

The sail (everything outside the hinge radius ``ra`` = the membrane's inner hole) is
the square membrane, its patches and the four tip masses. The membrane and patches
are integrated numerically (Gauss-Legendre on panels of a polar grid for the
membrane, a tensor grid for each rectangular patch); tip masses are point masses.

The "main body" of the FMM (Ix, Iz) is the hub that stays rigid in the first mode:
the cylinder plus the tethers, which lie inside the hinge radius (assumption: taut
under centrifugal tension, they turn with the body rather than flap with the sail).

Everything here is a pure function of the :class:`~sim.config.Spacecraft` or of
arrays; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from spinsail.core.errors import InputError
from spinsail.sim.config import Spacecraft

# Quadrature resolution (numerical, not physical): Gauss-Legendre points per panel
# and panels per direction. The membrane integrand is smooth on each panel, so the
# result is converged to ~1e-13 relative at these sizes (see tests/test_config.py).
GL_POINTS = 24
MEMBRANE_RADIAL_PANELS = 4
MEMBRANE_ANGULAR_PANELS_PER_OCTANT = 2
PATCH_PANELS = 2
# Relative tolerance on Ixx = Iyy, Ixy = 0 for the FMM's axisymmetry assumption.
AXISYMMETRY_RTOL = 1e-9


# ---- quadrature nodes: (x, y, dm) of mass elements ---------------------------------


def _gauss(a: float, b: float, n_panels: int, n_points: int = GL_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes and weights on [a, b]."""
    t, w = np.polynomial.legendre.leggauss(n_points)
    edges = np.linspace(a, b, n_panels + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])
    x = (mid[:, None] + half[:, None] * t[None, :]).ravel()
    wx = (half[:, None] * w[None, :]).ravel()
    return x, wx


def polar_region_nodes(r_inner: float, r_outer, theta_breaks: np.ndarray, areal_density: float,
                       n_radial_panels: int = MEMBRANE_RADIAL_PANELS,
                       n_angular_panels: int = MEMBRANE_ANGULAR_PANELS_PER_OCTANT,
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass elements of a uniform region ``r_inner <= r <= r_outer(theta)``.

    ``r_outer`` is a function of theta [rad] (array in, array out) that is smooth
    between consecutive ``theta_breaks`` (rad, increasing, spanning 2 pi).
    Returns body-frame x [m], y [m] and element mass dm [kg].
    """
    xs, ys, ms = [], [], []
    for th0, th1 in zip(theta_breaks[:-1], theta_breaks[1:]):
        th, wth = _gauss(th0, th1, n_angular_panels)
        rb = np.asarray(r_outer(th), dtype=float)
        if np.any(rb <= r_inner):
            raise InputError(f"polar region: outer radius must exceed the inner radius {r_inner} m")
        t, wt = _gauss(0.0, 1.0, n_radial_panels)
        # r = r_inner + t (rb - r_inner): dA = r dr dtheta, dr = (rb - r_inner) dt
        r = r_inner + t[None, :] * (rb[:, None] - r_inner)
        w = wth[:, None] * wt[None, :] * (rb[:, None] - r_inner) * r
        xs.append((r * np.cos(th)[:, None]).ravel())
        ys.append((r * np.sin(th)[:, None]).ravel())
        ms.append((areal_density * w).ravel())
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ms)


def square_edge_radius(theta: np.ndarray, half_diagonal: float, corner_azimuth: float) -> np.ndarray:
    """Distance [m] from the centre to the edge of a square along theta [rad]."""
    u = theta - corner_azimuth - math.pi / 4.0  # measured from an edge's midpoint direction
    half_side = half_diagonal / math.sqrt(2.0)
    return half_side / np.maximum(np.abs(np.cos(u)), np.abs(np.sin(u)))


def membrane_nodes(craft: Spacecraft) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass elements of the bare membrane: the square minus the inner hole."""
    sail = craft.sail
    corner = math.radians(sail.corner_azimuth_deg)
    # Kinks of the edge radius are at the corners; the edge midpoints are smooth but
    # splitting there too keeps the panels symmetric.
    breaks = corner + np.arange(9) * (math.pi / 4.0)
    return polar_region_nodes(
        sail.attachment_radius_m,
        lambda th: square_edge_radius(th, sail.half_diagonal_m, corner),
        breaks,
        sail.areal_density_kg_m2,
    )


def patch_nodes(craft: Spacecraft) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass elements of every copy of every patch (added on top of the membrane)."""
    xs, ys, ms = [np.empty(0)], [np.empty(0)], [np.empty(0)]
    for patch in craft.sail.patches:
        a, wa = _gauss(patch.radial_span_m[0], patch.radial_span_m[1], PATCH_PANELS)
        b, wb = _gauss(-patch.width_m / 2.0, patch.width_m / 2.0, PATCH_PANELS)
        dm = patch.areal_density_kg_m2 * (wa[:, None] * wb[None, :]).ravel()
        aa = np.repeat(a, b.size)
        bb = np.tile(b, a.size)
        for phi in patch.azimuths_rad():
            c, s = math.cos(phi), math.sin(phi)
            xs.append(aa * c - bb * s)
            ys.append(aa * s + bb * c)
            ms.append(dm)
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ms)


def tip_mass_nodes(craft: Spacecraft) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The four tip masses at the square's corners (paper section 2.1)."""
    az = np.asarray(craft.sail.corner_azimuths_rad())
    r = craft.sail.half_diagonal_m
    return r * np.cos(az), r * np.sin(az), np.full(az.size, craft.sail.tip_mass_kg)


# ---- sums over mass elements ------------------------------------------------------


@dataclass(frozen=True)
class SailMoments:
    """Sums over mass elements of a sail component (kg, kg m^2)."""

    mass_kg: float
    i1: float  # sum dm r^2
    i2: float  # sum dm r (r - ra)
    i3: float  # sum dm (r - ra)^2
    ixx: float  # sum dm y^2   (in-plane, about body X)
    iyy: float  # sum dm x^2
    ixy: float  # sum dm x y

    def __add__(self, other: SailMoments) -> SailMoments:
        return SailMoments(*(a + b for a, b in zip(self._values(), other._values())))

    def _values(self) -> tuple[float, ...]:
        return (self.mass_kg, self.i1, self.i2, self.i3, self.ixx, self.iyy, self.ixy)


def sail_moments(x: np.ndarray, y: np.ndarray, dm: np.ndarray, ra: float) -> SailMoments:
    """I1, I2, I3 (eqs. (5), (6) and the exact flap inertia) of mass elements at (x, y)."""
    x, y, dm = (np.asarray(v, dtype=float) for v in (x, y, dm))
    r = np.hypot(x, y)
    return SailMoments(
        mass_kg=float(dm.sum()),
        i1=float(np.sum(dm * r * r)),
        i2=float(np.sum(dm * r * (r - ra))),
        i3=float(np.sum(dm * (r - ra) ** 2)),
        ixx=float(np.sum(dm * y * y)),
        iyy=float(np.sum(dm * x * x)),
        ixy=float(np.sum(dm * x * y)),
    )


def cylinder_inertia(mass_kg: float, radius_m: float, height_m: float) -> tuple[float, float]:
    """(Ix, Iz) [kg m^2] of a uniform solid cylinder about its centre (Z = axis)."""
    iz = 0.5 * mass_kg * radius_m**2
    ix = mass_kg * (3.0 * radius_m**2 + height_m**2) / 12.0
    return ix, iz


def radial_rods_inertia(count: int, mass_kg: float, r0: float, r1: float,
                        first_azimuth: float) -> tuple[float, float, float, float]:
    """(Ixx, Iyy, Ixy, Izz) [kg m^2] of ``count`` uniform radial rods from r0 to r1, spaced evenly."""
    # Per rod: integral of r^2 dm over a uniform rod = m (r0^2 + r0 r1 + r1^2) / 3.
    per_rod = mass_kg * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0
    az = first_azimuth + 2.0 * math.pi * np.arange(count) / max(count, 1)
    c, s = np.cos(az), np.sin(az)
    return (float(per_rod * np.sum(s * s)), float(per_rod * np.sum(c * c)),
            float(per_rod * np.sum(c * s)), float(per_rod * count))


@dataclass(frozen=True)
class MassProperties:
    """The inertias of the FMM for one spacecraft (kg, m, kg m^2)."""

    i1: float  # sail moment of inertia about Z, eq. (5)
    i2: float  # eq. (6)
    i3: float  # exact hinged-line flap inertia, sum dm (r - ra)^2
    ra_m: float  # hinge radius: the membrane's inner hole
    ix: float  # FMM "main body" (cylinder + tethers) about X (= Y)
    iz: float  # FMM "main body" about Z
    body_ix: float  # the cylinder alone
    body_iz: float
    membrane: SailMoments
    patches: SailMoments
    tip_masses: SailMoments
    tether_mass_kg: float
    body_mass_kg: float

    @property
    def i(self) -> float:
        """Whole craft about X, Y: I = Ix + I1 / 2 [kg m^2]."""
        return self.ix + self.i1 / 2.0

    @property
    def j(self) -> float:
        """Whole craft about Z: J = Iz + I1 [kg m^2]."""
        return self.iz + self.i1

    @property
    def sail_mass_kg(self) -> float:
        return self.membrane.mass_kg + self.patches.mass_kg + self.tip_masses.mass_kg

    @property
    def total_mass_kg(self) -> float:
        return self.body_mass_kg + self.tether_mass_kg + self.sail_mass_kg

    @property
    def i2_over_i1(self) -> float:
        return self.i2 / self.i1

    @property
    def nsc(self) -> float:
        """Nsc = Iz / Ix, eq. (12)."""
        return self.iz / self.ix

    @property
    def i1_over_ix(self) -> float:
        return self.i1 / self.ix


def mass_properties(craft: Spacecraft) -> MassProperties:
    """The inertias the FMM needs, from the one spacecraft description.

    Parameters
    ----------
    craft : Spacecraft
        As read by :func:`spinsail.sim.config.load_config`.

    Returns
    -------
    MassProperties
        I1, I2, I3 [kg m^2] of the sail (membrane, patches, tip masses), the hinge radius ra [m],
        Ix, Iz [kg m^2] of the FMM's main body (cylinder plus tethers), and the parts. What
        counts where: the module docstring and docs/model.md section 1.

    Raises
    ------
    InputError
        If the sail's in-plane inertia is not axisymmetric (Ixx != Iyy or Ixy != 0), which the
        FMM assumes: e.g. a patch with fewer than 3 copies.
    """
    ra = craft.sail.attachment_radius_m
    membrane = sail_moments(*membrane_nodes(craft), ra)
    patches = sail_moments(*patch_nodes(craft), ra)
    tips = sail_moments(*tip_mass_nodes(craft), ra)
    sail = membrane + patches + tips

    b = craft.body
    if b.ix_kg_m2 is not None:
        body_ix, body_iz = b.ix_kg_m2, b.iz_kg_m2
    else:
        body_ix, body_iz = cylinder_inertia(b.mass_kg, b.radius_m, b.height_m)
    tether = craft.tether
    # Tethers: tether.count uniform radial rods from the body's rim to the hole, evenly spaced in
    # azimuth from a corner (the IKAROS config has 8 per quarter panel).
    t_xx, t_yy, t_xy, t_zz = radial_rods_inertia(
        tether.count, tether.mass_kg, b.radius_m, ra, math.radians(craft.sail.corner_azimuth_deg))

    scale = sail.i1 + t_zz
    asym = max(abs(sail.ixx + t_xx - sail.iyy - t_yy), 2.0 * abs(sail.ixy + t_xy))
    if asym > AXISYMMETRY_RTOL * scale:
        raise InputError(
            f"{craft.source}: sail.patches / tether.count: the sail's in-plane inertia is not "
            f"axisymmetric (|Ixx - Iyy|, 2|Ixy| up to {asym:.3g} kg m^2), which the FMM assumes; "
            f"use 3 or more evenly spaced copies")
    # Tethers in the plane z = 0: their X inertia is sum dm y^2 (no z extent).
    return MassProperties(
        i1=sail.i1, i2=sail.i2, i3=sail.i3, ra_m=ra,
        ix=body_ix + t_xx, iz=body_iz + t_zz,
        body_ix=body_ix, body_iz=body_iz,
        membrane=membrane, patches=patches, tip_masses=tips,
        tether_mass_kg=tether.count * tether.mass_kg, body_mass_kg=b.mass_kg,
    )
