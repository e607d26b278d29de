"""MPM spectrum peaks against the FMM's modes, and two runs' peaks against each other.

Pure functions of the peak records the ``spinsail peaks`` stage writes
(``f_norm`` [f / spin rate], ``amplitude`` [rad/s], ...). Used for the
reorientation run: its wx peaks near B1 and B2, and how the plume
changes their amplitudes (plume on / plume off).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

# A peak is attributed to a mode if it lies within this relative distance of the mode's
# f_norm; among those the highest is taken (a small neighbour does not steal the mode).
SEARCH_REL = 0.06


def peak_for_mode(peaks: Sequence[Mapping], f_norm: float, search_rel: float = SEARCH_REL) -> Mapping | None:
    """The highest peak within ``search_rel`` of ``f_norm`` [1]; None if there is none."""
    near = [p for p in peaks if abs(p["f_norm"] / f_norm - 1.0) <= search_rel]
    return max(near, key=lambda p: p["amplitude"]) if near else None


def compare_modes(modes: Mapping[str, float], peaks: Sequence[Mapping],
                  reference: Sequence[Mapping] | None = None, tol_rel: float = 0.03,
                  search_rel: float = SEARCH_REL) -> list[dict]:
    """One row per mode: the run's peak, its relative error, and against a reference run.

    Parameters
    ----------
    modes : mapping of str to float
        Mode name -> f_norm [1] (e.g. the FMM's B1, B2).
    peaks : sequence of mapping
        The run's peak records (``f_norm`` [1], ``amplitude`` [rad/s]).
    reference : sequence of mapping, optional
        Another run's peak records (e.g. plume off).
    tol_rel : float
        A mode passes if its peak is within this relative error [1].
    search_rel : float
        A mode's peak is the highest within this relative distance of it [1].

    Returns
    -------
    list of dict
        Rows with mode, fmm_f_norm, f_norm, rel_error, amplitude, passed and, with a
        reference, ref_f_norm, ref_amplitude, amplitude_ratio (run / reference) and
        f_shift_rel (run / reference - 1).
    """
    rows = []
    for name, f in modes.items():
        p = peak_for_mode(peaks, f, search_rel)
        row = {"mode": name, "fmm_f_norm": float(f), "f_norm": None, "rel_error": None, "amplitude": None,
               "passed": False}
        if p is not None:
            err = p["f_norm"] / f - 1.0
            row.update(f_norm=float(p["f_norm"]), rel_error=float(err), amplitude=float(p["amplitude"]),
                       passed=bool(abs(err) <= tol_rel))
        if reference is not None:
            r = peak_for_mode(reference, f, search_rel)
            row.update(ref_f_norm=None if r is None else float(r["f_norm"]),
                       ref_amplitude=None if r is None else float(r["amplitude"]),
                       amplitude_ratio=None if (r is None or p is None) else float(p["amplitude"] / r["amplitude"]),
                       f_shift_rel=None if (r is None or p is None) else float(p["f_norm"] / r["f_norm"] - 1.0))
        rows.append(row)
    return rows
