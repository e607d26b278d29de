"""Thrusters and their plume as external forces on the MPM (paper section 3.2, Figs. 10-13).

While a thruster fires, three loads act on the craft (docs/model.md section 3):

- the **reaction** ``-thrust * direction`` on the main body, applied at the
  nozzle (body-frame position and direction from the config, so it turns with
  the body's attitude);
- the **plume on the sail**: free-molecule impingement on every sail triangle
  at its current position, the nozzle and plume axis carried with the body,
  shared among the triangle's three particles (:func:`sim.plume.sail_particle_forces`);
  triangles hidden behind the main body get nothing;
- the **plume on the body**: the same on the main body's surface panels
  (:func:`sim.plume.cylinder_panels`, :func:`sim.plume.body_plume_load`).

The plume gas leaves the craft, so none of these is internal: the craft's
linear and angular momentum change by their impulses.

Everything is computed in the body frame (the body's centre of mass at the
origin, the cylinder about Z, as :func:`sim.plume.shadowed_by_cylinder`
expects) and the particle and body forces are rotated to the inertial frame
the MPM integrates in; the body torque stays in the body frame.

**Pulse timing.** :func:`sim.mpm.integrate.integrate_sampled` evaluates the external
callback at the start of each hold interval (:func:`sim.mpm.integrate.hold_interval`,
an eighth of a telemetry sample) and holds it. Each thruster's thrust is
weighted by the fraction of the hold interval its pulse train is on
(:func:`on_fraction`), so a pulse's impulse is exact whatever its edges; a
schedule whose edges fall on hold boundaries (the shipped one) is also exact
in time. The plume forces are linear in thrust (mass flow and density scale
with it), so the weighting applies to them as well.

A scenario's firing schedule lives beside it in the scenario TOML, as
``[firing.NAME]`` (``plume = true|false``) with ``[[firing.NAME.pulses]]``
tables (:class:`sim.plume.PulseTrain`: group, start_s, duration_s, period_s, count).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spinsail.core.errors import InputError
from spinsail.core.tomltable import suggest
from spinsail.core.tomlfile import read_toml
from spinsail.sim.mpm.forces import rotation_matrix, unpack
from spinsail.sim.plume import (PlumeParams, PulseTrain, body_plume_load, cylinder_panels, sail_particle_forces,
                       thruster_reaction)

Panels = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Firing:
    """A scenario's thruster schedule and whether the plume is modelled."""

    pulses: tuple[PulseTrain, ...] = ()
    plume: bool = True

    @property
    def thruster_ids(self) -> tuple[int, ...]:
        return tuple(sorted({i for train in self.pulses for i in train.group}))

    @property
    def end_s(self) -> float:
        """End of the last pulse [s] (0 with no pulses)."""
        return max((train.end_s for train in self.pulses), default=0.0)


def firing_from_mapping(table: Mapping, where: str) -> Firing:
    """Validate one ``[firing.NAME]`` table."""
    if not isinstance(table, Mapping):
        raise InputError(f"{where}: expected a table; got {type(table).__name__}")
    extra = sorted(set(table) - {"plume", "pulses"})
    if extra:
        raise InputError(f"{where}.{extra[0]}: unknown key{suggest(extra[0], ('plume', 'pulses'))}; "
                         "expected plume and [[...pulses]]")
    plume = table.get("plume", True)
    if not isinstance(plume, bool):
        raise InputError(f"{where}.plume: expected true or false; got {plume!r}")
    pulses = table.get("pulses", [])
    if not isinstance(pulses, list):
        raise InputError(f"{where}.pulses: expected an array of tables [[...pulses]]")
    trains = tuple(PulseTrain.from_mapping(p, where=f"{where}.pulses[{k}]") for k, p in enumerate(pulses))
    return Firing(trains, plume)


def load_firing(name: str, path: str | os.PathLike) -> Firing:
    """The ``[firing.NAME]`` table of a scenario file; an empty Firing if there is none."""
    path = Path(path)
    data = read_toml(path, "scenario")
    tables = data.get("firing", {})
    if not isinstance(tables, Mapping):
        raise InputError(f"{path}: firing: expected [firing.NAME] tables; got {tables!r}")
    if name not in tables:
        return Firing()
    return firing_from_mapping(tables[name], f"{path}: firing.{name}")


def check_firing(firing: Firing, craft, plume: bool | None = None) -> None:
    """InputError if a pulse train names a thruster the config lacks, or the plume has no [plume] table."""
    for i in firing.thruster_ids:
        craft.thruster(i)
    if firing.pulses and (firing.plume if plume is None else plume) and craft.plume is None:
        raise InputError(f"{craft.source}: plume: the config has no [plume] table; add one or switch the "
                         f"plume off (--no-plume)")


# ---- pulse timing ----------------------------------------------------------------


def on_fraction(t0_s: float, t1_s: float, train: PulseTrain) -> float:
    """Fraction of the interval [t0, t1) during which ``train`` is on [1]."""
    if not t1_s > t0_s:
        return 0.0
    if train.count == 1:
        ks = range(1)
    else:
        k0 = max(0, math.floor((t0_s - train.start_s - train.duration_s) / train.period_s))
        k1 = min(train.count - 1, math.floor((t1_s - train.start_s) / train.period_s))
        ks = range(k0, k1 + 1)
    on = 0.0
    for k in ks:
        a = train.start_s + k * train.period_s
        on += max(0.0, min(t1_s, a + train.duration_s) - max(t0_s, a))
    return min(1.0, on / (t1_s - t0_s))


def thruster_weights(t0_s: float, t1_s: float, schedule: Sequence[PulseTrain]) -> dict[int, float]:
    """Thruster id -> fraction of [t0, t1) it fires [1] (only thrusters that fire at all)."""
    out: dict[int, float] = {}
    for train in schedule:
        f = on_fraction(t0_s, t1_s, train)
        if f > 0.0:
            for i in train.group:
                out[i] = min(1.0, out.get(i, 0.0) + f)
    return out


# ---- loads -------------------------------------------------------------------------


@dataclass(frozen=True)
class Loads:
    """External loads of firing thrusters on the MPM's state, by source.

    ``sail_f`` (N, 3) [N, inertial] on the particles; ``reaction_f`` and
    ``body_plume_f`` (3,) [N, inertial] on the main body; ``reaction_torque_b``
    and ``body_plume_torque_b`` (3,) [N m, body frame] about the body's centre of mass.
    """

    sail_f: np.ndarray
    reaction_f: np.ndarray
    body_plume_f: np.ndarray
    reaction_torque_b: np.ndarray
    body_plume_torque_b: np.ndarray

    def as_external(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(per-particle force [N], body force [N], body torque [N m, body frame]) for the kernel."""
        return (self.sail_f, self.reaction_f + self.body_plume_f,
                self.reaction_torque_b + self.body_plume_torque_b)


def firing_loads(y: np.ndarray, n_particles: int, triangles: np.ndarray, positions_b: np.ndarray,
                 directions_b: np.ndarray, thrusts_n: np.ndarray, params: PlumeParams | None,
                 panels: Panels, body_radius_m: float, body_height_m: float) -> Loads:
    """Loads of thrusters firing with ``thrusts_n`` [N] on the MPM state ``y``.

    Parameters
    ----------
    y : ndarray
        MPM state (:mod:`sim.mpm.forces` layout).
    n_particles : int
        N, the number of sail particles.
    triangles : ndarray of int, shape (M, 3)
        Sail triangles (particle indices).
    positions_b : ndarray, shape (K, 3)
        Nozzles, body frame [m].
    directions_b : ndarray, shape (K, 3)
        Unit plume axes, body frame [-].
    thrusts_n : ndarray, shape (K,)
        Thrust of each, already weighted by its on-fraction [N].
    params : PlumeParams or None
        Plume parameters, or None for no plume (reaction only).
    panels : Panels
        The body's surface panels in the body frame (centres [m], outward normals, areas [m^2]).
    body_radius_m, body_height_m : float
        The main body cylinder, for shadowing the sail [m].

    Returns
    -------
    Loads
        Force on each sail particle [N, inertial], reaction and plume force on the body
        [N, inertial] and their torques [N m, body frame].
    """
    x, _, r, _, q, _ = unpack(y, n_particles)
    c_bi = rotation_matrix(q)
    zero = np.zeros(3)
    thrusts = np.asarray(thrusts_n, dtype=float)
    live = thrusts > 0.0
    if not live.any():
        return Loads(np.zeros((n_particles, 3)), zero, zero.copy(), zero.copy(), zero.copy())
    pos, dirs, thrusts = np.asarray(positions_b)[live], np.asarray(directions_b)[live], thrusts[live]
    f_react_b, t_react_b = thruster_reaction(pos, dirs, thrusts, zero)
    sail_b = np.zeros((n_particles, 3))
    f_body_b, t_body_b = zero.copy(), zero.copy()
    if params is not None:
        x_b = (x - r) @ c_bi
        for p, d, f in zip(pos, dirs, thrusts):
            sail_b += sail_particle_forces(x_b, triangles, p, d, f, params,
                                           body_radius_m=body_radius_m, body_height_m=body_height_m)
            fb, tb = body_plume_load(*panels, p, d, f, params, zero)
            f_body_b += fb
            t_body_b += tb
    return Loads(sail_b @ c_bi.T, c_bi @ f_react_b, c_bi @ f_body_b, t_react_b, t_body_b)


def make_external(craft, triangles: np.ndarray, n_particles: int, firing: Firing, hold_s: float,
                  *, plume: bool | None = None, thrust_factors: Mapping[int, float] | None = None,
                  record: Callable[[float, np.ndarray, Loads], None] | None = None
                  ) -> Callable[[float, np.ndarray], tuple]:
    """The ``external(t, y)`` callback of :func:`sim.mpm.integrate.integrate_sampled` for a schedule.

    Each call covers the hold interval [t, t + hold_s) [s]; thrusts are weighted by
    their on-fraction in it. ``plume`` overrides ``firing.plume``; ``thrust_factors``
    scales each thruster's thrust by id (an ensemble member's asymmetry; missing ids: 1);
    ``record``, if given, is called with (t, y, loads) whenever a thruster fires (for bookkeeping).
    """
    use_plume = firing.plume if plume is None else plume
    check_firing(firing, craft, use_plume)
    params = PlumeParams.from_mapping(craft.plume, source=str(craft.source)) if use_plume else None
    ids = firing.thruster_ids
    positions = np.array([craft.thruster(i).position_m for i in ids], dtype=float).reshape(-1, 3)
    directions = np.array([craft.thruster(i).direction for i in ids], dtype=float).reshape(-1, 3)
    factors = thrust_factors or {}
    thrusts = np.array([craft.thruster(i).thrust_n * factors.get(i, 1.0) for i in ids], dtype=float)
    panels = cylinder_panels(craft.body.radius_m, craft.body.height_m)
    tri = np.asarray(triangles)

    def external(t: float, y: np.ndarray):
        w = thruster_weights(t, t + hold_s, firing.pulses)
        if not w:
            return None, None, None
        weights = np.array([w.get(i, 0.0) for i in ids])
        loads = firing_loads(y, n_particles, tri, positions, directions, thrusts * weights, params, panels,
                             craft.body.radius_m, craft.body.height_m)
        if record is not None:
            record(t, y, loads)
        return loads.as_external()

    return external


def describe_firing(firing: Firing, craft, plume: bool, hold_s: float,
                    thrust_factors: Mapping[int, float] | None = None) -> list[str]:
    """Human-readable lines: the pulse trains, their thrusts and how the forces are held."""
    if not firing.pulses:
        return []
    factors = thrust_factors or {}
    lines = [f"firing: plume {'on' if plume else 'off'}; forces held over {hold_s:g} s, thrust weighted "
             f"by each pulse's on-fraction"]
    for tr in firing.pulses:
        thrust = ", ".join(f"{craft.thruster(i).thrust_n * factors.get(i, 1.0):.6g} N" for i in tr.group)
        lines.append(f"  thrusters {','.join(map(str, tr.group))} ({thrust}): {tr.count} pulses of "
                     f"{tr.duration_s:g} s every {tr.period_s:g} s from {tr.start_s:g} s (last ends "
                     f"{tr.end_s:g} s)")
    return lines
