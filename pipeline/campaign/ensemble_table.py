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

    @property
    def perturbed(self) -> bool:
        """Whether members k >= 1 differ from member 0 at all."""
        return bool(self.rate_rad_s or self.deflection_rad or self.asymmetry_rel)


# ---- the members' modes -------------------------------------------------------------------------

ENSEMBLE_COLUMNS = {
    "event": "", "mode": "", "n": "1 (members with a peak for the mode)", "members": "1",
    "f_norm_mean": "f/f_spin", "f_norm_std": "f/f_spin", "f_hz_mean": "Hz", "f_hz_std": "Hz",
    "amplitude_mean": "rad/s", "amplitude_std": "rad/s", "f_norm_nominal": "f/f_spin",
}


def ensemble_stats(event: str, member_peaks: Sequence[pd.DataFrame], spins_hz: Sequence[float],
                   modes: dict[str, float], tolerance: float) -> pd.DataFrame:
    """Per mode: mean, standard deviation (ddof 1) and n of each member's peak for it.

    Each member's peak for a mode is the highest assigned to it (:func:`assign_modes`,
    strategy "highest", within ``tolerance``). ``f_norm_nominal`` is member 0's.
    """
    picked: dict[str, list[tuple[float, float, float]]] = {m: [] for m in modes}
    nominal: dict[str, float] = {m: math.nan for m in modes}
    for k, (peaks, spin) in enumerate(zip(member_peaks, spins_hz, strict=True)):
        a = assign_modes(peaks["f_norm"].to_numpy(), modes, amplitude=peaks["amplitude"].to_numpy(),
                         strategy="highest", tolerance=tolerance)
        for m, i in a.chosen.items():
            if i is not None:
                row = peaks.iloc[i]
                picked[m].append((float(row["f_norm"]), float(row["f_norm"]) * spin, float(row["amplitude"])))
                if k == 0:
                    nominal[m] = float(row["f_norm"])
    rows = []
    for m in modes:
        v = np.array(picked[m]).reshape(-1, 3)
        n = len(v)

        def std(col: int) -> float:
            return float(np.std(v[:, col], ddof=1)) if n > 1 else math.nan

        rows.append({"event": event, "mode": m, "n": n, "members": len(member_peaks),
                     "f_norm_mean": float(v[:, 0].mean()) if n else math.nan, "f_norm_std": std(0),
                     "f_hz_mean": float(v[:, 1].mean()) if n else math.nan, "f_hz_std": std(1),
                     "amplitude_mean": float(v[:, 2].mean()) if n else math.nan, "amplitude_std": std(2),
                     "f_norm_nominal": nominal[m]})
    return pd.DataFrame(rows, columns=list(ENSEMBLE_COLUMNS))


def write_ensemble(table: pd.DataFrame, dest: Path, spec: EnsembleSpec) -> Path:
    """The ensemble table as CSV, with a comment line stating the members and their perturbation."""
    head = (f"MPM ensemble: {spec.members} member(s); member 0 as written, members k >= 1 perturbed with "
            f"1-sigma transverse rate {spec.rate_rad_s:g} rad/s, first-mode slope {spec.deflection_rad:g} rad and "
            f"relative asymmetry {spec.asymmetry_rel:g} (quarter-panel folds, thrusts), "
            f"seeds {spec.seed} + k. Units: "
            + ", ".join(f"{c} [{u}]" for c, u in ENSEMBLE_COLUMNS.items() if u))
    products.write_csv(dest, table, header_comment=head)
    return dest


def read_ensemble(path: Path) -> pd.DataFrame:
    """An ensemble table as :func:`write_ensemble` wrote it."""
    return products.read_csv(path, kind="an ensemble table", hint="rerun spinsail validate")
