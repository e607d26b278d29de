"""Thruster plume: source flow, free-molecule impingement, reaction, pulse schedule.

Paper section 3.2, Figs. 10-13 (docs/model.md section 3). Pure functions of numpy
arrays and floats, SI units throughout, body frame. Nothing here reads a file;
the ``[plume]`` table of the spacecraft TOML arrives as a mapping
(:meth:`PlumeParams.from_mapping`).

Equations
---------
**Plume flow: source-flow method** (Fig. 11). Far from the nozzle, past the
freezing surface, the gas moves along straight rays from the nozzle at the
expansion's limit speed (Boynton; Simons 1972, AIAA J. 10:1534)::

    u_lim = sqrt( 2 gamma / (gamma - 1) * R T0 / M )                  [m/s]
    rho(r, theta) = mdot * f(theta) / (u_lim * r^2)                    [kg/m^3]

with ``r`` the distance from the nozzle, ``theta`` the angle from the plume
axis and ``f`` the angular profile normalised so that ``integral f dOmega = 1``
over the sphere [1/sr]; then the mass flux through any sphere about the nozzle
is ``mdot``. Two profiles are offered:

- ``cosine_power``: ``f ~ cos(theta)^n`` for theta < 90 deg, 0 behind;
  ``integral = 2 pi / (n + 1)``.
- ``simons``: ``f ~ cos(pi theta / (2 theta_max))^(2 / (gamma - 1))`` for
  theta < theta_max, 0 beyond (Simons' core-flow profile; the backflow tail is
  not modelled); normalised by quadrature.

The mass flow follows from momentum conservation of an expansion into vacuum:
the thrust equals the plume's axial momentum flux,
``F = mdot u_lim <cos theta>``, ``<cos theta> = integral f cos(theta) dOmega``
(``(n + 1)/(n + 2)`` for the cosine power), so the effective exhaust velocity is
``c = u_lim <cos theta>`` and ``mdot = F / c``.

**Impingement: free-molecule flow** (Fig. 12), in the hyperthermal limit
(speed ratio -> infinity: every molecule arrives along its ray from the
nozzle, at u_lim). On a flat element of area A and unit normal n (pointing to
the side the gas comes from), struck at incidence alpha (cos alpha = -e.n,
e the unit ray direction), Schaaf & Chambré (1958) with two independent
accommodation coefficients, exactly the form printed in Fig. 12::

    p   = (2 - sigma_n) p_i + sigma_n p_w      normal pressure            [Pa]
    tau = sigma_t tau_i                         shear stress               [Pa]
    p_i   = rho u^2 cos^2 alpha                 incident normal momentum flux
    tau_i = rho u^2 cos alpha sin alpha         incident tangential momentum flux
    p_w   = (rho u cos alpha) sqrt(pi k T_w / (2 m))
                                                recoil of the diffusely re-emitted
                                                gas (half-range Maxwellian at the
                                                wall temperature T_w, same number
                                                flux as the incident gas)

sigma = 0 is specular reflection (p = 2 p_i, tau = 0), sigma = 1 diffuse
re-emission (p = p_i + p_w, tau = tau_i); the normal and tangential
coefficients are independent of each other, as Fig. 12 says. The normal force
is ``-p A n`` (it pushes the element away from the gas), the shear force
``tau A`` along the tangential part of e. An element whose normal does not face
the nozzle (e.n >= 0), or that is hidden from the nozzle by the main body, gets
nothing.

**Sail and body** (Fig. 13): the force on each sail triangle is evaluated at its
centre (centroid), split into normal and shear parts, and shared equally among
its three particles; a third at each vertex has the same resultant and the
same moment about any point as the whole force at the centroid. The main
body's surface is discretised into flat panels in the same way.

Assumptions, stated once: the plume is steady while a thruster fires (time of
flight to the sail tip, about 10 m / 700 m/s = 15 ms, is far below a pulse);
the velocity of the surface (under 2 m/s at the sail tip) is negligible beside
u_lim; plumes of several thrusters superpose (free-molecule gas, no
collisions); the sail does not shadow the body or itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import integrate

from spinsail.core.errors import InputError
from spinsail.core.tomltable import suggest

# CODATA 2018 exact SI values.
BOLTZMANN_J_K = 1.380649e-23
AVOGADRO_PER_MOL = 6.02214076e23
GAS_CONSTANT_J_MOL_K = BOLTZMANN_J_K * AVOGADRO_PER_MOL

PROFILES = ("cosine_power", "simons")
# Points closer to the nozzle than this are not in the far field at all [m];
# they are given no plume rather than a 1/r^2 singularity.
MIN_RANGE_M = 1e-9

_KEYS = (
    "gas", "molar_mass_kg_mol", "heat_capacity_ratio", "stagnation_temperature_k",
    "wall_temperature_k", "profile", "cosine_exponent", "simons_limit_angle_deg",
    "sigma_normal", "sigma_tangential",
)


@dataclass(frozen=True)
class PlumeParams:
    """Gas and plume parameters shared by every thruster (the ``[plume]`` table).

    Attributes
    ----------
    molar_mass_kg_mol : float
        Molar mass of the exhaust gas [kg/mol].
    heat_capacity_ratio : float
        gamma = cp/cv of the exhaust gas [-], > 1.
    stagnation_temperature_k : float
        T0 of the gas in the chamber [K].
    wall_temperature_k : float
        T_w of the struck surfaces, for diffuse re-emission [K].
    profile : str
        ``"cosine_power"`` or ``"simons"``.
    cosine_exponent : float
        n of the cos^n profile [-] (cosine_power only).
    simons_limit_angle_rad : float
        theta_max of the Simons profile [rad] (simons only).
    sigma_normal : float
        Normal momentum accommodation coefficient [-], 0 specular .. 1 diffuse.
    sigma_tangential : float
        Tangential momentum accommodation coefficient [-], 0 .. 1.
    gas : str
        Name of the gas, for the record.
    """

    molar_mass_kg_mol: float
    heat_capacity_ratio: float
    stagnation_temperature_k: float
    wall_temperature_k: float
    profile: str = "cosine_power"
    cosine_exponent: float = 10.0
    simons_limit_angle_rad: float = math.pi / 2
    sigma_normal: float = 1.0
    sigma_tangential: float = 1.0
    gas: str = ""
    # Derived once: the profile's normalisation and mean axial cosine.
    _norm_per_sr: float = field(init=False, repr=False, compare=False)
    _mean_axial_cosine: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check(self)
        total, axial = _profile_moments(self)
        object.__setattr__(self, "_norm_per_sr", 1.0 / total)
        object.__setattr__(self, "_mean_axial_cosine", axial / total)

    # ---- derived quantities --------------------------------------------------
    @property
    def molecular_mass_kg(self) -> float:
        """Mass of one molecule m = M / N_A [kg]."""
        return self.molar_mass_kg_mol / AVOGADRO_PER_MOL

    @property
    def limit_velocity_m_s(self) -> float:
        """Terminal speed of the expansion u_lim = sqrt(2 gamma/(gamma-1) R T0/M) [m/s]."""
        g = self.heat_capacity_ratio
        return math.sqrt(2.0 * g / (g - 1.0) * GAS_CONSTANT_J_MOL_K
                         * self.stagnation_temperature_k / self.molar_mass_kg_mol)

    @property
    def mean_axial_cosine(self) -> float:
        """<cos theta> = integral f cos(theta) dOmega of the normalised profile [-]."""
        return self._mean_axial_cosine

    @property
    def exhaust_velocity_m_s(self) -> float:
        """Effective exhaust velocity c = thrust / mass flow = u_lim <cos theta> [m/s]."""
        return self.limit_velocity_m_s * self._mean_axial_cosine

    @property
    def reemission_velocity_m_s(self) -> float:
        """sqrt(pi k T_w / (2 m)): diffuse recoil pressure per incident mass flux [m/s]."""
        return math.sqrt(math.pi * BOLTZMANN_J_K * self.wall_temperature_k
                         / (2.0 * self.molecular_mass_kg))

    # ---- from the [plume] table ----------------------------------------------
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "<memory>",
                     where: str = "plume") -> PlumeParams:
        """Validate a ``[plume]`` table (a parsed TOML mapping) and build the parameters.

        Keys (units in the names): ``molar_mass_kg_mol``, ``heat_capacity_ratio``,
        ``stagnation_temperature_k``, ``wall_temperature_k``, ``profile``
        (``"cosine_power"`` with ``cosine_exponent``, or ``"simons"`` with
        ``simons_limit_angle_deg``), ``sigma_normal``, ``sigma_tangential``, and
        optionally ``gas`` (a name). Raises :class:`InputError` naming
        ``source: where.key`` for a missing, unknown or out-of-range key.
        """
        if not isinstance(data, Mapping):
            raise InputError(f"{source}: {where}: expected a table; got {type(data).__name__}")

        def fail(key: str, what: str) -> InputError:
            return InputError(f"{source}: {where}.{key}: {what}")

        extra = sorted(set(data) - set(_KEYS))
        if extra:
            raise fail(extra[0], f"unknown key{suggest(extra[0], _KEYS)}; check its spelling against sim/plume.py")

        def number(key: str) -> float:
            if key not in data:
                raise fail(key, "missing; add it to the [plume] table")
            v = data[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise fail(key, f"expected a finite number; got {v!r}")
            return float(v)

        profile = data.get("profile", "cosine_power")
        if profile not in PROFILES:
            raise fail("profile", f"must be one of {', '.join(PROFILES)}; got {profile!r}")
        gas = data.get("gas", "")
        if not isinstance(gas, str):
            raise fail("gas", f"expected a string; got {gas!r}")
        kwargs: dict[str, Any] = dict(
            molar_mass_kg_mol=number("molar_mass_kg_mol"),
            heat_capacity_ratio=number("heat_capacity_ratio"),
            stagnation_temperature_k=number("stagnation_temperature_k"),
            wall_temperature_k=number("wall_temperature_k"),
            profile=profile,
            sigma_normal=number("sigma_normal"),
            sigma_tangential=number("sigma_tangential"),
            gas=gas,
        )
        if profile == "cosine_power":
            kwargs["cosine_exponent"] = number("cosine_exponent")
            if "simons_limit_angle_deg" in data:
                raise fail("simons_limit_angle_deg", "only for profile = \"simons\"; remove it")
        else:
            kwargs["simons_limit_angle_rad"] = math.radians(number("simons_limit_angle_deg"))
            if "cosine_exponent" in data:
                raise fail("cosine_exponent", "only for profile = \"cosine_power\"; remove it")
        try:
            return cls(**kwargs)
        except InputError as exc:
            # _check names the attribute; report it as the table's key.
            raise InputError(f"{source}: {where}.{exc}") from None


def _check(p: PlumeParams) -> None:
    """Range checks; InputError text starts with the offending key."""
    def bad(key: str, what: str) -> InputError:
        return InputError(f"{key}: {what}")

    for key in ("molar_mass_kg_mol", "stagnation_temperature_k", "wall_temperature_k"):
        v = getattr(p, key)
        if not (math.isfinite(v) and v > 0):
            raise bad(key, f"must be > 0; got {v!r}")
    if not (math.isfinite(p.heat_capacity_ratio) and 1.0 < p.heat_capacity_ratio <= 5.0 / 3.0):
        raise bad("heat_capacity_ratio", f"must be in (1, 5/3]; got {p.heat_capacity_ratio!r}")
    for key in ("sigma_normal", "sigma_tangential"):
        v = getattr(p, key)
        if not (0.0 <= v <= 1.0):
            raise bad(key, f"a reflection (accommodation) coefficient must be in [0, 1]; got {v!r}")
    if p.profile not in PROFILES:
        raise bad("profile", f"must be one of {', '.join(PROFILES)}; got {p.profile!r}")
    if p.profile == "cosine_power" and not (math.isfinite(p.cosine_exponent) and p.cosine_exponent >= 0):
        raise bad("cosine_exponent", f"must be >= 0; got {p.cosine_exponent!r}")
    if p.profile == "simons" and not (0.0 < p.simons_limit_angle_rad <= math.pi):
        raise bad("simons_limit_angle_deg",
                  f"must be in (0, 180]; got {math.degrees(p.simons_limit_angle_rad)!r}")


def _profile_unnormalised(p: PlumeParams, theta: np.ndarray) -> np.ndarray:
    """The angular profile before normalisation, f~(theta) [-], theta in [0, pi]."""
    theta = np.asarray(theta, dtype=float)
    if p.profile == "cosine_power":
        c = np.cos(theta)
        return np.where(c > 0.0, np.abs(c) ** p.cosine_exponent, 0.0)
    tm = p.simons_limit_angle_rad
    exponent = 2.0 / (p.heat_capacity_ratio - 1.0)
    inside = theta < tm
    arg = np.where(inside, np.pi * theta / (2.0 * tm), 0.0)
    return np.where(inside, np.cos(arg) ** exponent, 0.0)


def _profile_moments(p: PlumeParams) -> tuple[float, float]:
    """(integral f~ dOmega, integral f~ cos(theta) dOmega) over the sphere [sr]."""
    if p.profile == "cosine_power":
        n = p.cosine_exponent
        return 2.0 * math.pi / (n + 1.0), 2.0 * math.pi / (n + 2.0)
    tm = p.simons_limit_angle_rad

    def shape_sin(t: float) -> float:
        return float(_profile_unnormalised(p, np.array(t))) * math.sin(t)

    total = integrate.quad(shape_sin, 0.0, tm, epsabs=0, epsrel=1e-12)[0]
    axial = integrate.quad(lambda t: shape_sin(t) * math.cos(t), 0.0, tm, epsabs=0, epsrel=1e-12)[0]
    return 2.0 * math.pi * total, 2.0 * math.pi * axial


# ---- plume flow ------------------------------------------------------------------


def angular_profile(cos_theta: np.ndarray, params: PlumeParams) -> np.ndarray:
    """Normalised angular profile f(theta) [1/sr], integral over the sphere = 1.

    Parameters
    ----------
    cos_theta : ndarray
        Cosine of the angle from the plume axis [-], any shape.
    params : PlumeParams
        The plume parameters (profile kind and shape).

    Returns
    -------
    ndarray
        f(theta) [1/sr], the shape of ``cos_theta``.
    """
    theta = np.arccos(np.clip(np.asarray(cos_theta, dtype=float), -1.0, 1.0))
    return params._norm_per_sr * _profile_unnormalised(params, theta)


def mass_flow_rate(thrust_n: float, params: PlumeParams) -> float:
    """Mass flow of a thruster [kg/s]: mdot = thrust / (u_lim <cos theta>)."""
    return float(thrust_n) / params.exhaust_velocity_m_s


def source_flow(points_m: np.ndarray, nozzle_m: np.ndarray, axis: np.ndarray,
                thrust_n: float, params: PlumeParams) -> tuple[np.ndarray, np.ndarray]:
    """Plume density and flow direction at points (source-flow method, Fig. 11).

    Parameters
    ----------
    points_m : ndarray, shape (N, 3)
        Field points [m].
    nozzle_m : ndarray, shape (3,)
        Nozzle exit position [m].
    axis : ndarray, shape (3,)
        Unit plume axis (the exhaust direction) [-].
    thrust_n : float
        Thrust of the thruster [N].
    params : PlumeParams
        Plume parameters.

    Returns
    -------
    density : ndarray, shape (N,)
        rho = mdot f(theta) / (u_lim r^2) [kg/m^3]; 0 where r < MIN_RANGE_M.
    direction : ndarray, shape (N, 3)
        Unit vectors from the nozzle to the points (the gas velocity is u_lim times
        this) [-]; 0 where r < MIN_RANGE_M.
    """
    d = np.asarray(points_m, dtype=float) - np.asarray(nozzle_m, dtype=float)
    r = np.linalg.norm(d, axis=-1)
    ok = r >= MIN_RANGE_M
    r_safe = np.where(ok, r, 1.0)
    e = np.where(ok[..., None], d / r_safe[..., None], 0.0)
    f = angular_profile(e @ np.asarray(axis, dtype=float), params)
    rho = np.where(ok, mass_flow_rate(thrust_n, params) * f
                   / (params.limit_velocity_m_s * r_safe ** 2), 0.0)
    return rho, e


# ---- impingement -----------------------------------------------------------------


def shadowed_by_cylinder(points_m: np.ndarray, nozzle_m: np.ndarray, radius_m: float,
                         height_m: float) -> np.ndarray:
    """True where the segment nozzle -> point passes through the main body.

    The body is the solid cylinder x^2 + y^2 <= R^2, |z| <= H/2 (the config's
    main body: axis Z, centred on the origin). The segment is inside a convex
    solid on the intersection of two parameter intervals (radial quadratic and
    axial slab); a point is shadowed if that intersection has positive length
    strictly inside the segment. A nozzle on the surface looking outward is not
    shadowed by its own mounting face.

    Parameters
    ----------
    points_m : ndarray, shape (N, 3)
        Points [m].
    nozzle_m : ndarray, shape (3,)
        Nozzle [m].
    radius_m, height_m : float
        Cylinder radius and height [m].

    Returns
    -------
    ndarray of bool, shape (N,)
        True where the segment from the nozzle to the point passes through the cylinder.
    """
    p0 = np.asarray(nozzle_m, dtype=float)
    d = np.asarray(points_m, dtype=float) - p0
    # Radial: |p0_xy + t d_xy|^2 < R^2  <=>  a t^2 + b t + c < 0.
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (p0[0] * d[:, 0] + p0[1] * d[:, 1])
    c = p0[0] ** 2 + p0[1] ** 2 - radius_m ** 2
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        t_r0 = np.where(a > 0, (-b - sq) / (2.0 * a), -np.inf)
        t_r1 = np.where(a > 0, (-b + sq) / (2.0 * a), np.inf)
    radial_never = np.where(a > 0, disc <= 0.0, c >= 0.0)
    # Axial slab: -H/2 < p0_z + t d_z < H/2.
    h = height_m / 2.0
    dz = d[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (-h - p0[2]) / dz
        tb = (h - p0[2]) / dz
    t_z0 = np.where(dz != 0, np.minimum(ta, tb), -np.inf)
    t_z1 = np.where(dz != 0, np.maximum(ta, tb), np.inf)
    axial_never = (dz == 0) & (abs(p0[2]) >= h)
    lo = np.maximum.reduce([t_r0, t_z0, np.zeros_like(a)])
    hi = np.minimum.reduce([t_r1, t_z1, np.ones_like(a)])
    # A relative overlap below 1e-9 of the segment is a grazing touch, not a hit.
    return ~radial_never & ~axial_never & (hi - lo > 1e-9)


def impingement_forces(centres_m: np.ndarray, normals: np.ndarray, areas_m2: np.ndarray,
                       nozzle_m: np.ndarray, axis: np.ndarray, thrust_n: float,
                       params: PlumeParams, *, two_sided: bool = False,
                       shadow: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Free-molecule plume force on flat elements, split into normal and shear (Fig. 12).

    Parameters
    ----------
    centres_m : ndarray, shape (N, 3)
        Element centres where the plume is evaluated [m].
    normals : ndarray, shape (N, 3)
        Unit normals [-]; an element is struck only on the face its normal points out
        of, i.e. when the normal faces the nozzle.
    areas_m2 : ndarray, shape (N,)
        Element areas [m^2].
    nozzle_m, axis, thrust_n : ndarray (3,), ndarray (3,), float
        The firing thruster: position [m], unit plume axis [-], thrust [N].
    params : PlumeParams
        Plume parameters (profile, u_lim, sigma_normal, sigma_tangential, T_w).
    two_sided : bool
        If True, an element is struck on whichever face sees the nozzle (a thin
        membrane); its normal is flipped towards the nozzle first.
    shadow : ndarray of bool, shape (N,), optional
        True elements are hidden from the nozzle and get nothing (see
        :func:`shadowed_by_cylinder`).

    Returns
    -------
    normal_force_n : ndarray, shape (N, 3)
        -p A n [N], along the element normal.
    shear_force_n : ndarray, shape (N, 3)
        tau A [N], in the element plane, along the tangential part of the incoming ray.
        Both are zero for elements facing away from the nozzle or shadowed.
    """
    centres = np.asarray(centres_m, dtype=float)
    n = np.asarray(normals, dtype=float)
    area = np.asarray(areas_m2, dtype=float)
    rho, e = source_flow(centres, nozzle_m, axis, thrust_n, params)
    cos_inc = -np.einsum("ij,ij->i", e, n)
    if two_sided:
        flip = np.where(cos_inc < 0.0, -1.0, 1.0)
        n = n * flip[:, None]
        cos_inc = cos_inc * flip
    hit = (cos_inc > 0.0) & (rho > 0.0)
    if shadow is not None:
        hit &= ~np.asarray(shadow, dtype=bool)
    cos_inc = np.where(hit, cos_inc, 0.0)
    u = params.limit_velocity_m_s
    mass_flux = rho * u * cos_inc                                   # kg/(m^2 s) onto the element
    p_i = mass_flux * u * cos_inc                                   # rho u^2 cos^2
    p_w = mass_flux * params.reemission_velocity_m_s
    pressure = (2.0 - params.sigma_normal) * p_i + params.sigma_normal * p_w
    tangential = e + cos_inc[:, None] * n                           # e minus its normal part; |.| = sin
    normal_force = -(pressure * area)[:, None] * n
    shear_force = (params.sigma_tangential * mass_flux * u * area)[:, None] * tangential
    normal_force[~hit] = 0.0
    shear_force[~hit] = 0.0
    return normal_force, shear_force


# ---- sail triangles and body panels ----------------------------------------------


def triangle_elements(positions_m: np.ndarray, triangles: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres, unit normals and areas of mesh triangles.

    Parameters
    ----------
    positions_m : ndarray, shape (P, 3)
        Particle positions [m].
    triangles : ndarray of int, shape (M, 3)
        Particle indices; the normal follows the right-hand rule (v1 - v0) x (v2 - v0).

    Returns
    -------
    centres_m : ndarray, shape (M, 3)
        Centroids [m].
    normals : ndarray, shape (M, 3)
        Unit normals [-].
    areas_m2 : ndarray, shape (M,)
        Areas [m^2].
    """
    x = np.asarray(positions_m, dtype=float)
    tri = np.asarray(triangles)
    v0, v1, v2 = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    cross = np.cross(v1 - v0, v2 - v0)
    twice_area = np.linalg.norm(cross, axis=1)
    normals = cross / np.where(twice_area > 0, twice_area, 1.0)[:, None]
    return (v0 + v1 + v2) / 3.0, normals, 0.5 * twice_area


def distribute_to_particles(triangles: np.ndarray, element_forces_n: np.ndarray,
                            n_particles: int) -> np.ndarray:
    """Share each triangle's force equally among its three particles (Fig. 13).

    A third at each vertex has the same sum and, because the force was evaluated
    at the centroid, the same moment about any point as the triangle's force.

    Parameters
    ----------
    triangles : ndarray of int, shape (M, 3)
        Particle indices.
    element_forces_n : ndarray, shape (M, 3)
        Force on each triangle [N].
    n_particles : int
        P, the number of particles.

    Returns
    -------
    ndarray, shape (P, 3)
        Force on each particle [N].
    """
    tri = np.asarray(triangles).ravel()
    third = np.repeat(np.asarray(element_forces_n, dtype=float) / 3.0, 3, axis=0)
    return np.stack([np.bincount(tri, weights=third[:, k], minlength=n_particles)
                     for k in range(3)], axis=1)


def sail_particle_forces(positions_m: np.ndarray, triangles: np.ndarray,
                         nozzle_m: np.ndarray, axis: np.ndarray, thrust_n: float,
                         params: PlumeParams, *, two_sided: bool = True,
                         body_radius_m: float | None = None,
                         body_height_m: float | None = None) -> np.ndarray:
    """Plume force on each sail particle from one firing thruster [N], (P, 3).

    The three steps of Fig. 13: force at each triangle's centre (normal plus
    shear), shared equally among its three particles. The membrane is struck on
    either face (``two_sided``); with ``body_radius_m`` and ``body_height_m``
    given, triangles hidden behind the main body get nothing.
    """
    centres, normals, areas = triangle_elements(positions_m, triangles)
    shadow = None
    if body_radius_m is not None and body_height_m is not None:
        shadow = shadowed_by_cylinder(centres, nozzle_m, body_radius_m, body_height_m)
    fn, fs = impingement_forces(centres, normals, areas, nozzle_m, axis, thrust_n, params,
                                two_sided=two_sided, shadow=shadow)
    return distribute_to_particles(triangles, fn + fs, len(positions_m))


def cylinder_panels(radius_m: float, height_m: float, n_azimuth: int = 36,
                    n_axial: int = 8, n_radial: int = 4
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat panels covering the main body: a closed cylinder about Z, centred on the origin.

    Side: n_azimuth x n_axial panels with outward radial normals and their true
    (curved) area R dphi dz. Top and bottom caps: n_radial rings of n_azimuth
    annular sectors with normals +Z and -Z, centred at the sector's centroid
    radius. The areas sum to 2 pi R H + 2 pi R^2 exactly.

    Returns
    -------
    centres_m : ndarray, shape (K, 3)
        Panel centres [m].
    normals : ndarray, shape (K, 3)
        Unit outward normals [-].
    areas_m2 : ndarray, shape (K,)
        Areas [m^2].
    """
    if n_azimuth < 3 or n_axial < 1 or n_radial < 1:
        raise InputError(f"cylinder_panels: need n_azimuth >= 3, n_axial >= 1, n_radial >= 1; "
                         f"got {n_azimuth}, {n_axial}, {n_radial}")
    dphi = 2.0 * math.pi / n_azimuth
    phi = (np.arange(n_azimuth) + 0.5) * dphi
    dz = height_m / n_axial
    z = -height_m / 2.0 + (np.arange(n_axial) + 0.5) * dz
    pp, zz = np.meshgrid(phi, z, indexing="ij")
    side_n = np.stack([np.cos(pp), np.sin(pp), np.zeros_like(pp)], axis=-1).reshape(-1, 3)
    side_c = np.stack([radius_m * np.cos(pp), radius_m * np.sin(pp), zz], axis=-1).reshape(-1, 3)
    side_a = np.full(len(side_c), radius_m * dphi * dz)
    edges = np.linspace(0.0, radius_m, n_radial + 1)
    r1, r2 = edges[:-1], edges[1:]
    r_c = (2.0 / 3.0) * (r2 ** 3 - r1 ** 3) / (r2 ** 2 - r1 ** 2)
    ring_a = 0.5 * dphi * (r2 ** 2 - r1 ** 2)
    rr, pc = np.meshgrid(r_c, phi, indexing="ij")
    aa = np.repeat(ring_a, n_azimuth)
    caps_c, caps_n, caps_a = [], [], []
    for sign in (1.0, -1.0):
        caps_c.append(np.stack([rr * np.cos(pc), rr * np.sin(pc),
                                np.full_like(rr, sign * height_m / 2.0)], axis=-1).reshape(-1, 3))
        caps_n.append(np.tile([0.0, 0.0, sign], (rr.size, 1)))
        caps_a.append(aa)
    return (np.concatenate([side_c, *caps_c]), np.concatenate([side_n, *caps_n]),
            np.concatenate([side_a, *caps_a]))


def resultant(points_m: np.ndarray, forces_n: np.ndarray, about_m: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Total force [N] and torque about a point [N m] of forces applied at points."""
    f = np.asarray(forces_n, dtype=float).reshape(-1, 3)
    r = np.asarray(points_m, dtype=float).reshape(-1, 3) - np.asarray(about_m, dtype=float)
    return f.sum(axis=0), np.cross(r, f).sum(axis=0)


def body_plume_load(panel_centres_m: np.ndarray, panel_normals: np.ndarray,
                    panel_areas_m2: np.ndarray, nozzle_m: np.ndarray, axis: np.ndarray,
                    thrust_n: float, params: PlumeParams, about_m: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Plume force [N] and torque about ``about_m`` [N m] on the main body's panels.

    Panels are one-sided (outward normals, :func:`cylinder_panels`). On a convex
    body a nozzle mounted on its surface sees none of it; only a nozzle on a
    standoff, or a wide profile, loads the body.
    """
    fn, fs = impingement_forces(panel_centres_m, panel_normals, panel_areas_m2,
                                nozzle_m, axis, thrust_n, params)
    return resultant(panel_centres_m, fn + fs, about_m)


# ---- thrusters -------------------------------------------------------------------


def thruster_reaction(positions_m: np.ndarray, directions: np.ndarray, thrusts_n: np.ndarray,
                      about_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reaction of firing thrusters on the body: force [N] and torque about a point [N m].

    Each thruster pushes the craft with -thrust * direction (direction = unit
    plume axis), applied at its nozzle.

    Parameters
    ----------
    positions_m : ndarray, shape (K, 3)
        Nozzles [m].
    directions : ndarray, shape (K, 3)
        Unit plume axes [-].
    thrusts_n : ndarray, shape (K,)
        Thrusts [N].
    about_m : ndarray, shape (3,)
        Reference point, e.g. the centre of mass [m].

    Returns
    -------
    force_n : ndarray, shape (3,)
        Total reaction force [N].
    torque_n_m : ndarray, shape (3,)
        Its torque about ``about_m`` [N m].
    """
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    f = -np.asarray(thrusts_n, dtype=float).reshape(-1)[:, None] * d
    return resultant(positions_m, f, about_m)


SUMMARY_COLUMNS = ("force_x_n", "force_y_n", "force_z_n",
                   "torque_x_n_m", "torque_y_n_m", "torque_z_n_m")


def firing_summary(thrusters: Sequence[Any], sail_positions_m: np.ndarray,
                   sail_triangles: np.ndarray, body_panels: tuple[np.ndarray, np.ndarray, np.ndarray],
                   centre_of_mass_m: np.ndarray, params: PlumeParams, *,
                   body_radius_m: float | None = None, body_height_m: float | None = None,
                   plume: bool = True) -> pd.DataFrame:
    """Force and torque about the centre of mass of one firing, by source.

    Parameters
    ----------
    thrusters : sequence
        The firing thrusters, objects with ``position_m`` [m], ``direction`` (unit plume
        axis) and ``thrust_n`` [N] (e.g. :class:`sim.config.Thruster`).
    sail_positions_m, sail_triangles : ndarray (P, 3), ndarray of int (M, 3)
        The sail mesh: particle positions [m] and triangles.
    body_panels : tuple of ndarray
        (centres [m], outward normals, areas [m^2]) of the main body
        (:func:`cylinder_panels`).
    centre_of_mass_m : ndarray, shape (3,)
        Point the torques are taken about [m].
    params : PlumeParams
        Plume parameters.
    body_radius_m, body_height_m : float, optional
        If given, sail triangles behind the body are shadowed [m].
    plume : bool
        False to switch the plume off (rows kept, zero).

    Returns
    -------
    DataFrame
        Indexed by source (``reaction``, ``plume_on_body``, ``plume_on_sail``, ``total``)
        with columns :data:`SUMMARY_COLUMNS` (force [N], torque about the centre of mass
        [N m], body frame).
    """
    com = np.asarray(centre_of_mass_m, dtype=float)
    rows = {k: np.zeros(6) for k in ("reaction", "plume_on_body", "plume_on_sail")}
    if thrusters:
        pos = np.array([t.position_m for t in thrusters], dtype=float)
        dirs = np.array([t.direction for t in thrusters], dtype=float)
        thr = np.array([t.thrust_n for t in thrusters], dtype=float)
        rows["reaction"] = np.concatenate(thruster_reaction(pos, dirs, thr, com))
        if plume:
            sail_x = np.asarray(sail_positions_m, dtype=float)
            for p, d, f in zip(pos, dirs, thr):
                fb, tb = body_plume_load(*body_panels, p, d, f, params, com)
                rows["plume_on_body"] += np.concatenate([fb, tb])
                fp = sail_particle_forces(sail_x, sail_triangles, p, d, f, params,
                                          body_radius_m=body_radius_m, body_height_m=body_height_m)
                rows["plume_on_sail"] += np.concatenate(resultant(sail_x, fp, com))
    rows["total"] = rows["reaction"] + rows["plume_on_body"] + rows["plume_on_sail"]
    frame = pd.DataFrame.from_dict(rows, orient="index", columns=list(SUMMARY_COLUMNS))
    frame.index.name = "source"
    return frame


# ---- pulse schedule --------------------------------------------------------------


@dataclass(frozen=True)
class PulseTrain:
    """``count`` pulses of ``duration_s``, one every ``period_s``, from ``start_s``.

    ``group`` lists the thruster ids that fire together (e.g. (3, 4) for the
    paper's reorientation). Pulse k is on for start + k period <= t < start +
    k period + duration.
    """

    group: tuple[int, ...]
    start_s: float
    duration_s: float
    period_s: float
    count: int

    @property
    def end_s(self) -> float:
        """End of the last pulse [s]."""
        return self.start_s + (self.count - 1) * self.period_s + self.duration_s

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "<memory>",
                     where: str = "pulses") -> PulseTrain:
        """Validate one pulse-train table: ``group`` (list of ids), ``start_s``,
        ``duration_s`` (> 0), ``period_s`` (>= duration_s), ``count`` (>= 1)."""
        if not isinstance(data, Mapping):
            raise InputError(f"{source}: {where}: expected a table; got {type(data).__name__}")

        def fail(key: str, what: str) -> InputError:
            return InputError(f"{source}: {where}.{key}: {what}")

        allowed = {"group", "start_s", "duration_s", "period_s", "count"}
        extra = sorted(set(data) - allowed)
        if extra:
            raise fail(extra[0], f"unknown key{suggest(extra[0], allowed)}; expected group, start_s, duration_s, "
                                 "period_s, count")
        for key in allowed:
            if key not in data:
                raise fail(key, "missing; add it to the pulse train")
        group = data["group"]
        if (not isinstance(group, (list, tuple)) or not group
                or any(isinstance(g, bool) or not isinstance(g, int) for g in group)
                or len(set(group)) != len(group)):
            raise fail("group", f"expected a non-empty list of distinct thruster ids; got {group!r}")
        vals = {}
        for key in ("start_s", "duration_s", "period_s"):
            v = data[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise fail(key, f"expected a finite number; got {v!r}")
            vals[key] = float(v)
        count = data["count"]
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise fail("count", f"expected an integer >= 1; got {count!r}")
        if not vals["duration_s"] > 0:
            raise fail("duration_s", f"must be > 0; got {vals['duration_s']!r}")
        if vals["period_s"] < 0:
            raise fail("period_s", f"must be >= 0; got {vals['period_s']!r}")
        if count > 1 and not vals["period_s"] >= vals["duration_s"]:
            raise fail("period_s", f"must be >= duration_s ({vals['duration_s']}) so pulses do not "
                                   f"overlap; got {vals['period_s']!r}")
        return cls(tuple(group), vals["start_s"], vals["duration_s"], vals["period_s"], count)


def firing_thrusters(t_s: float, schedule: Sequence[PulseTrain]) -> frozenset[int]:
    """Ids of the thrusters firing at time ``t_s`` [s] under a pulse schedule."""
    on: set[int] = set()
    for train in schedule:
        if train.count == 1:
            candidates: tuple[int, ...] = (0,)
        else:
            k = math.floor((t_s - train.start_s) / train.period_s)
            # Rounding in the division can land one pulse early right at an edge.
            candidates = (k, k + 1)
        for k in candidates:
            t0 = train.start_s + k * train.period_s
            if 0 <= k < train.count and t0 <= t_s < t0 + train.duration_s:
                on.update(train.group)
    return frozenset(on)
