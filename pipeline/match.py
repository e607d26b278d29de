"""Assign spectral peaks to the FMM modes B0, B1, B2 (pure functions)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

UNMATCHED = "unmatched"
# A peak further than this from every mode (relative to the mode) is left unmatched.
# The paper itself attributes flight's 1.58 to B1 = 1.50 (5.3 % off, Table 4), so
# the default must admit that; 8 % still separates B1 and B2 (1.50 vs 1.99).
DEFAULT_TOLERANCE = 0.08


def assign_modes(
    f_norm: np.ndarray, modes: Mapping[str, float], tolerance: float = DEFAULT_TOLERANCE
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest mode of each normalised peak frequency, within a relative tolerance.

    Parameters
    ----------
    f_norm : peak frequencies as multiples of the spin rate.
    modes : mode name -> normalised mode frequency (e.g. {"B0": 0.884, ...}).
    tolerance : largest accepted |f - B| / B.

    Returns
    -------
    labels : object array of mode names, or "unmatched".
    deviation_pct : 100 (f - B) / B for the nearest mode (NaN where unmatched).
    """
    f = np.asarray(f_norm, dtype=np.float64)
    if not modes:
        return np.full(f.shape, UNMATCHED, dtype=object), np.full(f.shape, np.nan)
    names = list(modes)
    b = np.array([modes[n] for n in names], dtype=np.float64)
    rel = (f[:, None] - b[None, :]) / b[None, :]
    nearest = np.argmin(np.abs(rel), axis=1) if f.size else np.zeros(0, dtype=int)
    dev = rel[np.arange(f.size), nearest] if f.size else np.zeros(0)
    ok = np.abs(dev) <= tolerance
    labels = np.where(ok, np.array(names, dtype=object)[nearest], UNMATCHED).astype(object)
    return labels, np.where(ok, 100.0 * dev, np.nan)
