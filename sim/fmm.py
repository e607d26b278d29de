"""First Mode Model (FMM): the three out-of-plane modes B0, B1, B2 (paper section 2.2).

Restored equations (docs/model.md section 1), linearised about steady spin Omega about Z,
state ``x = (wx, wy, phi, psi, phi', psi')`` (eq. 9):

    Iflap phi'' + I2 (Omega^2 phi + wx' + Omega wy) = 0                (1)
    Iflap psi'' + I2 (Omega^2 psi + wy' - Omega wx) = 0                (2)
    I wx' + (J - I) Omega wy + (I2/2) (phi'' + Omega^2 phi) = 0        (3)
    I wy' - (J - I) Omega wx + (I2/2) (psi'' + Omega^2 psi) = 0        (4)

with ``I = Ix + I1/2``, ``J = Iz + I1``. The paper's FMM takes the flap inertia
``Iflap = I2^2 / I1`` (then (1), (2) are the paper's equations times I2/I1); the exact
hinged-line form takes ``Iflap = I3 = sum dm (r - ra)^2``. With ``f = Iflap / I2``
(the paper: ``f = q = I2/I1``), ``a = I1/Ix`` and ``Nsc = Iz/Ix``, solutions
``exp(i nu Omega t)`` of the complex form satisfy the cubic

    (1 - f nu^2) ((1 + a/2) nu - (Nsc - 1 + a/2)) + (a q / 2) (nu - 1)^2 (nu + 1) = 0,

which for ``f = q`` is the cubic of docs/model.md section 1 divided by ``I2 Ix``. Its three roots, as
magnitudes in increasing order, are B0 < B1 < B2 (eq. 15) in units of the spin rate.
Complex roots, or spin about the minor axis (J <= I), mean the configuration is
unstable: no B0, B1, B2 are reported, only the reason (see :func:`modes`).

All functions are pure (floats and arrays in, dataclasses out).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.sim.config import Spacecraft
from spinsail.sim.mass import mass_properties

# The FMM's modes in increasing frequency (eq. 15): B0 the nutation, B1 and B2 the sail's flap modes.
# The one place that names them; everything downstream iterates over a model's modes.
MODE_NAMES = ("B0", "B1", "B2")
NUTATION = MODE_NAMES[0]  # the mode that is the rigid craft's nutation in the I2 -> 0 limit

# Paper, Table 2: "Three modes of oscillation analyzed by FMM", as printed (strings
# keep the printed digits, which set the precision the reproduction must meet).
TABLE2_PRINTED: tuple[tuple[str, tuple[str, str, str]], ...] = (
    ("0.01", ("0.929", "28.9", "29.4")),
    ("0.5", ("0.919", "2.76", "3.29")),
    ("0.78", ("0.884", "1.50", "1.99")),
    ("0.99", ("0.442", "1.01", "1.06")),
)

# Any real rigid body has Iz <= Ix + Iy = 2 Ix (perpendicular-axis bound).
NSC_MAX = 2.0
# The cubic's discriminant below -DISCRIMINANT_RTOL * (scale) counts as complex roots.
DISCRIMINANT_RTOL = 1e-12


class NoFmmFit(Exception):
    """Measured peaks that no FMM configuration can produce (within the stated sigma)."""


@dataclass(frozen=True)
class FmmParams:
    """The three numbers that fix the FMM's normalised modes (eq. 13), plus the variant.

    ``flap_over_i2`` is Iflap / I2: None for the paper's FMM (Iflap = I2^2/I1, so the
    ratio is I2/I1); ``I3 / I2`` for the exact hinged-line variant.
    """

    i2_over_i1: float
    nsc: float
    i1_over_ix: float
    flap_over_i2: float | None = None

    def __post_init__(self) -> None:
        validate_params(self.i2_over_i1, self.nsc, self.i1_over_ix, self.flap_over_i2)

    @property
    def variant(self) -> str:
        return "paper" if self.flap_over_i2 is None else "exact-hinged-line"

    @property
    def flap_ratio(self) -> float:
        """Iflap / I2 actually used."""
        return self.i2_over_i1 if self.flap_over_i2 is None else self.flap_over_i2

    @classmethod
    def from_inertia(cls, ix: float, iz: float, i1: float, i2: float, *,
                     ra_m: float | None = None, i3: float | None = None) -> FmmParams:
        """Ratios from inertias [kg m^2]; ``i3`` given selects the exact hinged-line form."""
        for name, value in (("Ix", ix), ("Iz", iz), ("I1", i1), ("I2", i2)):
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"FMM {name}: must be a positive moment of inertia [kg m^2]; got {value!r}")
        if ra_m is not None and not (math.isfinite(ra_m) and ra_m >= 0):
            raise InputError(f"FMM ra: must be a radius >= 0 [m]; got {ra_m!r}")
        if i2 > i1 or (ra_m is not None and ra_m > 0 and i2 >= i1):
            raise InputError(
                f"FMM I2: I2 = sum m r (r - ra) must be below I1 = sum m r^2 for a sail attached at "
                f"ra > 0; got I2 = {i2!r} > = I1 = {i1!r}")
        flap = None
        if i3 is not None:
            if not (math.isfinite(i3) and i3 > 0):
                raise InputError(f"FMM I3: must be a positive flap inertia [kg m^2]; got {i3!r}")
            flap = i3 / i2
        return cls(i2 / i1, iz / ix, i1 / ix, flap)


def validate_params(q: float, nsc: float, a: float, flap: float | None = None) -> None:
    """InputError naming the parameter if (I2/I1, Nsc, I1/Ix[, Iflap/I2]) is not physical."""
    if not (math.isfinite(q) and 0.0 < q <= 1.0):
        raise InputError(f"FMM I2/I1: must be in (0, 1] (r - ra <= r; 0 is the rigid limit, "
                         f"which has no sail modes); got {q!r}")
    if not (math.isfinite(nsc) and 0.0 < nsc <= NSC_MAX):
        raise InputError(f"FMM Nsc = Iz/Ix: must be in (0, {NSC_MAX}] (Iz <= Ix + Iy for a real body); "
                         f"got {nsc!r}")
    if not (math.isfinite(a) and a > 0.0):
        raise InputError(f"FMM I1/Ix: must be > 0 (positive inertias); got {a!r}")
    if flap is not None and not (math.isfinite(flap) and q * (1.0 - 1e-12) <= flap <= 1.0):
        raise InputError(f"FMM I3/I2: the exact flap inertia satisfies I2^2/I1 <= I3 <= I2 (Cauchy-Schwarz, "
                         f"and r - ra <= r), so I3/I2 must be in [{q!r}, 1]; got {flap!r}")


def cubic_coefficients(p: FmmParams) -> np.ndarray:
    """Coefficients (highest power first) of the characteristic cubic in nu = s / (i Omega)."""
    q, a, f = p.i2_over_i1, p.i1_over_ix, p.flap_ratio
    c1 = 1.0 + a / 2.0  # I / Ix
    c0 = p.nsc - 1.0 + a / 2.0  # (J - I) / Ix
    g = a * q / 2.0  # I2 / (2 Ix)
    # (1 - f nu^2)(c1 nu - c0) + g (nu^3 - nu^2 - nu + 1)
    return np.array([g - f * c1, f * c0 - g, c1 - g, g - c0])


def _discriminant(c: np.ndarray) -> float:
    a, b, cc, d = c
    return 18 * a * b * cc * d - 4 * b**3 * d + b * b * cc * cc - 4 * a * cc**3 - 27 * a * a * d * d


def cubic_roots(p: FmmParams) -> np.ndarray:
    """The cubic's three roots (complex dtype), sorted by magnitude."""
    r = np.roots(cubic_coefficients(p))
    return r[np.argsort(np.abs(r))]


@dataclass(frozen=True)
class Mode:
    """One named line a model or a campaign expects: its frequency as a multiple of the spin rate."""

    name: str
    f_norm: float  # f / f_spin [1]


@dataclass(frozen=True)
class Modes:
    """The FMM's named modes (multiples of the spin rate), or ``stable=False``, a reason and none.

    ``modes`` lists :data:`MODE_NAMES` in order with their values; everything downstream
    iterates over it (or over :meth:`as_dict`) rather than naming the modes.
    """

    params: FmmParams
    stable: bool
    modes: tuple[Mode, ...]
    # Signed real roots nu (positive: forward whirl in the body frame), in the order of ``modes``.
    signed_roots: tuple[float, float, float] | None
    reason: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        """The model's mode names, whether or not this configuration is stable."""
        return MODE_NAMES

    def __getitem__(self, name: str) -> float:
        """The f / f_spin of the mode called ``name``; KeyError for another name or an unstable craft."""
        for m in self.modes:
            if m.name == name:
                return m.f_norm
        raise KeyError(name)

    def get(self, name: str) -> float | None:
        """The f / f_spin of the mode called ``name``, or None (an unstable craft has no modes)."""
        return self[name] if self.stable else None

    def as_tuple(self) -> tuple[float, ...]:
        if not self.stable:
            raise ValueError("unstable FMM configuration has no modes")
        return tuple(m.f_norm for m in self.modes)

    def as_dict(self) -> dict[str, float]:
        """Mode name -> f / f_spin, in the model's order; ValueError for an unstable configuration."""
        return dict(zip(MODE_NAMES, self.as_tuple(), strict=True))


def real_roots(coefficients: np.ndarray) -> np.ndarray | None:
    """The three real roots of a real cubic, sorted by magnitude; None if two are complex."""
    c = np.asarray(coefficients, dtype=float)
    scale = float(np.max(np.abs(c))) ** 4
    if _discriminant(c) < -DISCRIMINANT_RTOL * scale:
        return None
    r = np.real(np.roots(c))
    return r[np.argsort(np.abs(r))]


def modes(p: FmmParams) -> Modes:
    """B0 < B1 < B2 [f / f_spin] of the FMM, eq. (15), or "unstable" with the reason.

    Unstable: the cubic has complex roots, or the craft spins about its minor axis
    (J <= I). For the latter the undamped FMM still has real roots (a dense search of
    the physical parameter space finds no complex ones), but any energy dissipation,
    which every real sail has, makes minor-axis spin unstable (the rigid-body energy-
    sink result), so no modes are reported for it.
    """
    r = real_roots(cubic_coefficients(p))
    if r is None:
        return Modes(p, False, (), None,
                     "the characteristic cubic has complex roots (growing oscillation)")
    if not rigid_nutation_rate(p.nsc, p.i1_over_ix) > 0:
        return Modes(p, False, (), tuple(float(v) for v in r),
                     "spin about the minor axis (J <= I): unstable once any energy is dissipated")
    b = np.abs(r)
    return Modes(p, True, tuple(Mode(n, float(v)) for n, v in zip(MODE_NAMES, b, strict=True)),
                 tuple(float(v) for v in r))


def mode_frequencies_hz(m: Modes, spin_rate_hz: float) -> tuple[float, float, float] | None:
    """(B0, B1, B2) * f_spin [Hz]; None for an unstable configuration."""
    if not (math.isfinite(spin_rate_hz) and spin_rate_hz > 0):
        raise InputError(f"spin rate: must be > 0 Hz; got {spin_rate_hz!r}")
    if not m.stable:
        return None
    return tuple(b * spin_rate_hz for b in m.as_tuple())


def rigid_nutation_rate(nsc: float, i1_over_ix: float) -> float:
    """(J - I) / I [f / f_spin]: body-frame nutation of the rigid craft (the I2 -> 0 limit)."""
    return (nsc - 1.0 + i1_over_ix / 2.0) / (1.0 + i1_over_ix / 2.0)


def state_matrix(p: FmmParams, spin_rate_rad_s: float = 1.0) -> np.ndarray:
    """The 6x6 matrix A of eqs. (8)-(10), x' = A x, x = (wx, wy, phi, psi, phi', psi').

    Inertias enter only through the ratios, so A is per unit Ix; with the default
    spin rate 1 rad/s time is in units of 1/Omega and A's eigenvalues are +-i nu.
    Derived from (1)-(4) by solving each pair (1),(3) and (2),(4) for (w', eta''):
    with D = q a/2 - f (1 + a/2) (the paper: D = -q),

        wx'   = [ (q a/2) r1 - f r3 ] / D,   phi'' = [ r3 - (1 + a/2) r1 ] / D,
        r1 = -(W^2 phi + W wy),   r3 = -(Nsc - 1 + a/2) W wy - (q a/2) W^2 phi,

    and the same for (wy, psi) with wy -> -wx (W = Omega). For the paper's form this is
    wx' = W (1 - Nsc) wy + W^2 a (1 - q)/2 phi,
    phi'' = -(W (2 - Nsc) wy + W^2 (1 + a (1 - q)/2) phi) / q.
    """
    q, a, f, n = p.i2_over_i1, p.i1_over_ix, p.flap_ratio, p.nsc
    w = float(spin_rate_rad_s)
    c1, c0, g = 1.0 + a / 2.0, n - 1.0 + a / 2.0, a * q / 2.0
    d = g - f * c1
    # Coefficients of r1 = -(W^2 eta + W u) and r3 = -c0 W u - g W^2 eta, with u the
    # body rate that couples (wy for phi, -wx for psi).
    # wx' = (g r1 - f r3)/d ; eta'' = (r3 - c1 r1)/d, each = k_u * u + k_eta * eta
    wdot_u = (-g * w + f * c0 * w) / d
    wdot_eta = (-g * w * w + f * g * w * w) / d
    eddot_u = (-c0 * w + c1 * w) / d
    eddot_eta = (-g * w * w + c1 * w * w) / d
    A = np.zeros((6, 6))
    # wx' and phi'' couple to (wy, phi); wy' and psi'' to (-wx, psi).
    A[0, 1], A[0, 2] = wdot_u, wdot_eta
    A[1, 0], A[1, 3] = -wdot_u, wdot_eta
    A[2, 4] = A[3, 5] = 1.0
    A[4, 1], A[4, 2] = eddot_u, eddot_eta
    A[5, 0], A[5, 3] = -eddot_u, eddot_eta
    return A


def state_matrix_from_equations(p: FmmParams, spin_rate_rad_s: float = 1.0) -> np.ndarray:
    """A assembled directly from eqs. (1)-(4) as M x' = K x (per unit Ix), for cross-checks."""
    q, a, f, n = p.i2_over_i1, p.i1_over_ix, p.flap_ratio, p.nsc
    w = float(spin_rate_rad_s)
    i2, iflap = a * q, a * q * f  # I2/Ix and Iflap/Ix
    i_, ji = 1.0 + a / 2.0, n - 1.0 + a / 2.0  # I/Ix, (J - I)/Ix
    M = np.eye(6)
    K = np.zeros((6, 6))
    # rows: 0 -> eq (1), 1 -> eq (2), 2 -> eq (3), 3 -> eq (4), 4, 5 -> kinematics
    # (1): I2 wx' + Iflap phi'' = -I2 W^2 phi - I2 W wy
    M[0] = [i2, 0, 0, 0, iflap, 0]
    K[0] = [0, -i2 * w, -i2 * w * w, 0, 0, 0]
    # (2): I2 wy' + Iflap psi'' = -I2 W^2 psi + I2 W wx
    M[1] = [0, i2, 0, 0, 0, iflap]
    K[1] = [i2 * w, 0, 0, -i2 * w * w, 0, 0]
    # (3): I wx' + (I2/2) phi'' = -(J - I) W wy - (I2/2) W^2 phi
    M[2] = [i_, 0, 0, 0, i2 / 2, 0]
    K[2] = [0, -ji * w, -i2 / 2 * w * w, 0, 0, 0]
    # (4): I wy' + (I2/2) psi'' = (J - I) W wx - (I2/2) W^2 psi
    M[3] = [0, i_, 0, 0, 0, i2 / 2]
    K[3] = [ji * w, 0, 0, -i2 / 2 * w * w, 0, 0]
    # phi' = phi', psi' = psi'
    M[4] = [0, 0, 1, 0, 0, 0]
    K[4] = [0, 0, 0, 0, 1, 0]
    M[5] = [0, 0, 0, 1, 0, 0]
    K[5] = [0, 0, 0, 0, 0, 1]
    # Unknowns ordered (wx', wy', phi', psi', phi'', psi'') = x'.
    return np.linalg.solve(M, K)


# ---- Table 2 -------------------------------------------------------------------


def _printed_half_unit(s: str) -> float:
    """Half a unit in the last printed digit of a decimal string."""
    decimals = len(s.split(".")[1]) if "." in s else 0
    return 0.5 * 10.0 ** (-decimals)


@dataclass(frozen=True)
class Table2Fit:
    """The (Nsc, I1/Ix) pair that reproduces Table 2, and how well."""

    nsc: float
    i1_over_ix: float
    i2_over_i1: tuple[float, ...]
    printed: tuple[tuple[float, float, float], ...]
    printed_text: tuple[tuple[str, str, str], ...]
    reproduced: tuple[tuple[float, float, float], ...]
    rel_err: tuple[tuple[float, float, float], ...]
    within_printed_digits: tuple[tuple[bool, bool, bool], ...]

    @property
    def worst_rel_err(self) -> float:
        return max(abs(e) for row in self.rel_err for e in row)

    @property
    def all_within_printed_digits(self) -> bool:
        return all(all(row) for row in self.within_printed_digits)


def _table_modes(qs, nsc, a) -> np.ndarray | None:
    out = []
    for q in qs:
        m = modes(FmmParams(q, nsc, a))
        if not m.stable:
            return None
        out.append(m.as_tuple())
    return np.array(out)


def fit_table2(printed=TABLE2_PRINTED) -> Table2Fit:
    """Least squares over (Nsc, I1/Ix) of the relative errors of all twelve entries."""
    qs = tuple(float(q) for q, _ in printed)
    target = np.array([[float(v) for v in row] for _, row in printed])

    def residuals(x):
        b = _table_modes(qs, x[0], x[1])
        if b is None:  # unstable somewhere: a large, constant penalty steers away
            return np.full(target.size, 1e3)
        return ((b - target) / target).ravel()

    # Multi-start from the best points of a coarse grid: the residual surface has
    # flat valleys and unstable regions, so one start is not enough.
    grid = np.array([(n0, a0) for n0 in np.linspace(0.2, 1.9, 10) for a0 in np.geomspace(0.05, 200.0, 12)])
    best = _best_of(residuals, grid, np.array([1e-6, 1e-6]), np.array([NSC_MAX, 1e5]))
    nsc, a = (float(v) for v in best.x)
    b = _table_modes(qs, nsc, a)
    if b is None:
        raise InputError("no stable FMM reproduces these rows (at the best fit, Nsc = "
                         f"{nsc:.4g}, I1/Ix = {a:.4g}, a row's I2/I1 is unstable); check the published values")
    rel = (b - target) / target
    half = np.array([[_printed_half_unit(s) for s in row] for _, row in printed])
    within = np.abs(b - target) <= half * (1.0 + 1e-12)
    return Table2Fit(
        nsc=nsc, i1_over_ix=a, i2_over_i1=qs,
        printed=tuple(tuple(map(float, r)) for r in target),
        printed_text=tuple(row for _, row in printed),
        reproduced=tuple(tuple(map(float, r)) for r in b),
        rel_err=tuple(tuple(map(float, r)) for r in rel),
        within_printed_digits=tuple(tuple(map(bool, r)) for r in within),
    )


# ---- inversion: measured peaks -> sail parameters --------------------------------


@dataclass(frozen=True)
class Inversion:
    """What measured normalised peaks say about the FMM parameters."""

    params: FmmParams
    sigma: Mapping[str, float]  # 1-sigma of each fitted parameter (linearised)
    fitted: tuple[str, ...]  # names of the fitted parameters
    predicted: Mapping[str, float]  # model B0, B1, B2 at the estimate
    normalised_residuals: Mapping[str, float]  # (measured - model) / sigma per used peak
    chi2: float
    dof: int
    at_bound: tuple[str, ...] = field(default=())


_PARAM_BOUNDS = {"i2_over_i1": (1e-6, 1.0), "nsc": (1e-6, NSC_MAX), "i1_over_ix": (1e-6, 1e5)}


def invert(peaks: Mapping[str, tuple[float, float]], *, nsc: float | None = None,
           i1_over_ix: float | None = None, max_sigma: float = 3.0) -> Inversion:
    """Estimate I2/I1 (and the body ratios left as None) from measured normalised peaks.

    ``peaks`` maps any of "B0", "B1", "B2" to (value [f/f_spin], 1-sigma [f/f_spin]).
    ``nsc`` and ``i1_over_ix``: fixed if given, fitted if None. Weighted least squares;
    uncertainties from the linearised covariance (J^T J)^-1 of the weighted residuals.
    Only configurations whose nutation root B0 is positive (forward whirl in the body
    frame, as for a rigid craft spinning about its major axis) are considered: peaks give
    |nu| only, and such a craft can have a twin with the same magnitudes and B0 < 0.
    Raises InputError for malformed input or fewer peaks than free parameters, and
    :class:`NoFmmFit` when the best FMM misses a peak by more than ``max_sigma`` sigma.
    """
    if not peaks:
        raise InputError("invert: give at least one measured peak (B0, B1 or B2)")
    if not (math.isfinite(max_sigma) and max_sigma > 0):
        raise InputError(f"invert: max_sigma: must be > 0; got {max_sigma!r}")
    names, values, sigmas = [], [], []
    for name, vs in peaks.items():
        if name not in MODE_NAMES:
            raise InputError(f"invert: peak {name!r}: must be one of {', '.join(MODE_NAMES)}")
        value, sigma = (float(v) for v in vs)
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"invert: {name}: a normalised frequency must be > 0; got {value!r}")
        if not (math.isfinite(sigma) and sigma > 0):
            raise InputError(f"invert: {name} sigma: must be > 0; got {sigma!r}")
        names.append(name)
        values.append(value)
        sigmas.append(sigma)
    idx = np.array([MODE_NAMES.index(n) for n in names])
    y, s = np.array(values), np.array(sigmas)

    fixed = {"nsc": nsc, "i1_over_ix": i1_over_ix}
    free = ["i2_over_i1"] + [k for k, v in fixed.items() if v is None]
    if len(free) > len(names):
        raise InputError(f"invert: {len(names)} peak(s) cannot determine {len(free)} parameters "
                         f"({', '.join(free)}); fix the body ratios (--nsc, --i1-ix) or give more peaks")
    if nsc is not None or i1_over_ix is not None:
        validate_params(0.5, nsc if nsc is not None else 1.0, i1_over_ix if i1_over_ix is not None else 1.0)
    lo = np.array([_PARAM_BOUNDS[k][0] for k in free])
    hi = np.array([_PARAM_BOUNDS[k][1] for k in free])
    penalty = 1e6

    def unpack(x):
        d = dict(fixed)
        d.update(zip(free, (float(v) for v in x)))
        return FmmParams(d["i2_over_i1"], d["nsc"], d["i1_over_ix"])

    def residuals(x):
        m = modes(unpack(x))
        # A spectrum shows |nu| only, and configurations come in twins with the same
        # three magnitudes and opposite sign of the nutation root; keep the branch on
        # which nutation whirls forward in the body frame, as it does for a rigid craft
        # spinning about its major axis ((J - I)/I > 0), IKAROS included.
        if not m.stable or not m.signed_roots[0] > 0:
            return np.full(y.size, penalty)
        return (np.array(m.as_tuple())[idx] - y) / s

    best = _best_of(residuals, _start_grid(free), lo, hi)
    res = residuals(best.x)
    if np.any(res >= penalty):
        raise NoFmmFit("these peaks cannot come from any FMM: no stable configuration with forward "
                       "nutation (B0 root > 0) was found near them")
    worst = float(np.max(np.abs(res)))
    if worst > max_sigma:
        bad = names[int(np.argmax(np.abs(res)))]
        raise NoFmmFit(f"these peaks cannot come from any FMM: the best fit still misses {bad} by "
                       f"{worst:.3g} sigma (> {max_sigma:g}); check the mode assignment and sigmas")
    p = unpack(best.x)
    jac = best.jac
    try:
        cov = np.linalg.inv(jac.T @ jac)
        sig = {k: float(math.sqrt(max(cov[i, i], 0.0))) for i, k in enumerate(free)}
    except np.linalg.LinAlgError:
        sig = {k: math.inf for k in free}
    m = modes(p)
    at_bound = tuple(k for i, k in enumerate(free)
                     if np.isclose(best.x[i], lo[i], rtol=1e-9, atol=0)
                     or np.isclose(best.x[i], hi[i], rtol=1e-9, atol=0))
    return Inversion(
        params=p, sigma=sig, fitted=tuple(free),
        predicted=dict(zip(MODE_NAMES, m.as_tuple())),
        normalised_residuals={n: float(-r) for n, r in zip(names, res)},
        chi2=float(np.sum(res**2)), dof=len(names) - len(free), at_bound=at_bound,
    )


def _best_of(residuals, grid: np.ndarray, lo: np.ndarray, hi: np.ndarray, n_starts: int = 4):
    """Least squares started from the ``n_starts`` best points of ``grid``; the best result."""
    costs = np.array([np.sum(residuals(x) ** 2) for x in grid])
    best = None
    for x0 in grid[np.argsort(costs)[:n_starts]]:
        sol = least_squares(residuals, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale="jac",
                            xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if best is None or sol.cost < best.cost:
            best = sol
    return best


def _start_grid(free: list[str]) -> np.ndarray:
    grids = {"i2_over_i1": np.linspace(0.05, 0.99, 12), "nsc": np.linspace(0.3, 1.9, 5),
             "i1_over_ix": np.geomspace(0.1, 100.0, 6)}
    mesh = np.meshgrid(*(grids[k] for k in free), indexing="ij")
    return np.stack([g.ravel() for g in mesh], axis=1)


def params_from_mass(mp, *, exact: bool = False) -> FmmParams:
    """FMM parameters of a :class:`sim.mass.MassProperties`; ``exact``: hinged-line flap inertia I3."""
    return FmmParams.from_inertia(mp.ix, mp.iz, mp.i1, mp.i2, ra_m=mp.ra_m, i3=mp.i3 if exact else None)


def craft_modes(craft, *, exact: bool = False) -> Modes:
    """FMM modes B0, B1, B2 of a spacecraft config, from its mass model.

    The one way the project turns a craft into B0, B1, B2.

    Parameters
    ----------
    craft : spinsail.sim.config.Spacecraft
        A craft config (:func:`load_config`).
    exact : bool
        Use the hinged-line flap inertia I3 instead of the paper's I2^2 / I1.

    Returns
    -------
    Modes
        ``modes``, the named modes B0, B1, B2 [f / f_spin, multiples of the spin rate]
        (``modes["B0"]``), and ``stable``; an unstable craft has ``stable=False``, a
        ``reason`` and no modes.

    Examples
    --------
    >>> import spinsail
    >>> modes = spinsail.craft_modes(spinsail.load_config("sim/configs/ikaros.toml"))
    >>> modes.stable, [(m.name, round(m.f_norm, 4)) for m in modes.modes]
    (True, [('B0', 0.8843), ('B1', 1.4971), ('B2', 1.9917)])
    """
    arguments.instance("craft", craft, Spacecraft, "a spacecraft config: spinsail.load_config(PATH)")
    arguments.instance("exact", exact, bool, "True or False")
    return modes(params_from_mass(mass_properties(craft), exact=exact))


def mode_dict(m: Modes, where: str) -> dict[str, float]:
    """The stable modes of a craft as a mode name -> f / f_spin mapping; an unstable craft is bad input.

    Parameters
    ----------
    m : Modes
        The modes of a craft (:func:`craft_modes`).
    where : str
        What the modes are of (the config, the craft's name), named in the error.

    Returns
    -------
    dict of str to float
        ``{"B0": ..., "B1": ..., "B2": ...}`` [f / f_spin], for :func:`assign_modes`.

    Raises
    ------
    spinsail.InputError
        The FMM of the craft is unstable: there are no modes to match against.

    Examples
    --------
    >>> import spinsail
    >>> modes = spinsail.craft_modes(spinsail.load_config("sim/configs/ikaros.toml"))
    >>> {name: round(f, 3) for name, f in spinsail.mode_dict(modes, "IKAROS").items()}
    {'B0': 0.884, 'B1': 1.497, 'B2': 1.992}
    """
    arguments.instance("m", m, Modes, "the modes of a craft, spinsail.craft_modes(config)")
    arguments.text("where", where)
    if not m.stable:
        raise InputError(f"{where}: the FMM of this craft is unstable ({m.reason}); no modes to match against")
    return m.as_dict()
