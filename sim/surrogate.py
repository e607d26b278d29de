"""SURROGATE IKAROS-like gyro telemetry: a deterministic, seeded generator.

No IKAROS flight telemetry is public. This module writes raw, downlink-like CSV
files that stand in for it, and says "surrogate" in every file name, header line
and metadata field. Nothing here is flight data.

What is programmed (docs/model.md section 4; the paper's Figs. 7, 8a, 14 and Tables 3, 4):

- ``surrogate_deployment``: 22 000 s around the second-stage deployment. The spin
  drops from 0.0600 Hz (assumed: Fig. 7's z-rate axis runs 10-30 deg/s and the
  spin is "higher before") to 0.0417 Hz with a 30 s time constant (the sail
  "expands quickly"). Transverse rates start at the deployment: B0 at the flight
  peak 0.0371 Hz (Table 3) and B1, B2 at the FMM normalised values 1.50 and 1.99
  times 0.0417 Hz (Fig. 8a shows both).
- ``surrogate_reorientation``: 22 000 s around a reorientation with thrusters 3
  and 4 at spin 0.0247 Hz (the corrected Table 4 value). Six pulses, one per spin
  period, are flagged in the ``thr`` channel (bit mask 0b1100 = thrusters 3 and 4).
  The modes build up linearly over the pulse train and then decay: 0.0488 Hz and
  0.0391 Hz (Table 4 flight peaks, first and second by height) and B0 = 0.884
  times 0.0247 Hz (the "other peak" the paper names).

Amplitudes and damping ratios are the project's choice (documented in
:data:`DEPLOYMENT` and :data:`REORIENTATION`): Fig. 7 shows transverse rates of
about 1 deg/s decaying over thousands of seconds, so B0 gets about 1 deg/s and a
damping ratio giving a decay time of about 3000 s; the sail modes are weaker and
decay faster, as in Fig. 8a where B1 and B2 sit one to two decades below B0.

Each transverse mode is a circular whirl in the body frame,
``wx + i wy = A exp(-zeta w_n tau) exp(i (s w_d tau + phase))`` with
``w_d = 2 pi f`` (f is the programmed, observed, damped frequency),
``w_n = w_d / sqrt(1 - zeta^2)`` and whirl sense s = +1 or -1 (assumed; the x-axis
spectrum does not depend on it).

Sensor and downlink effects: white noise, a slowly drifting bias (offset, linear
drift and a slow sinusoid, per axis), quantisation to 0.001 deg/s, a few gaps
(missing rows; one long gap outside the analysis windows), duplicated packets
(repeated rows) and two corrupted rows (a saturation code) that ingest must
quarantine.

Programmed changes (:class:`ModeChange`, the ``changes`` of an :class:`EventSpec` or a
:class:`LongRecordSpec`, none by default): from a time on, a mode's frequency and damping ratio
move by given fractions, at once (a step) or linearly over a span (a drift); the phase and the
decay follow the changed values continuously. The bundled files carry none.

A long record (:class:`LongRecordSpec`, :func:`write_long_record`): weeks to a year of 1 Hz
canonical telemetry for the mode tracker's tests and benchmark, written one row group (a day)
at a time so that the record is never held in memory. Its modes are kept going by random
forcing (ambient excitation: each mode a damped whirl driven by white noise, so the line has the
mode's width), the spin is steady, and thruster pulses are flagged in ``thruster_flag``.

Run ``python -m spinsail.sim.surrogate --out data/ikaros`` (``make data``) to regenerate the
files byte for byte.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import pandas as pd

from spinsail.core import products
from spinsail.core.atomic import write_text
from spinsail.core.telemetry import make_metadata, write_telemetry_chunks

SEED = 20100609  # fixed: the bundled files must regenerate byte for byte
SAMPLE_PERIOD_S = 1.0  # Figs. 8 and 15 span 0 to 0.5 Hz, so the flight rates are at about 1 Hz
DURATION_S = 22_000.0  # at least 20 000 s around each event (Fig. 7 spans about 20 000 s)
QUANTUM_DEG_S = 0.001  # assumed gyro output resolution
NOISE_DEG_S = 0.002  # assumed white noise, 1 sigma per sample
SATURATION_CODE_DEG_S = 3276.7  # what a corrupted packet carries; far beyond any physical rate
THRUSTERS_3_AND_4 = 0b1100  # thruster flag channel: bit k-1 set while thruster k fires


@dataclass(frozen=True)
class Mode:
    """One damped whirl of the transverse rates."""

    label: str
    f_hz: float  # damped (observed) frequency
    zeta: float  # damping ratio
    amplitude_deg_s: float  # at the reference time (excitation end)
    whirl: int  # +1 forward, -1 backward (assumed)
    phase_rad: float


CHANGE_KINDS = ("step", "drift")


@dataclass(frozen=True)
class ModeChange:
    """A programmed change of one mode: from ``t_s`` [s] on, its frequency and damping ratio move.

    ``f_rel`` and ``zeta_rel`` are fractions of the mode's programmed values (0.01: up by 1 %);
    a ``step`` takes them at ``t_s``, a ``drift`` linearly over ``duration_s`` [s] from ``t_s``.
    Several changes of one mode add.
    """

    mode: str  # the Mode's label
    t_s: float
    kind: str = "step"
    f_rel: float = 0.0
    zeta_rel: float = 0.0
    duration_s: float = 0.0  # of a drift

    def __post_init__(self) -> None:
        if self.kind not in CHANGE_KINDS:
            raise ValueError(f"ModeChange kind {self.kind!r}: give one of {', '.join(CHANGE_KINDS)}")
        if self.kind == "drift" and not self.duration_s > 0:
            raise ValueError(f"ModeChange drift of {self.mode}: give duration_s > 0 s")

    def fraction(self, t: np.ndarray) -> np.ndarray:
        """How much of the change has happened at times t [s]: 0 before, 1 after, a ramp during a drift."""
        if self.kind == "step":
            return (t >= self.t_s).astype(np.float64)
        return np.clip((t - self.t_s) / self.duration_s, 0.0, 1.0)


def mode_history(mode: Mode, changes: tuple[ModeChange, ...], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(damped frequency f [Hz], damping ratio zeta [1]) of ``mode`` at times t [s], its ``changes`` applied."""
    f_scale = np.ones(t.shape)
    zeta_scale = np.ones(t.shape)
    for change in changes:
        if change.mode == mode.label:
            share = change.fraction(t)
            f_scale += change.f_rel * share
            zeta_scale += change.zeta_rel * share
    return mode.f_hz * f_scale, mode.zeta * zeta_scale


def _integral_from(t: np.ndarray, rate: np.ndarray, t0: float) -> np.ndarray:
    """The integral of ``rate`` (sampled at increasing t) from t0 to each t, by the trapezoid rule."""
    cumulative = np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))))
    return cumulative - np.interp(t0, t, cumulative)


@dataclass(frozen=True)
class Bias:
    """Slowly drifting gyro bias of one axis: offset + drift * t + slow sinusoid."""

    offset_deg_s: float
    drift_deg_s_per_s: float
    wander_deg_s: float
    wander_period_s: float
    wander_phase_rad: float

    def at(self, t: np.ndarray) -> np.ndarray:
        return (
            self.offset_deg_s
            + self.drift_deg_s_per_s * t
            + self.wander_deg_s * np.sin(2.0 * math.pi * t / self.wander_period_s + self.wander_phase_rad)
        )


@dataclass(frozen=True)
class EventSpec:
    """Everything programmed into one surrogate file. Times t are seconds since the file's first sample."""

    name: str  # catalogue name of the event
    kind: str  # deployment | reorientation
    stem: str  # file name stem (always starts with "surrogate_")
    start_utc: str  # UTC of the first sample (t = 0); illustrative dates
    event_t_s: float  # event time (deployment start / first thruster pulse)
    spin_before_hz: float
    spin_after_hz: float
    spin_time_constant_s: float  # of the spin change at the event
    spin_drift_hz_per_s: float  # slow spin change after the event (assumed)
    excitation_s: float  # modes build up linearly over this long from event_t_s
    modes: tuple[Mode, ...]
    pulses_t_s: tuple[float, ...] = ()  # thruster pulse starts
    pulse_length_s: float = 0.0
    long_gap: tuple[float, float] = (0.0, 0.0)  # [start, end) with no rows, outside the analysis window
    short_gaps: tuple[tuple[float, float], ...] = ()  # [start, end) with no rows, inside the window
    n_duplicates: int = 6
    n_corrupted: int = 2
    bias_deg_s: tuple[Bias, Bias, Bias] = field(default=())  # x, y, z
    window_offset_s: float = 0.0  # catalogue window start, after the event
    window_duration_s: float = 10_000.0
    spacecraft: str = "IKAROS"  # the craft the rates stand in for (recorded in the mapping and the header)
    duration_s: float = DURATION_S  # span of the file [s]
    changes: tuple[ModeChange, ...] = ()  # programmed changes of the modes; none in the bundled files

    @property
    def excitation_end_s(self) -> float:
        return self.event_t_s + self.excitation_s


def _biases(x: float, y: float, z: float, drifting: bool = True) -> tuple[Bias, Bias, Bias]:
    """Offsets x, y, z [deg/s] with each axis's slow wander; ``drifting``: and its linear drift."""
    on = 1.0 if drifting else 0.0
    return (
        Bias(x, on * 2.0e-8, 0.0004, 31_000.0, 0.3),
        Bias(y, on * -1.5e-8, 0.0003, 27_000.0, 2.1),
        Bias(z, on * 1.0e-8, 0.0002, 35_000.0, 4.0),
    )


_DEPLOY_SPIN_HZ = 0.0417  # Table 3
DEPLOYMENT = EventSpec(
    name="deployment",
    kind="deployment",
    stem="surrogate_deployment",
    start_utc="2010-06-09T06:00:00Z",
    event_t_s=6000.0,
    spin_before_hz=0.0600,
    spin_after_hz=_DEPLOY_SPIN_HZ,
    spin_time_constant_s=30.0,
    spin_drift_hz_per_s=-2.0e-10,
    excitation_s=0.0,
    modes=(
        # B0, nutation: flight first peak (Table 3); decay time 1/(zeta w_n) ~ 2900 s, Fig. 7.
        Mode("B0", 0.0371, 0.0015, 1.20, +1, 0.4),
        # B1, B2: FMM normalised 1.50 and 1.99 (Fig. 8a); weaker and faster-decaying (~1270 s, ~1280 s).
        Mode("B1", 1.50 * _DEPLOY_SPIN_HZ, 0.0020, 0.15, -1, 1.7),
        Mode("B2", 1.99 * _DEPLOY_SPIN_HZ, 0.0015, 0.12, +1, 5.1),
    ),
    long_gap=(3000.0, 3200.0),
    short_gaps=((7620.0, 7624.0), (10_230.0, 10_239.0), (13_300.0, 13_315.0), (15_011.0, 15_012.0)),
    bias_deg_s=_biases(0.0012, -0.0008, 0.0015),
    window_offset_s=120.0,  # four spin time constants: the spin has settled
    window_duration_s=10_000.0,
)

_REORIENT_SPIN_HZ = 0.0247  # Table 4, corrected (docs/model.md section 4)
_PULSE_PERIOD_S = 1.0 / _REORIENT_SPIN_HZ  # one pulse per spin period, at the same spin phase
REORIENTATION = EventSpec(
    name="reorientation",
    kind="reorientation",
    stem="surrogate_reorientation",
    start_utc="2010-07-13T02:00:00Z",
    event_t_s=6000.0,
    spin_before_hz=_REORIENT_SPIN_HZ,
    spin_after_hz=_REORIENT_SPIN_HZ,
    spin_time_constant_s=30.0,
    spin_drift_hz_per_s=1.0e-10,
    excitation_s=5 * _PULSE_PERIOD_S + 3.0,
    modes=(
        # Flight first peak 0.0488 Hz (1.98, near B2) and second 0.0391 Hz (1.58), Table 4.
        Mode("first_peak", 0.0488, 0.0020, 0.80, +1, 2.6),
        Mode("second_peak", 0.0391, 0.0030, 0.70, -1, 0.9),
        # B0: the "other peak" the paper names, at 0.884 times the spin rate.
        Mode("B0", 0.884 * _REORIENT_SPIN_HZ, 0.0015, 0.06, +1, 4.4),
    ),
    pulses_t_s=tuple(6000.0 + k * _PULSE_PERIOD_S for k in range(6)),
    pulse_length_s=3.0,
    long_gap=(18_000.0, 18_150.0),
    short_gaps=((8_700.0, 8_706.0), (11_800.0, 11_811.0), (14_420.0, 14_428.0)),
    bias_deg_s=_biases(-0.0010, 0.0006, -0.0012),
    window_offset_s=270.0,  # a minute after the last pulse ends (202 s + 3 s)
    window_duration_s=10_000.0,
)

EVENTS = (DEPLOYMENT, REORIENTATION)


# ---- pure functions of arrays -----------------------------------------------------------------


def spin_rate_hz(t: np.ndarray, spec: EventSpec) -> np.ndarray:
    """Programmed spin rate [Hz] at times t [s]: a first-order change at the event, then a slow drift."""
    tau = t - spec.event_t_s
    after = spec.spin_after_hz + spec.spin_drift_hz_per_s * np.maximum(tau, 0.0)
    step = (spec.spin_before_hz - spec.spin_after_hz) * np.exp(-np.maximum(tau, 0.0) / spec.spin_time_constant_s)
    return np.where(tau < 0.0, spec.spin_before_hz, after + step)


def transverse_rates_deg_s(t: np.ndarray, spec: EventSpec) -> tuple[np.ndarray, np.ndarray]:
    """Programmed (wx, wy) [deg/s]: the modes, built up linearly over the excitation, then damped."""
    t_ref = spec.excitation_end_s
    if spec.excitation_s > 0.0:
        build_up = np.clip((t - spec.event_t_s) / spec.excitation_s, 0.0, 1.0)
    else:
        build_up = (t >= spec.event_t_s).astype(np.float64)
    tau = t - t_ref
    z = np.zeros(t.shape, dtype=np.complex128)
    for m in spec.modes:
        if any(c.mode == m.label for c in spec.changes):
            z += _changing_whirl(t, m, spec.changes, t_ref)
            continue
        w_d = 2.0 * math.pi * m.f_hz
        w_n = w_d / math.sqrt(1.0 - m.zeta**2)
        envelope = m.amplitude_deg_s * np.exp(-m.zeta * w_n * np.maximum(tau, 0.0))
        z += envelope * np.exp(1j * (m.whirl * w_d * tau + m.phase_rad))
    z *= build_up
    return z.real, z.imag


def _changing_whirl(t: np.ndarray, m: Mode, changes: tuple[ModeChange, ...], t_ref: float) -> np.ndarray:
    """The damped whirl of a mode whose frequency and damping change: phase and decay integrated over time."""
    f_hz, zeta = mode_history(m, changes, t)
    w_d = 2.0 * math.pi * f_hz
    decay_rate = zeta * w_d / np.sqrt(1.0 - zeta**2)  # zeta w_n [1/s]
    phase = _integral_from(t, w_d, t_ref)
    decay = np.where(t > t_ref, _integral_from(t, decay_rate, t_ref), 0.0)
    return m.amplitude_deg_s * np.exp(-decay) * np.exp(1j * (m.whirl * phase + m.phase_rad))


def thruster_flag(t: np.ndarray, spec: EventSpec) -> np.ndarray:
    """Thruster flag channel: THRUSTERS_3_AND_4 while a pulse fires, else 0."""
    flag = np.zeros(t.shape, dtype=np.int64)
    for t0 in spec.pulses_t_s:
        flag[(t >= t0) & (t < t0 + spec.pulse_length_s)] = THRUSTERS_3_AND_4
    return flag


def true_rates_deg_s(t: np.ndarray, spec: EventSpec) -> np.ndarray:
    """Programmed body rates (n, 3) [deg/s] before any sensor effect."""
    wx, wy = transverse_rates_deg_s(t, spec)
    wz = 360.0 * spin_rate_hz(t, spec)
    return np.column_stack([wx, wy, wz])


def measured_rates_deg_s(t: np.ndarray, spec: EventSpec, rng: np.random.Generator) -> np.ndarray:
    """Gyro output (n, 3) [deg/s]: true rates + drifting bias + white noise, quantised."""
    return gyro_output_deg_s(true_rates_deg_s(t, spec), t, spec.bias_deg_s, rng)


def gyro_output_deg_s(w: np.ndarray, t: np.ndarray, biases: tuple[Bias, Bias, Bias],
                      rng: np.random.Generator) -> np.ndarray:
    """What the gyro reports of true rates w (n, 3) [deg/s] at times t [s]: + bias + white noise, quantised."""
    for axis, bias in enumerate(biases):
        w[:, axis] += bias.at(t)
    w += rng.normal(0.0, NOISE_DEG_S, size=w.shape)
    return np.round(w / QUANTUM_DEG_S) * QUANTUM_DEG_S


def downlink_rows(spec: EventSpec, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Sample times t [s], rates [deg/s] and flags as the ground receives them.

    Rows inside the gaps are missing; ``n_duplicates`` packets arrive twice (the copy
    right after the original); ``n_corrupted`` rows carry the saturation code on one axis.
    """
    t = np.arange(0.0, spec.duration_s, SAMPLE_PERIOD_S)
    rates = measured_rates_deg_s(t, spec, rng)
    flag = thruster_flag(t, spec)
    keep = np.ones(t.size, dtype=bool)
    for start, end in (spec.long_gap, *spec.short_gaps):
        keep &= ~((t >= start) & (t < end))
    idx = np.nonzero(keep)[0]
    corrupted = np.sort(rng.choice(idx, size=spec.n_corrupted, replace=False))
    rates[corrupted, rng.integers(0, 3, size=spec.n_corrupted)] = SATURATION_CODE_DEG_S
    duplicated = np.sort(rng.choice(idx, size=spec.n_duplicates, replace=False))
    repeat = np.ones(t.size, dtype=np.int64)
    repeat[duplicated] = 2
    repeat[~keep] = 0
    return {
        "t": np.repeat(t, repeat),
        "rates_deg_s": np.repeat(rates, repeat, axis=0),
        "thr": np.repeat(flag, repeat),
        "duplicated_t": t[duplicated],
        "corrupted_t": t[corrupted],
    }


# ---- the long record: weeks to a year of ambient excitation ----------------------------------

DAY_S = 86_400.0
AR_BLOCK = 1024  # samples per step of the forced-whirl recursion (products over a block stay near 1)


@dataclass(frozen=True)
class LongRecordSpec:
    """A long SURROGATE record for mode tracking: steady spin, modes kept going by random forcing.

    Each mode is a damped whirl driven by complex white noise (a first-order recursion per
    sample), so its line has the width its damping gives it; ``amplitude_deg_s`` is the whirl's
    rms in the stationary state before any change (the forcing stays the same through a change,
    so a change of damping changes the amplitude too). The thruster pulses are flagged in
    ``thruster_flag`` only. Times t are seconds since ``start_utc``.
    """

    name: str = "surrogate_month"
    start_utc: str = "2010-08-01T00:00:00Z"  # illustrative
    duration_s: float = 30 * DAY_S
    spin_hz: float = _DEPLOY_SPIN_HZ
    modes: tuple[Mode, ...] = (
        # The deployment file's B0, B1 and B2 (f/f_spin 0.89, 1.50, 1.99), with an rms of ambient excitation.
        Mode("B0", 0.0371, 0.0015, 0.05, +1, 0.0),
        Mode("B1", 1.50 * _DEPLOY_SPIN_HZ, 0.0020, 0.02, -1, 0.0),
        Mode("B2", 1.99 * _DEPLOY_SPIN_HZ, 0.0015, 0.015, +1, 0.0),
    )
    changes: tuple[ModeChange, ...] = ()
    pulses_t_s: tuple[float, ...] = ()  # thruster pulse starts
    pulse_length_s: float = 3.0
    gaps: tuple[tuple[float, float], ...] = ()  # [start, end) with no rows
    # Without the event files' linear drift: over months a linear bias drift would grow without bound (on wz,
    # a false spin change that moves every f/f_spin), where a real gyro's bias stays bounded between calibrations.
    bias_deg_s: tuple[Bias, Bias, Bias] = field(default_factory=lambda: _biases(0.0012, -0.0008, 0.0015, drifting=False))
    spacecraft: str = "IKAROS"
    row_group_s: float = DAY_S  # one row group of the Parquet file per this span


def month_record(**changes) -> LongRecordSpec:
    """A 30-day record with a thruster pulse train on day 10 and a two-hour gap on day 20."""
    pulses = tuple(10 * DAY_S + k / _DEPLOY_SPIN_HZ for k in range(6))
    return LongRecordSpec(pulses_t_s=pulses, gaps=((20 * DAY_S, 20 * DAY_S + 7200.0),), **changes)


def year_record(**changes) -> LongRecordSpec:
    """A 365-day record (3.15e7 rows at 1 Hz) with a pulse train every 30 days and a gap every 90 days."""
    pulses = tuple(d * DAY_S + k / _DEPLOY_SPIN_HZ for d in range(15, 365, 30) for k in range(6))
    gaps = tuple((d * DAY_S, d * DAY_S + 3600.0) for d in range(45, 365, 90))
    return LongRecordSpec(name="surrogate_year", duration_s=365 * DAY_S, pulses_t_s=pulses, gaps=gaps, **changes)


def _kept(t: np.ndarray, gaps: tuple[tuple[float, float], ...]) -> np.ndarray:
    keep = np.ones(t.size, dtype=bool)
    for start, end in gaps:
        keep &= ~((t >= start) & (t < end))
    return keep


def forced_whirls(t: np.ndarray, spec: LongRecordSpec, state: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(wx + i wy [deg/s] at consecutive samples t [s], the whirls' state after them) of the forced modes.

    ``state`` holds each mode's whirl at the sample before t[0]. Per sample
    ``z[n] = a[n] z[n-1] + e[n]`` with ``a = exp((-zeta w_n + i s w_d) dt)`` from the mode's
    history and e complex white noise of the variance that holds the rms at ``amplitude_deg_s``.
    """
    total = np.zeros(t.shape, dtype=np.complex128)
    state = state.copy()
    for k, m in enumerate(spec.modes):
        f_hz, zeta = mode_history(m, spec.changes, t)
        w_d = 2.0 * math.pi * f_hz
        a = np.exp((-zeta * w_d / np.sqrt(1.0 - zeta**2) + 1j * m.whirl * w_d) * SAMPLE_PERIOD_S)
        a0 = abs(np.exp(-m.zeta * 2.0 * math.pi * m.f_hz / math.sqrt(1.0 - m.zeta**2) * SAMPLE_PERIOD_S))
        sigma = m.amplitude_deg_s * math.sqrt((1.0 - a0**2) / 2.0)  # per real component
        e = rng.normal(0.0, sigma, t.size) + 1j * rng.normal(0.0, sigma, t.size)
        z = np.empty(t.size, dtype=np.complex128)
        prev = state[k]
        for lo in range(0, t.size, AR_BLOCK):
            hi = min(lo + AR_BLOCK, t.size)
            gain = np.cumprod(a[lo:hi])  # z[n] = gain[n] (prev + sum_{j<=n} e[j] / gain[j])
            z[lo:hi] = gain * (prev + np.cumsum(e[lo:hi] / gain))
            prev = z[hi - 1]
        state[k] = prev
        total += z
    return total, state


def long_record_chunks(spec: LongRecordSpec, seed: int = SEED):
    """The record as canonical telemetry frames, one per row group: t [s], wx, wy, wz [rad/s], thruster_flag [1]."""
    rng = np.random.default_rng([seed, 2])
    state = np.array([m.amplitude_deg_s * (rng.normal() + 1j * rng.normal()) / math.sqrt(2.0)
                      for m in spec.modes], dtype=np.complex128)
    deg = math.pi / 180.0
    for start in np.arange(0.0, spec.duration_s, spec.row_group_s):
        t = np.arange(start, min(start + spec.row_group_s, spec.duration_s), SAMPLE_PERIOD_S)
        z, state = forced_whirls(t, spec, state, rng)
        true = np.column_stack([z.real, z.imag, np.full(t.size, 360.0 * spec.spin_hz)])
        w = gyro_output_deg_s(true, t, spec.bias_deg_s, rng) * deg
        flag = np.zeros(t.size)
        for t0 in spec.pulses_t_s:
            flag[(t >= t0) & (t < t0 + spec.pulse_length_s)] = THRUSTERS_3_AND_4
        keep = _kept(t, spec.gaps)
        yield pd.DataFrame({"t": t[keep], "wx": w[keep, 0], "wy": w[keep, 1], "wz": w[keep, 2],
                            "thruster_flag": flag[keep]})


def long_record_metadata(spec: LongRecordSpec, seed: int = SEED) -> dict:
    """The canonical metadata of the whole record, known before any row is made (rows, gaps, period)."""
    n_total = int(math.ceil(spec.duration_s / SAMPLE_PERIOD_S))
    # Each gap on the sample grid: its first missing sample k0 and first sample after it k1.
    spans = [(math.ceil(start / SAMPLE_PERIOD_S), min(math.ceil(end / SAMPLE_PERIOD_S), n_total))
             for start, end in spec.gaps]
    n_gap = sum(k1 - k0 for k0, k1 in spans)
    head = pd.DataFrame({c: np.zeros(2) for c in ("t", "wx", "wy", "wz", "thruster_flag")})
    head["t"] = [0.0, SAMPLE_PERIOD_S]
    meta = make_metadata(head, source="surrogate", spacecraft=spec.spacecraft, epoch_utc=spec.start_utc,
                         units={"thruster_flag": "1"}, raw_file=None,
                         notes=f"SURROGATE long record {spec.name} made by sim.surrogate, seed {seed}; "
                               f"not {spec.spacecraft} flight data")
    n = n_total - n_gap
    gaps = [[(k0 - 1) * SAMPLE_PERIOD_S, k1 * SAMPLE_PERIOD_S] for k0, k1 in spans]  # last sample before, first after
    return {**meta, "rows_kept": n, "rows_read": n, "gaps": gaps}


def write_long_record(path: Path, spec: LongRecordSpec, seed: int = SEED) -> Path:
    """Write ``spec`` as a canonical telemetry Parquet file, one row group at a time."""
    return write_telemetry_chunks(long_record_chunks(spec, seed), long_record_metadata(spec, seed), path)


# ---- text renderings (pure) -------------------------------------------------------------------


def utc_strings(start_utc: str, t: np.ndarray) -> np.ndarray:
    """ISO 8601 UTC time tags (millisecond precision, 'Z') for t [s] after start_utc."""
    start = np.datetime64(start_utc.rstrip("Z"), "ms")
    stamps = start + np.round(t * 1000.0).astype("timedelta64[ms]")
    return np.char.add(np.datetime_as_string(stamps, unit="ms"), "Z")


def utc_at(start_utc: str, t: float) -> str:
    return str(utc_strings(start_utc, np.array([t]))[0])


def render_csv(spec: EventSpec, rows: dict[str, np.ndarray]) -> str:
    header = [
        f"# SURROGATE telemetry ({spec.stem}): {spec.spacecraft}-like gyro rates made by sim.surrogate, seed {SEED}.",
        f"# NOT flight data: no {spec.spacecraft} flight telemetry is public. Truth: " + f"{spec.stem}.truth.json.",
        "# columns: utc (ISO 8601 UTC), gyro_x/y/z (deg/s, body frame), thr (thruster flag bit mask, 1)",
        "utc,gyro_x,gyro_y,gyro_z,thr",
    ]
    stamps = utc_strings(spec.start_utc, rows["t"])
    w = rows["rates_deg_s"]
    body = [
        f"{s},{x:.3f},{y:.3f},{z:.3f},{f}"
        for s, x, y, z, f in zip(stamps, w[:, 0], w[:, 1], w[:, 2], rows["thr"], strict=True)
    ]
    return "\n".join(header + body) + "\n"


def render_mapping(spec: EventSpec) -> str:
    return f"""# Mapping for {spec.stem}.csv: SURROGATE telemetry (sim.surrogate), not flight data.
[file]
format = "delimited"
delimiter = ","
header = true
comment = "#"

[columns]
t = "utc"
wx = "gyro_x"
wy = "gyro_y"
wz = "gyro_z"

[time]
format = "iso8601"
epoch_utc = "{spec.start_utc}"   # t = 0 at the file's first sample

[units]
wx = "deg/s"
wy = "deg/s"
wz = "deg/s"

[dataset]
source = "surrogate"
spacecraft = "{spec.spacecraft}"
max_rate_rad_s = 1.0   # the saturation code (3276.7 deg/s) is quarantined

[extra.thruster_flag]
column = "thr"
unit = "1"
"""


def truth(spec: EventSpec, rows: dict[str, np.ndarray], seed: int = SEED) -> dict:
    """What was programmed into the file, for tests and validation tables."""
    spin_at_event = float(spin_rate_hz(np.array([spec.event_t_s + 10 * spec.spin_time_constant_s]), spec)[0])
    return {
        "source": "surrogate",
        "note": f"SURROGATE telemetry made by sim.surrogate; not {spec.spacecraft} flight data",
        "generator": "sim.surrogate",
        "seed": seed,
        "file": f"{spec.stem}.csv",
        "mapping": f"{spec.stem}.mapping.toml",
        "epoch_utc": spec.start_utc,
        "sample_period_s": SAMPLE_PERIOD_S,
        "duration_s": spec.duration_s,
        "event": {
            "name": spec.name,
            "kind": spec.kind,
            "t_s": spec.event_t_s,
            "utc": utc_at(spec.start_utc, spec.event_t_s),
            "excitation_end_t_s": spec.excitation_end_s,
            "window_start_s": spec.event_t_s + spec.window_offset_s,
            "window_duration_s": spec.window_duration_s,
        },
        "spin": {
            "before_hz": spec.spin_before_hz,
            "after_hz": spec.spin_after_hz,
            "time_constant_s": spec.spin_time_constant_s,
            "drift_hz_per_s": spec.spin_drift_hz_per_s,
            "settled_hz": spin_at_event,
        },
        "modes": [
            {**asdict(m), "f_norm": m.f_hz / spec.spin_after_hz, "reference_t_s": spec.excitation_end_s}
            for m in spec.modes
        ],
        # Only a file with programmed changes lists them, so that the bundled truth files keep their bytes.
        **({"changes": [asdict(c) for c in spec.changes]} if spec.changes else {}),
        "thruster_pulses_t_s": list(spec.pulses_t_s),
        "thruster_pulse_length_s": spec.pulse_length_s,
        "sensor": {
            "quantum_deg_s": QUANTUM_DEG_S,
            "noise_deg_s": NOISE_DEG_S,
            "bias_deg_s": [asdict(b) for b in spec.bias_deg_s],
        },
        "gaps_t_s": [list(spec.long_gap)] + [list(g) for g in spec.short_gaps],
        "duplicated_rows_t_s": rows["duplicated_t"].tolist(),
        "corrupted_rows_t_s": rows["corrupted_t"].tolist(),
        "corrupted_value_deg_s": SATURATION_CODE_DEG_S,
    }


EVENTS_HEADER = """Event catalogue for the bundled SURROGATE telemetry (sim.surrogate); not flight data.
time: utc (ISO 8601) or t (s since the telemetry epoch); window: start offset from the
event [s] and duration [s]; axis: the transverse rate whose spectrum the paper shows;
telemetry: raw file, relative to this catalogue."""


def events_document(specs: tuple[EventSpec, ...] = EVENTS) -> dict:
    """The event catalogue of ``specs`` as a TOML document (``[[event]]`` tables)."""
    return {"event": [{"name": s.name, "kind": s.kind, "utc": utc_at(s.start_utc, s.event_t_s),
                       "window_start_s": s.window_offset_s, "window_duration_s": s.window_duration_s,
                       "axis": "wx", "telemetry": f"{s.stem}.csv"} for s in specs]}


def render_events(specs: tuple[EventSpec, ...] = EVENTS) -> str:
    """The text of ``events.toml``."""
    return products.toml_text(events_document(specs), header_comment=EVENTS_HEADER)


# ---- thin writer ------------------------------------------------------------------------------


def write_all(out_dir: Path, specs: tuple[EventSpec, ...] = EVENTS, seed: int = SEED) -> list[Path]:
    """Write each spec's CSV, mapping and truth, and the event catalogue, into out_dir."""
    written = []
    for k, spec in enumerate(specs):
        rng = np.random.default_rng([seed, k])
        rows = downlink_rows(spec, rng)
        # The raw CSV and the mapping stand in for a downlink's file and a hand-written mapping (with
        # comments beside the values): inputs, not products, so they are written as the text they are.
        for suffix, text in ((".csv", render_csv(spec, rows)), (".mapping.toml", render_mapping(spec))):
            path = out_dir / f"{spec.stem}{suffix}"
            write_text(path, text)
            written.append(path)
        written.append(products.write_json(out_dir / f"{spec.stem}.truth.json", truth(spec, rows, seed),
                                           kind="surrogate truth"))
    written.append(products.write_toml(out_dir / "events.toml", events_document(specs), header_comment=EVENTS_HEADER))
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Write the SURROGATE IKAROS-like telemetry files.")
    parser.add_argument("--out", type=Path, default=Path("data/ikaros"), help="output folder")
    parser.add_argument("--long", choices=("month", "year"), default=None,
                        help="write only a long canonical record (surrogate_month/year.parquet) into --out")
    args = parser.parse_args(argv)
    if args.long is not None:
        spec = month_record() if args.long == "month" else year_record()
        path = write_long_record(args.out / f"{spec.name}.parquet", spec)
        print(f"wrote {path} ({path.stat().st_size} bytes)")
        return
    for path in write_all(args.out):
        print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
