"""The one spacecraft description: a TOML file read once into frozen, typed dataclasses.

The FMM (:mod:`sim.fmm`), the MPM (:mod:`sim.mpm`) and the thruster plume model all
take the :class:`Spacecraft` returned by :func:`load_config`; none of them reads the
TOML itself. Every quantity is SI and every key names its unit as a suffix.

Schema (all tables required unless said otherwise)::

    name = "IKAROS"                      # free text

    [body]                               # main body: a cylinder about the spin axis Z
    mass_kg, radius_m, height_m          # > 0
    ix_kg_m2, iz_kg_m2                   # optional, both or neither: explicit inertia
                                         # about X (= Y) and Z through the centre of mass;
                                         # without them the uniform-cylinder formulas apply

    [sail]                               # square membrane centred on the spin axis
    diagonal_m                           # corner-to-corner distance
    corner_azimuth_deg                   # body-frame azimuth of one corner (from X to Y)
    thickness_m, density_kg_m3           # membrane: areal density = thickness * density
    youngs_modulus_pa, poisson_ratio     # membrane elasticity (the MPM's springs)
    attachment_radius_m                  # ra: radius of the inner hole, where the tethers
                                         # meet the membrane; the FMM's hinge line
    tip_mass_kg                          # one at each of the four corners

    [[sail.patches]]                     # optional, any number: cells, steering devices
    name, kind                           # kind: "solar_cell" | "steering_device" | "other"
    area_m2, areal_density_kg_m2         # per copy; mass added on top of the membrane
    radial_span_m = [r_in, r_out]        # a rectangle along the ray at azimuth_deg, of
    azimuth_deg                          # radial length r_out - r_in and width
    copies                               # area / (r_out - r_in); `copies` copies spaced
                                         # evenly by 360 / copies degrees

    [tether]                             # radial tethers from the body rim to the hole
    count, mass_kg (each), axial_stiffness_n (EA, per tether)
                                         # length = attachment_radius - body radius

    [spin]
    rate_hz                              # nominal spin rate about Z, > 0

    [[thrusters]]                        # 0..4 entries
    id                                   # 1..4, unique
    position_m = [x, y, z]               # body frame, from the body's centre; on or
                                         # outside the body's surface
    direction = [dx, dy, dz]             # unit vector of the exhaust (plume axis); the
                                         # reaction force on the craft is -thrust_n * direction
    thrust_n                             # > 0

    [plume]                              # optional: thruster plume gas parameters, kept
                                         # here as an immutable raw mapping; the plume
                                         # model owns and checks its schema
                                         # (spinsail.sim.plume.PlumeParams.from_mapping).

Bad input raises :class:`spinsail.core.errors.InputError` naming the file and the key.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.core.tomltable import Table as _Table
from spinsail.core.tomlfile import read_toml

PATCH_KINDS = ("solar_cell", "steering_device", "other")
THRUSTER_IDS = (1, 2, 3, 4)
# A thruster direction is accepted as unit if | |d| - 1 | is below this.
UNIT_VECTOR_TOL = 1e-6
# Positions closer than this inside the body's surface still count as "on" it (m):
# a mounting tolerance, so that a thruster placed exactly on the rim is accepted.
SURFACE_TOL_M = 1e-9
# Only the four corners of a square carry tip masses (paper section 2.1).
TIP_MASS_COUNT = 4
# Most [[sail.patches]] (docs/errors.md, input limits): a craft's solar cells and steering devices
# are a few groups (each with its copies); a longer list is a generated or mistaken file.
MAX_PATCHES = 1000


@dataclass(frozen=True)
class Body:
    """Main body: a cylinder of ``radius_m`` and ``height_m`` about Z."""

    mass_kg: float
    radius_m: float
    height_m: float
    # Explicit inertia about X (= Y) and Z [kg m^2]; None: uniform cylinder.
    ix_kg_m2: float | None = None
    iz_kg_m2: float | None = None


@dataclass(frozen=True)
class Patch:
    """Extra areal mass on the membrane (thin-film solar cells, steering devices)."""

    name: str
    kind: str
    area_m2: float
    areal_density_kg_m2: float
    radial_span_m: tuple[float, float]
    azimuth_deg: float
    copies: int

    @property
    def width_m(self) -> float:
        """Width across the ray [m]: area over radial length."""
        return self.area_m2 / (self.radial_span_m[1] - self.radial_span_m[0])

    @property
    def mass_kg(self) -> float:
        """Mass of one copy [kg]."""
        return self.area_m2 * self.areal_density_kg_m2

    def azimuths_rad(self) -> tuple[float, ...]:
        """Azimuth of each copy's centre line [rad], body frame from X towards Y."""
        return tuple(
            math.radians(self.azimuth_deg + 360.0 * k / self.copies) for k in range(self.copies)
        )


@dataclass(frozen=True)
class Sail:
    """Square membrane, its patches and tip masses."""

    diagonal_m: float
    corner_azimuth_deg: float
    thickness_m: float
    density_kg_m3: float
    youngs_modulus_pa: float
    poisson_ratio: float
    attachment_radius_m: float
    tip_mass_kg: float
    patches: tuple[Patch, ...] = ()

    @property
    def half_diagonal_m(self) -> float:
        """Distance from the spin axis to a corner (where the tip masses sit) [m]."""
        return self.diagonal_m / 2.0

    @property
    def side_m(self) -> float:
        """Edge length of the square [m]."""
        return self.diagonal_m / math.sqrt(2.0)

    @property
    def areal_density_kg_m2(self) -> float:
        """Bare membrane mass per area [kg/m^2]."""
        return self.thickness_m * self.density_kg_m3

    def corner_azimuths_rad(self) -> tuple[float, ...]:
        """Azimuths of the four corners (tip masses) [rad]."""
        return tuple(math.radians(self.corner_azimuth_deg + 360.0 * k / TIP_MASS_COUNT)
                     for k in range(TIP_MASS_COUNT))


@dataclass(frozen=True)
class Tether:
    """Radial tethers from the body rim to the membrane's inner hole."""

    count: int
    mass_kg: float
    axial_stiffness_n: float
    length_m: float


@dataclass(frozen=True)
class Thruster:
    """One thruster on the main body."""

    id: int
    position_m: tuple[float, float, float]
    direction: tuple[float, float, float]
    thrust_n: float

    @property
    def force_on_craft_n(self) -> tuple[float, float, float]:
        """Reaction force on the craft [N], body frame: opposite to the exhaust."""
        return tuple(-self.thrust_n * d for d in self.direction)


@dataclass(frozen=True)
class Spacecraft:
    """The whole craft, as read from one TOML file."""

    name: str
    body: Body
    sail: Sail
    tether: Tether
    spin_rate_hz: float
    thrusters: tuple[Thruster, ...]
    # Raw [plume] table (read-only); spinsail.sim.plume.PlumeParams.from_mapping reads and checks it.
    plume: Mapping[str, Any] | None = None
    source: str = "<memory>"

    @property
    def spin_rate_rad_s(self) -> float:
        """Nominal spin rate Omega [rad/s]."""
        return 2.0 * math.pi * self.spin_rate_hz

    def thruster(self, thruster_id: int) -> Thruster:
        """The thruster with this id; InputError if the config has none."""
        for t in self.thrusters:
            if t.id == thruster_id:
                return t
        raise InputError(f"{self.source}: thrusters: no thruster with id {thruster_id}; add it to the config")


# ---- loading and validation -------------------------------------------------------


def _body(t: _Table) -> Body:
    mass = t.number("mass_kg", positive=True)
    radius = t.number("radius_m", positive=True)
    height = t.number("height_m", positive=True)
    ix = iz = None
    if t.has("ix_kg_m2") or t.has("iz_kg_m2"):
        ix = t.number("ix_kg_m2", positive=True)
        iz = t.number("iz_kg_m2", positive=True)
    t.done()
    return Body(mass, radius, height, ix, iz)


def _patch(t: _Table, ra: float, r_corner: float, corner_az_deg: float) -> Patch:
    name = t.string("name")
    kind = t.string("kind")
    if kind not in PATCH_KINDS:
        raise t.fail("kind", f"must be one of {', '.join(PATCH_KINDS)}; got {kind!r}")
    area = t.number("area_m2", positive=True)
    sigma = t.number("areal_density_kg_m2", nonneg=True)
    r_in, r_out = t.vector("radial_span_m", 2)
    if not ra <= r_in < r_out <= r_corner:
        raise t.fail("radial_span_m", f"need attachment_radius_m ({ra}) <= r_in < r_out <= half the "
                                      f"diagonal ({r_corner}); got [{r_in}, {r_out}]")
    azimuth = t.number("azimuth_deg")
    copies = t.integer("copies", minimum=1)
    t.done()
    patch = Patch(name, kind, area, sigma, (r_in, r_out), azimuth, copies)
    for phi in patch.azimuths_rad():
        for x, y in patch_corners_m(patch, phi):
            if not _inside_square(x, y, r_corner, corner_az_deg):
                raise t.fail("radial_span_m", f"a copy at {math.degrees(phi):.6g} deg reaches outside the "
                                              f"square sail (width {patch.width_m:.6g} m = area / radial "
                                              f"length); shrink area_m2 or move it inwards")
    return patch


def patch_corners_m(patch: Patch, azimuth_rad: float) -> tuple[tuple[float, float], ...]:
    """Body-frame (x, y) corners [m] of one copy of a patch, centred on the ray at ``azimuth_rad``."""
    c, s = math.cos(azimuth_rad), math.sin(azimuth_rad)
    half = patch.width_m / 2.0
    return tuple((a * c - b * s, a * s + b * c)
                 for a in patch.radial_span_m for b in (-half, half))


def _inside_square(x: float, y: float, half_diagonal: float, corner_az_deg: float) -> bool:
    # In axes through the corners the square is the diamond |u| + |v| <= half_diagonal.
    c, s = math.cos(math.radians(corner_az_deg)), math.sin(math.radians(corner_az_deg))
    u, v = x * c + y * s, -x * s + y * c
    return abs(u) + abs(v) <= half_diagonal * (1.0 + 1e-12)


def _sail(t: _Table, body: Body) -> Sail:
    diagonal = t.number("diagonal_m", positive=True)
    corner_az = t.number("corner_azimuth_deg")
    thickness = t.number("thickness_m", positive=True)
    density = t.number("density_kg_m3", positive=True)
    young = t.number("youngs_modulus_pa", positive=True)
    # Isotropic elasticity needs -1 < nu < 0.5; a membrane has nu >= 0 in practice.
    nu = t.number("poisson_ratio", nonneg=True, below=0.5)
    ra = t.number("attachment_radius_m", positive=True)
    if ra < body.radius_m:
        raise t.fail("attachment_radius_m", f"must be >= body.radius_m ({body.radius_m}); got {ra}")
    # The inner hole must lie inside the square's inscribed circle (half the side).
    if not ra < diagonal / (2.0 * math.sqrt(2.0)):
        raise t.fail("attachment_radius_m",
                     f"must be < half the sail's side ({diagonal / (2 * math.sqrt(2)):.6g} m); got {ra}")
    tip = t.number("tip_mass_kg", nonneg=True)
    patches = tuple(_patch(p, ra, diagonal / 2.0, corner_az) for p in t.tables("patches", maximum=MAX_PATCHES))
    t.done()
    return Sail(diagonal, corner_az, thickness, density, young, nu, ra, tip, patches)


def _tether(t: _Table, body: Body, sail: Sail) -> Tether:
    count = t.integer("count", minimum=0)
    mass = t.number("mass_kg", nonneg=True)
    ea = t.number("axial_stiffness_n", positive=True)
    t.done()
    return Tether(count, mass, ea, sail.attachment_radius_m - body.radius_m)


def _inside_body(p: tuple[float, float, float], body: Body) -> bool:
    rho = math.hypot(p[0], p[1])
    return rho < body.radius_m - SURFACE_TOL_M and abs(p[2]) < body.height_m / 2.0 - SURFACE_TOL_M


def _thruster(t: _Table, body: Body) -> Thruster:
    tid = t.integer("id", minimum=1)
    if tid not in THRUSTER_IDS:
        raise t.fail("id", f"must be one of {THRUSTER_IDS}; got {tid}")
    pos = t.vector("position_m", 3)
    if _inside_body(pos, body):
        raise t.fail("position_m", f"{list(pos)} is inside the main body (radius {body.radius_m} m, "
                                   f"height {body.height_m} m); put it on or outside the surface")
    d = t.vector("direction", 3)
    norm = math.sqrt(sum(c * c for c in d))
    if abs(norm - 1.0) > UNIT_VECTOR_TOL:
        raise t.fail("direction", f"must be a unit vector; |d| = {norm:.9g}")
    thrust = t.number("thrust_n", positive=True)
    t.done()
    return Thruster(tid, pos, d, thrust)


def _freeze(value: Any) -> Any:
    if isinstance(value, Mapping):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


def spacecraft_from_mapping(data: Mapping[str, Any], source: str = "<memory>") -> Spacecraft:
    """Validate a parsed TOML document and build the :class:`Spacecraft`."""
    top = _Table(data, "", source)
    name = top.string("name")
    body = _body(top.table("body"))
    sail = _sail(top.table("sail"), body)
    tether = _tether(top.table("tether"), body, sail)
    spin = top.table("spin")
    spin_rate = spin.number("rate_hz", positive=True)
    spin.done()
    thrusters = tuple(_thruster(t, body) for t in top.tables("thrusters"))
    ids = [t.id for t in thrusters]
    if len(set(ids)) != len(ids):
        raise top.fail("thrusters", f"ids must be unique; got {ids}")
    plume = None
    if top.has("plume"):
        plume = _freeze(top.table("plume").data)
        top.used.add("plume")
        from spinsail.sim.plume import PlumeParams  # the plume model owns the table's schema

        PlumeParams.from_mapping(plume, source=source)  # refuse a bad [plume] now, not at the first firing
    top.done()
    return Spacecraft(name, body, sail, tether, spin_rate, thrusters, plume, source)


# The bundled files of sim/configs that are not craft configs.
_NOT_CRAFTS = ("mpm_scenarios",)


def bundled_configs() -> dict[str, Path]:
    """The craft configs installed with spinsail: name (the file's stem) -> path."""
    root = resources.files("spinsail.sim.configs")
    return {Path(e.name).stem: Path(str(e)) for e in sorted(root.iterdir(), key=lambda e: e.name)
            if e.name.endswith(".toml") and Path(e.name).stem not in _NOT_CRAFTS}


def load_config(path: str | os.PathLike) -> Spacecraft:
    """Read a spacecraft TOML file (once) into a frozen :class:`Spacecraft`.

    Parameters
    ----------
    path : str or os.PathLike
        A craft config (``sim/configs/ikaros.toml`` is IKAROS's): body, sail, tethers, spin and
        thrusters, in SI units (m, kg, s; ``spin_rate_hz`` in Hz). A bare name that is not a
        file, such as ``"ikaros"``, is the config of that name installed with spinsail
        (:func:`bundled_configs`).

    Returns
    -------
    Spacecraft
        The checked config; its mass model gives the FMM's inertia ratios (:func:`craft_modes`).

    Raises
    ------
    spinsail.InputError
        A missing file, an unknown key, a value of the wrong type or out of its range.

    Examples
    --------
    >>> import spinsail
    >>> craft = spinsail.load_config("sim/configs/ikaros.toml")
    >>> craft.name, round(craft.spin_rate_hz, 4)  # [Hz]
    ('IKAROS', 0.0417)
    >>> spinsail.load_config("ikaros").name  # the installed copy, from any folder
    'IKAROS'
    """
    path = arguments.path("path", path)
    if not path.exists() and path.name == str(path) and not path.suffix:
        bundled = bundled_configs()
        if path.name not in bundled:
            raise InputError(f"{path}: no such file, nor a config installed with spinsail "
                             f"({', '.join(bundled)}); give a craft TOML file's path or one of those names")
        path = bundled[path.name]
    data = read_toml(path, "config")
    return spacecraft_from_mapping(data, source=str(path))
