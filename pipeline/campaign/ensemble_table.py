"""An MPM ensemble's table: each mode's spread across the members, and how many members and perturbations.

Nothing here imports the MPM, so that the stages that read or write the table (the ensemble
table, the verdict) are not made stale by a change to the MPM's code
(:func:`spinsail.pipeline.orchestration.runner.code_digests` follows imports).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core import products
from spinsail.pipeline.compare.match import assign_modes


@dataclass(frozen=True)
class EnsembleSpec:
    """How many members and how large their perturbations are (1 sigma each)."""

    members: int = 1
    rate_rad_s: float = 0.0  # added to wx and wy [rad/s]
    deflection_rad: float = 0.0  # first-mode slope [rad]
    seed: int = 0
    asymmetry_rel: float = 0.0  # relative error of each quarter panel's fold and each thruster's thrust [1]
    real_stiffness: bool = True  # member 0 at stiffness_scale = tether_stiffness_scale = 1

    @property
    def perturbed(self) -> bool:
        """Whether members k >= 1 differ from member 0 at all."""
        return bool(self.rate_rad_s or self.deflection_rad or self.asymmetry_rel)


# ---- the members' modes -------------------------------------------------------------------------

ENSEMBLE_COLUMNS = {
    "event": "", "mode": "", "n": "1 (members with a peak for the mode)", "members": "1",
    "f_norm_mean": "f/f_spin", "f_norm_std": "f/f_spin", "f_hz_mean": "Hz", "f_hz_std": "Hz",
    "amplitude_mean": "rad/s", "amplitude_std": "rad/s", "f_norm_nominal": "f/f_spin",
    "f_norm_spread": "f/f_spin", "f_norm_stiffness_shift": "f/f_spin", "f_hz_stiffness_shift": "Hz",
}


def _mode_peaks(peaks: pd.DataFrame, spin: float, modes: dict[str, float], tolerance: float
                ) -> dict[str, tuple[float, float, float] | None]:
    """Each mode's peak in one member: (f_norm, f [Hz], amplitude), the highest assigned to it."""
    a = assign_modes(peaks["f_norm"].to_numpy(), modes, amplitude=peaks["amplitude"].to_numpy(),
                     strategy="highest", tolerance=tolerance)
    out: dict[str, tuple[float, float, float] | None] = {}
    for m, i in a.chosen.items():
        row = None if i is None else peaks.iloc[i]
        out[m] = None if row is None else (float(row["f_norm"]), float(row["f_norm"]) * spin, float(row["amplitude"]))
    return out


def ensemble_stats(event: str, member_peaks: Sequence[pd.DataFrame], spins_hz: Sequence[float],
                   modes: dict[str, float], tolerance: float,
                   reference: tuple[pd.DataFrame, float] | None = None) -> pd.DataFrame:
    """Per mode: mean, standard deviation (ddof 1) and n of the members' peaks for it.

    Each member's peak for a mode is the highest assigned to it (:func:`assign_modes`,
    strategy "highest", within ``tolerance``). ``f_norm_nominal`` is member 0's.

    ``reference`` (peaks, spin [Hz]) is member 0 at the members' stiffness, given when member 0
    runs at another (the real one). The spread is then that of the members at one stiffness:
    the reference in member 0's place. The stiffness shift of a mode is member 0's frequency
    minus the reference's; ``f_norm_mean`` and ``f_hz_mean`` are the members' mean plus it (the
    ensemble moved to member 0's stiffness), and ``f_norm_std``, ``f_hz_std`` the spread and
    the shift in quadrature (``f_norm_spread`` is the spread alone). Without a reference the
    shift is 0 and the spread is that of all members.
    """
    per_member = [_mode_peaks(p, s, modes, tolerance) for p, s in zip(member_peaks, spins_hz, strict=True)]
    same_stiffness = per_member if reference is None else [_mode_peaks(*reference, modes, tolerance)] + per_member[1:]
    rows = []
    for m in modes:
        v = np.array([p[m] for p in same_stiffness if p[m] is not None]).reshape(-1, 3)
        n = len(v)
        nominal, ref = per_member[0][m], same_stiffness[0][m]
        shift = np.zeros(2) if reference is None else (
            np.array([nominal[0] - ref[0], nominal[1] - ref[1]]) if nominal and ref else np.full(2, math.nan))

        def std(col: int) -> float:
            return float(np.std(v[:, col], ddof=1)) if n > 1 else math.nan

        spread = std(0)
        rows.append({"event": event, "mode": m, "n": n, "members": len(member_peaks),
                     "f_norm_mean": float(v[:, 0].mean() + shift[0]) if n else math.nan,
                     "f_norm_std": math.hypot(spread, shift[0]),
                     "f_hz_mean": float(v[:, 1].mean() + shift[1]) if n else math.nan,
                     "f_hz_std": math.hypot(std(1), shift[1]),
                     "amplitude_mean": float(v[:, 2].mean()) if n else math.nan, "amplitude_std": std(2),
                     "f_norm_nominal": nominal[0] if nominal else math.nan, "f_norm_spread": spread,
                     "f_norm_stiffness_shift": float(shift[0]), "f_hz_stiffness_shift": float(shift[1])})
    return pd.DataFrame(rows, columns=list(ENSEMBLE_COLUMNS))


def write_ensemble(table: pd.DataFrame, dest: Path, spec: EnsembleSpec) -> Path:
    """The ensemble table as CSV, with a comment line stating the members and their perturbation."""
    head = (f"MPM ensemble: {spec.members} member(s); member 0 as written"
            + (" at the real stiffness (the stiffness shift to member 0 at the members' stiffness is added to "
               "the mean, and in quadrature to the std)" if spec.real_stiffness else "")
            + "; members k >= 1 perturbed with "
            f"1-sigma transverse rate {spec.rate_rad_s:g} rad/s, first-mode slope {spec.deflection_rad:g} rad and "
            f"relative asymmetry {spec.asymmetry_rel:g} (quarter-panel folds, thrusts), "
            f"seeds {spec.seed} + k. Units: "
            + ", ".join(f"{c} [{u}]" for c, u in ENSEMBLE_COLUMNS.items() if u))
    products.write_csv(dest, table, header_comment=head)
    return dest


def read_ensemble(path: Path) -> pd.DataFrame:
    """An ensemble table as :func:`write_ensemble` wrote it."""
    return products.read_csv(path, kind="an ensemble table", hint="rerun spinsail validate")
