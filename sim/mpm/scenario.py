"""MPM scenarios (TOML) and the model and initial state they build from the spacecraft config.

A scenario file holds ``[scenario.NAME]`` tables; every key is SI with its unit
as a suffix. See ``sim/configs/mpm_scenarios.toml`` for the three shipped ones
(rigid check, second-stage deployment, free oscillation) and the meaning of
each key.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path

import numpy as np

from spinsail.core.errors import InputError
from spinsail.core.tomltable import check_keys, check_magnitude, suggest
from spinsail.core.tomlfile import read_toml
from spinsail.sim.mpm.forces import Model, make_model, pack
from spinsail.sim.mpm.integrate import INTEGRATORS
from spinsail.sim.mpm.mesh import Mesh, PatchGeometry, SailGeometry

# The bundled scenarios: package data of spinsail.sim.configs (the repository's sim/configs/).
DEFAULT_SCENARIOS = Path(str(resources.files("spinsail.sim.configs") / "mpm_scenarios.toml"))
START_KINDS = ("flat", "gathered")
# The initial first-mode slope is a small-angle shape (w = (r - ra) phi sin theta): beyond this it is not one.
MAX_DEFLECTION_RAD = 0.5
# The largest relative standard deviation of the asymmetry: 1 + error stays positive to five sigma.
MAX_ASYMMETRY_REL = 0.2
# Random streams of a member's seed: one per kind of perturbation, so adding one kind leaves
# the others' draws as they were.
_START_STREAM, _FOLD_STREAM, _THRUST_STREAM = 0x5A11, 0xF01D, 0x7857
# A transverse rate beyond this [rad/s] is no nutation of a spinning sail (IKAROS spun at < 0.3 rad/s).
MAX_TRANSVERSE_RATE_RAD_S = 10.0
# A run must record at least this many telemetry samples (a sample period needs two).
MIN_SAMPLES = 2
# Telemetry faster than this [Hz] resolves nothing of the modes (0.03-0.1 Hz) and costs a Python
# round trip per sample; the flight gyro data are 1 Hz.
MAX_SAMPLE_RATE_HZ = 100.0


@dataclass(frozen=True)
class Scenario:
    """One MPM run: mesh, material scaling, start state, span and output rates."""

    name: str
    description: str = ""
    resolution: int = 16  # radial lines per quarter; (resolution + 1) * 4 * resolution particles uniform
    split_quadrants: bool = False
    # true: fewer radial lines on the rings near the hole (sim/mpm/mesh.py ring_strides), so the
    # short hub-ring springs no longer set the explicit step. Off by default: it moves B1 and B2
    # by more than the mesh tolerance (docs/validation.md, "Mesh: the hub grading").
    hub_grading: bool = False
    # In-plane stiffness factor on the membrane's E h (docs/model.md section 2: legitimate
    # only with the stiffness convergence check of `spinsail mpm check`).
    stiffness_scale: float = 1.0
    # Factor on the tethers' EA, independent of stiffness_scale: 1 is the config's EA. A
    # scenario that softens its tethers with the membrane says so (and why) in its own table.
    tether_stiffness_scale: float = 1.0
    compression_alpha: float = 0.01  # eq. (16) alpha
    damping_ratio: float = 0.0  # per spring: c = 2 zeta sqrt(k m_reduced)
    # The time integrator: "verlet" (velocity Verlet, the default) or "rkg" (Runge-Kutta-Gill,
    # the paper's method). sim/mpm/integrate.py.
    integrator: str = "verlet"
    # The step as a fraction of the integrator's stability limit: Verlet 2 (sqrt(1 + zeta^2) - zeta)
    # over the tangent's highest frequency, RK-Gill 2 sqrt(2) over the Gershgorin bound.
    safety_factor: float = 0.5
    duration_s: float = 100.0
    sample_rate_hz: float = 1.0
    diagnostics_interval_s: float = 10.0
    snapshot_interval_s: float = 500.0
    spin_rate_hz: float | None = None  # spin after the start transient; None: the config's
    start: str = "flat"  # "flat" (deployed square) or "gathered" (first-stage cross)
    gather_factor: float = 0.1  # gathered: distance from the arm's centre line scaled by this
    transverse_rate_rad_s: float = 0.0  # initial body-frame wx: excites nutation
    deflection_rad: float = 0.0  # initial first-mode slope phi: w = (r - ra) phi sin(theta)
    # An ensemble member's small physical perturbation (none when the seed is negative): a
    # transverse rate added to wx and wy, a first-mode deflection (slope) at a random azimuth,
    # and an asymmetry: each quarter panel's fold of a gathered start, and each thruster's thrust
    # in a firing, scaled by 1 + a relative error. Each is drawn from a normal distribution of
    # the stated standard deviation.
    perturbation_seed: int = -1
    perturbation_rate_rad_s: float = 0.0
    perturbation_deflection_rad: float = 0.0
    perturbation_asymmetry_rel: float = 0.0
    stay_stiffness_n_m: float = 0.0  # > 0: stays from every particle to the spin axis (rigid sail)
    stay_height_m: float = 5.0  # stays meet the spin axis at z = +-this


def _check_value(value, default, at: str):
    """``value`` of the type of ``default``; ``at`` names the key in errors (``FILE: scenario.NAME.KEY``)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"{at}: expected true or false; got {value!r}")
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{at}: expected an integer; got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise InputError(f"{at}: expected a string; got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{at}: expected a finite number; got {value!r}")
    check_magnitude(float(value), lambda what: InputError(f"{at}: {what}"))
    return float(value)


def scenario_from_mapping(name: str, table: dict, where: str, origins: Mapping[str, str] | None = None) -> Scenario:
    """Validate one ``[scenario.NAME]`` table.

    Errors name ``where.KEY``, or ``origins[KEY]`` for a key given elsewhere (a campaign's override).
    """
    origins = origins or {}

    def at(key: str) -> str:
        return origins.get(key, f"{where}.{key}")

    known = {f.name: f for f in fields(Scenario)}
    values = {}
    for key, value in table.items():
        if key not in known or key == "name":
            raise InputError(f"{at(key)}: unknown key{suggest(key, set(known) - {'name'})}; "
                             "see sim/configs/mpm_scenarios.toml for the keys")
        default = known[key].default
        values[key] = _check_value(value, 1.0 if default is None else default, at(key))
    sc = Scenario(name=name, **values)
    positive = ("stiffness_scale", "tether_stiffness_scale", "safety_factor", "duration_s", "sample_rate_hz",
                "diagnostics_interval_s", "snapshot_interval_s", "gather_factor", "stay_height_m")
    for key in positive:
        if not getattr(sc, key) > 0:
            raise InputError(f"{at(key)}: must be > 0; got {getattr(sc, key)!r}")
    if sc.resolution < 2 or sc.resolution % 2:
        raise InputError(f"{at('resolution')}: must be an even integer >= 2; got {sc.resolution}")
    if sc.integrator not in INTEGRATORS:
        raise InputError(f"{at('integrator')}: must be one of {', '.join(INTEGRATORS)}; got {sc.integrator!r}")
    if sc.start not in START_KINDS:
        raise InputError(f"{at('start')}: must be one of {', '.join(START_KINDS)}; got {sc.start!r}")
    if sc.start == "gathered" and not sc.split_quadrants:
        raise InputError(f"{at('split_quadrants')}: a gathered start needs split_quadrants = true")
    if not 0 <= sc.compression_alpha <= 1:
        raise InputError(f"{at('compression_alpha')}: must be in [0, 1]; got {sc.compression_alpha}")
    if sc.perturbation_rate_rad_s < 0 or sc.perturbation_deflection_rad < 0:
        key = "perturbation_rate_rad_s" if sc.perturbation_rate_rad_s < 0 else "perturbation_deflection_rad"
        raise InputError(f"{at(key)}: a standard deviation, >= 0; got {getattr(sc, key)!r}")
    if not 0 <= sc.perturbation_asymmetry_rel <= MAX_ASYMMETRY_REL:
        raise InputError(f"{at('perturbation_asymmetry_rel')}: a relative standard deviation in [0, "
                         f"{MAX_ASYMMETRY_REL}]; got {sc.perturbation_asymmetry_rel!r}")
    if sc.damping_ratio < 0 or sc.stay_stiffness_n_m < 0:
        key = "damping_ratio" if sc.damping_ratio < 0 else "stay_stiffness_n_m"
        raise InputError(f"{at(key)}: must be >= 0; got {getattr(sc, key)!r}")
    if sc.safety_factor > 1:
        raise InputError(f"{at('safety_factor')}: must be <= 1 (a fraction of the stability limit)")
    if sc.spin_rate_hz is not None and not sc.spin_rate_hz > 0:
        raise InputError(f"{at('spin_rate_hz')}: must be > 0; got {sc.spin_rate_hz}")
    if not 0 < sc.gather_factor <= 1:
        raise InputError(f"{at('gather_factor')}: must be in (0, 1]; got {sc.gather_factor}")
    if not abs(sc.deflection_rad) <= MAX_DEFLECTION_RAD:
        raise InputError(f"{at('deflection_rad')}: must be in [-{MAX_DEFLECTION_RAD}, {MAX_DEFLECTION_RAD}] rad "
                         f"(a small first-mode slope); got {sc.deflection_rad!r}")
    if not abs(sc.transverse_rate_rad_s) <= MAX_TRANSVERSE_RATE_RAD_S:
        raise InputError(f"{at('transverse_rate_rad_s')}: must be within +-{MAX_TRANSVERSE_RATE_RAD_S} rad/s; "
                         f"got {sc.transverse_rate_rad_s!r}")
    if sc.sample_rate_hz > MAX_SAMPLE_RATE_HZ:
        raise InputError(f"{at('sample_rate_hz')}: must be <= {MAX_SAMPLE_RATE_HZ:g} Hz; got {sc.sample_rate_hz:g}")
    if round(sc.duration_s * sc.sample_rate_hz) < MIN_SAMPLES:
        raise InputError(f"{at('duration_s')}: {sc.duration_s:g} s at {sc.sample_rate_hz:g} Hz records "
                         f"{round(sc.duration_s * sc.sample_rate_hz)} sample(s); give a span of at least "
                         f"{MIN_SAMPLES / sc.sample_rate_hz:g} s")
    return sc


def load_scenarios(path: str | os.PathLike = DEFAULT_SCENARIOS) -> dict[str, Scenario]:
    """All scenarios of a scenario TOML file, by name."""
    path = Path(path)
    data = read_toml(path, "scenario")
    check_keys(data, ("scenario", "firing"), "", str(path))
    tables = data.get("scenario")
    if not isinstance(tables, dict) or not tables:
        raise InputError(f"{path}: no [scenario.NAME] tables; add at least one")
    for name, t in tables.items():
        if not isinstance(t, dict):
            raise InputError(f"{path}: scenario.{name}: expected a table [scenario.{name}]; got {t!r}")
    firings = data.get("firing", {})
    if not isinstance(firings, dict):
        raise InputError(f"{path}: firing: expected [firing.NAME] tables; got {firings!r}")
    for name in firings:
        if name not in tables:
            raise InputError(f"{path}: firing.{name}: no scenario {name!r} to fire in"
                             f"{suggest(name, tables)}; name a [scenario.NAME] of this file")
    return {name: scenario_from_mapping(name, t, f"{path}: scenario.{name}") for name, t in tables.items()}


def load_scenario(name: str, path: str | os.PathLike = DEFAULT_SCENARIOS) -> Scenario:
    """One scenario by name; InputError listing the known names otherwise."""
    scenarios = load_scenarios(path)
    if name not in scenarios:
        raise InputError(f"{path}: no scenario {name!r}; known: {', '.join(sorted(scenarios))}")
    return scenarios[name]


# ---- the spacecraft config as the MPM sees it ------------------------------------------


def geometry_from_spacecraft(sc) -> SailGeometry:
    """The MPM's plain parameters from a :class:`sim.config.Spacecraft`."""
    body, sail, tether = sc.body, sc.sail, sc.tether
    if body.ix_kg_m2 is not None:
        ix, iz = body.ix_kg_m2, body.iz_kg_m2
    else:  # uniform solid cylinder about its centre (the config's stated default)
        ix = body.mass_kg * (3 * body.radius_m**2 + body.height_m**2) / 12.0
        iz = body.mass_kg * body.radius_m**2 / 2.0
    patches = tuple(
        PatchGeometry(az, p.radial_span_m[0], p.radial_span_m[1], p.width_m, p.areal_density_kg_m2)
        for p in sail.patches for az in p.azimuths_rad()
    )
    return SailGeometry(
        half_diagonal_m=sail.half_diagonal_m, corner_azimuth_rad=math.radians(sail.corner_azimuth_deg),
        attachment_radius_m=sail.attachment_radius_m, membrane_areal_density_kg_m2=sail.areal_density_kg_m2,
        membrane_eh_n_m=sail.youngs_modulus_pa * sail.thickness_m, poisson_ratio=sail.poisson_ratio,
        tip_mass_kg=sail.tip_mass_kg, patches=patches, tether_count=tether.count, tether_mass_kg=tether.mass_kg,
        tether_axial_stiffness_n=tether.axial_stiffness_n, body_mass_kg=body.mass_kg, body_radius_m=body.radius_m,
        body_height_m=body.height_m,
        body_ix_kg_m2=ix, body_iz_kg_m2=iz)


def build_model(mesh: Mesh, scenario: Scenario) -> Model:
    """Springs, links and damping of ``scenario`` on ``mesh``."""
    m = mesh.mass
    si, sj = mesh.springs[:, 0], mesh.springs[:, 1]
    k = mesh.spring_k * scenario.stiffness_scale
    c = 2.0 * scenario.damping_ratio * np.sqrt(k * m[si] * m[sj] / (m[si] + m[sj]))
    alpha = np.full(k.size, scenario.compression_alpha)
    # Tethers: strings, no compression stiffness.
    lp = [mesh.tether_node]
    la = [mesh.tether_attach_b]
    ll0 = [mesh.tether_l0]
    lk = [mesh.tether_k * scenario.tether_stiffness_scale]
    lalpha = [np.zeros(mesh.tether_node.size)]
    if scenario.stay_stiffness_n_m > 0:
        for z in (scenario.stay_height_m, -scenario.stay_height_m):
            att = np.tile([0.0, 0.0, z], (m.size, 1))
            lp.append(np.arange(m.size))
            la.append(att)
            ll0.append(np.linalg.norm(mesh.x0 - att, axis=1))
            lk.append(np.full(m.size, scenario.stay_stiffness_n_m))
            lalpha.append(np.ones(m.size))  # stays push as well as pull: a rigid truss
    lp_a = np.concatenate(lp)
    lk_a = np.concatenate(lk)
    lc = 2.0 * scenario.damping_ratio * np.sqrt(lk_a * m[lp_a])
    return make_model(m, si, sj, mesh.spring_l0, k, c, alpha, lp_a, np.concatenate(la), np.concatenate(ll0),
                      lk_a, lc, np.concatenate(lalpha), mesh.body_mass_kg, mesh.body_inertia_kg_m2)


def asymmetry_factors(scenario: Scenario, count: int, stream: int) -> np.ndarray:
    """``count`` factors 1 + e, e drawn with standard deviation ``perturbation_asymmetry_rel``
    from the member's seed and ``stream`` (all ones when the scenario is not perturbed)."""
    if scenario.perturbation_seed < 0 or not scenario.perturbation_asymmetry_rel:
        return np.ones(count)
    rng = np.random.default_rng([scenario.perturbation_seed, stream])
    return 1.0 + rng.normal(0.0, scenario.perturbation_asymmetry_rel, size=count)


def fold_factors(scenario: Scenario) -> np.ndarray:
    """Each quarter panel's factor on the gathered start's fold (an uneven release), shape (4,)."""
    return asymmetry_factors(scenario, 4, _FOLD_STREAM)


def thrust_factors(scenario: Scenario, thruster_ids) -> dict[int, float]:
    """Each thruster's factor on its thrust (thrusters of one group giving unequal impulse).

    Drawn in the order of the sorted thruster ids, so a schedule's order does not change them.
    """
    ids = sorted(thruster_ids)
    return dict(zip(ids, asymmetry_factors(scenario, len(ids), _THRUST_STREAM).tolist(), strict=True))


def gathered_positions(mesh: Mesh, gather_factor: float | np.ndarray) -> np.ndarray:
    """First-stage cross: each quarter panel fan-folded towards the centre line of its arm.

    Every radial line of the mesh keeps its hinge (its point on the hole's edge, held
    by the tethers) and its length, and is turned about the hinge towards the arm:
    its azimuth offset from the arm is scaled by ``gather_factor``. Distances along a
    line are kept and those across lines shrink, so no spring is stretched and the
    folded membrane starts slack. Released, centrifugal force swings each line back
    to radial about its hinge, which spreads the panel to the square. An array of four
    factors gives each quarter panel (by ``mesh.quadrant``) its own.
    """
    arm = mesh.arm_azimuth_rad[mesh.quadrant]
    if np.ndim(gather_factor):
        gather_factor = np.minimum(np.asarray(gather_factor, dtype=float)[mesh.quadrant], 1.0)
    xy = mesh.x0[:, :2]
    theta = np.arctan2(xy[:, 1], xy[:, 0])
    offset = np.angle(np.exp(1j * (theta - arm)))  # wrapped to (-pi, pi]
    ra = mesh.attachment_radius_m
    along = np.hypot(xy[:, 0], xy[:, 1]) - ra  # the mesh's lines are rays from the axis
    phi = arm + gather_factor * offset
    out = mesh.x0.copy()
    out[:, 0] = ra * np.cos(theta) + along * np.cos(phi)
    out[:, 1] = ra * np.sin(theta) + along * np.sin(phi)
    return out


def spin_axis_inertia(x: np.ndarray, mesh: Mesh) -> float:
    """J: the whole craft's moment of inertia about the spin axis [kg m^2] with particles at x."""
    return float(mesh.body_inertia_kg_m2[2] + np.sum(mesh.mass * (x[:, 0] ** 2 + x[:, 1] ** 2)))


def initial_state(mesh: Mesh, scenario: Scenario, spin_rate_hz: float) -> tuple[np.ndarray, float]:
    """(state vector, initial spin rate [rad/s]) of the scenario's start.

    The craft starts as a rigid body turning at (transverse_rate, 0, Omega0) in
    the body frame, aligned with the inertial frame. For a gathered start
    Omega0 is chosen so that, with angular momentum conserved, the spin after
    deployment is ``spin_rate_hz``: Omega0 = Omega J_deployed / J_gathered.
    """
    omega = 2.0 * math.pi * spin_rate_hz
    if scenario.start == "gathered":
        x = gathered_positions(mesh, scenario.gather_factor * fold_factors(scenario))
        omega0 = omega * spin_axis_inertia(mesh.x0, mesh) / spin_axis_inertia(x, mesh)
    else:
        x = mesh.x0.copy()
        omega0 = omega
        if scenario.deflection_rad:
            r = np.hypot(x[:, 0], x[:, 1])
            theta = np.arctan2(x[:, 1], x[:, 0])
            x[:, 2] += (r - mesh.attachment_radius_m) * scenario.deflection_rad * np.sin(theta)
    w = np.array([scenario.transverse_rate_rad_s, 0.0, omega0])
    if scenario.perturbation_seed >= 0:
        rng = np.random.default_rng([scenario.perturbation_seed, _START_STREAM])
        dw = rng.normal(0.0, scenario.perturbation_rate_rad_s, size=2)
        slope, azimuth = rng.normal(0.0, scenario.perturbation_deflection_rad), rng.uniform(0.0, 2.0 * math.pi)
        w[:2] += dw
        r = np.hypot(x[:, 0], x[:, 1])
        theta = np.arctan2(x[:, 1], x[:, 0])
        x[:, 2] += np.maximum(r - mesh.attachment_radius_m, 0.0) * slope * np.sin(theta - azimuth)
    v = np.cross(w, x)
    y = pack(x, v, np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), w)
    return y, omega0


def with_overrides(scenario: Scenario, _where: str | None = None, _origins: Mapping[str, str] | None = None,
                   **changes) -> Scenario:
    """A copy of the scenario with some fields changed (None values are ignored), validated again.

    ``_where`` names the overrides' origin in errors [default: the command line's]; ``_origins``
    names each key's own (KEY -> ``FILE: dotted.key``) where the keys come from different places.
    """
    new = replace(scenario, **{k: v for k, v in changes.items() if v is not None})
    table = {f.name: getattr(new, f.name) for f in fields(Scenario)
             if f.name != "name" and getattr(new, f.name) is not None}
    return scenario_from_mapping(new.name, table, _where or f"scenario {new.name} (with command-line overrides)",
                                 _origins)
