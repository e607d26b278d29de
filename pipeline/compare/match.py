"""Assign spectral peaks to model modes (the FMM's, and lines a campaign expects), and build an event's comparison table.

:func:`assign_modes` is the one rule that says which peak belongs to which mode; every
stage that needs it (tables, sweeps, MPM checks) calls it with its strategy and tolerance.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from spinsail.core import arguments

UNMATCHED = "unmatched"
# The source of a comparison table's rows for lines the campaign expects (not a model's modes).
EXPECTED_SOURCE = "expected"
STRATEGIES = ("nearest", "highest")
# A peak further than this from every mode (relative to the mode) is left unmatched.
# The paper itself attributes flight's 1.58 to B1 = 1.50 (5.3 % off, its Table 4), so
# the default must admit that; 8 % still separates B1 and B2 (1.50 vs 1.99).
DEFAULT_TOLERANCE = 0.08
DEFAULT_STRATEGY = "nearest"


@dataclass(frozen=True)
class ModeAssignment:
    """Which peak belongs to which mode.

    Attributes
    ----------
    labels : per peak, the mode it is assigned to, or ``"unmatched"``.
    deviation_pct : per peak, 100 (f - B) / B from its mode [%] (NaN where unmatched).
    chosen : per mode, the index of the peak that stands for it, or None; by the strategy
        among the peaks labelled with that mode: ``nearest`` the closest to the mode,
        ``highest`` the one of largest amplitude.
    """

    labels: np.ndarray
    deviation_pct: np.ndarray
    chosen: dict[str, int | None]

    def mode_f_norm(self, f_norm: np.ndarray) -> dict[str, float]:
        """Per mode, the chosen peak's normalised frequency (NaN where none)."""
        f = np.asarray(f_norm, dtype=np.float64)
        return {m: (float(f[i]) if i is not None else float("nan")) for m, i in self.chosen.items()}


def assign_modes(f_norm: np.ndarray, modes: Mapping[str, float], *, amplitude: np.ndarray | None = None,
                 strategy: str = DEFAULT_STRATEGY, tolerance: float = DEFAULT_TOLERANCE) -> ModeAssignment:
    """Assign each peak to the nearest mode within a relative tolerance, and choose one peak per mode.

    Parameters
    ----------
    f_norm : array_like of float, shape (n,)
        Peak frequencies as multiples of the spin rate [1, f / f_spin].
    modes : mapping of str to float
        Mode name -> normalised mode frequency [1] (e.g. ``{"B0": 0.884, ...}``, :func:`mode_dict`).
    amplitude : array_like of float, shape (n,), optional
        Peak heights (any unit); required by ``strategy="highest"``.
    strategy : str
        ``"nearest"`` or ``"highest"``: which labelled peak stands for its mode.
    tolerance : float
        Largest accepted ``|f - B| / B`` [1].

    Returns
    -------
    ModeAssignment
        ``labels`` (per peak: its mode or ``"unmatched"``), ``deviation_pct`` (per peak,
        ``100 (f - B) / B`` [%], NaN where unmatched) and ``chosen`` (per mode: the index of the
        peak that stands for it, or None).

    Examples
    --------
    >>> import numpy as np
    >>> import spinsail
    >>> a = spinsail.assign_modes(np.array([0.889, 1.50, 1.99, 3.1]), {"B0": 0.884, "B1": 1.497, "B2": 1.992})
    >>> a.labels.tolist(), a.chosen
    (['B0', 'B1', 'B2', 'unmatched'], {'B0': 0, 'B1': 1, 'B2': 2})
    >>> a.deviation_pct.round(2).tolist()  # [%]
    [0.57, 0.2, -0.1, nan]
    """
    arguments.choice("strategy", strategy, STRATEGIES)
    if strategy == "highest" and amplitude is None:
        raise arguments.BadValue("amplitude = None: strategy 'highest' needs the peaks' amplitudes; give amplitude")
    arguments.fraction("tolerance", tolerance, open=True)
    f = arguments.one_d_array("f_norm", f_norm, unit="[f / f_spin]")
    modes = arguments.mode_values("modes", modes)
    if amplitude is not None:
        # NaN is allowed: a peak without a height is never chosen by "highest" over one with a height.
        amplitude = arguments.one_d_array("amplitude", amplitude, finite=False)
        arguments.same_length({"f_norm": f, "amplitude": amplitude})
    names = list(modes)
    if not f.size:
        return ModeAssignment(np.full(f.shape, UNMATCHED, dtype=object), np.full(f.shape, np.nan),
                              {m: None for m in names})
    b = np.array([modes[n] for n in names], dtype=np.float64)
    rel = (f[:, None] - b[None, :]) / b[None, :]
    nearest = np.argmin(np.abs(rel), axis=1)
    dev = rel[np.arange(f.size), nearest]
    ok = np.abs(dev) <= tolerance
    labels = np.where(ok, np.array(names, dtype=object)[nearest], UNMATCHED).astype(object)
    score = -np.abs(dev) if strategy == "nearest" else amplitude
    chosen: dict[str, int | None] = {}
    for name in names:
        idx = np.nonzero(labels == name)[0]
        chosen[name] = int(idx[np.argmax(score[idx])]) if idx.size else None
    return ModeAssignment(labels, np.where(ok, 100.0 * dev, np.nan), chosen)


# ---- the comparison table of one event --------------------------------------------------------

@dataclass(frozen=True)
class Reference:
    """A published value to compare with: a source's peak attributed to a mode, or a model's mode."""

    source: str  # "flight", "mpm" or "fmm" (the published source; surrogate telemetry compares with flight)
    mode: str
    f_norm: float  # f / spin rate [1]
    f_hz: float | None = None  # [Hz]; None: f_norm times the event's spin rate
    rank: int | None = None  # by peak height in the publication, 1 = highest
    citation: str = ""

    def __post_init__(self) -> None:
        arguments.choice("source", self.source, REFERENCE_SOURCES)
        arguments.text("mode", self.mode)
        arguments.positive("f_norm", self.f_norm, unit="[f / f_spin]")
        arguments.optional(arguments.positive, "f_hz", self.f_hz, unit="Hz")
        arguments.optional(arguments.integer, "rank", self.rank, min=1)
        arguments.text("citation", self.citation, nonempty=False)


REFERENCE_SOURCES = ("flight", "mpm", "fmm")


# Telemetry of source "surrogate" stands in for flight data: it is compared with published flight values.
REFERENCE_SOURCE = {"flight": "flight", "surrogate": "flight", "unknown": "flight", "mpm": "mpm", "fmm": "fmm"}


def _reference(refs: Sequence[Reference], source: str, mode: str) -> Reference | None:
    want = REFERENCE_SOURCE.get(source, source)
    return next((r for r in refs if r.source == want and r.mode == mode), None)


def peak_rows(event: str, source: str, peaks: pd.DataFrame, spin_rate_hz: float, modes: Mapping[str, float],
              references: Sequence[Reference], n_peaks: int, *, strategy: str = DEFAULT_STRATEGY,
              tolerance: float = DEFAULT_TOLERANCE) -> pd.DataFrame:
    """Rows for the ``n_peaks`` highest peaks of one source (a peaks table as the peaks stage writes it)."""
    top = peaks.sort_values("rank").head(n_peaks).reset_index(drop=True)
    a = assign_modes(top["f_norm"].to_numpy(), modes, amplitude=top["amplitude"].to_numpy(),
                     strategy=strategy, tolerance=tolerance)
    # Compared with the published peak of the same source attributed to the same mode: ranks by
    # height need not agree between sources.
    ref = [_reference(references, source, m) for m in a.labels]
    ref_n = np.array([r.f_norm if r else np.nan for r in ref])
    ref_f = np.array([(r.f_hz if r.f_hz is not None else r.f_norm * spin_rate_hz) if r else np.nan for r in ref])
    return pd.DataFrame({
        "event": event,
        "source": source,
        "rank": top["rank"].astype("Int64"),
        "f_hz": top["f_hz"].to_numpy(),
        "f_norm": top["f_norm"].to_numpy(),
        "f_unc_hz": top["f_unc_hz"].to_numpy(),
        "f_start_unc_hz": (pd.to_numeric(top["f_start_unc_hz"], errors="coerce").to_numpy(dtype=float)
                           if "f_start_unc_hz" in top else np.nan),
        "amplitude": top["amplitude"].to_numpy(),
        "spin_rate_hz": spin_rate_hz,
        "mode": a.labels,
        "mode_f_norm": [modes.get(m, np.nan) for m in a.labels],
        "dev_from_mode_pct": a.deviation_pct,
        "paper_f_hz": ref_f,
        "paper_f_norm": ref_n,
        "dev_from_paper_pct": 100.0 * (top["f_hz"].to_numpy() - ref_f) / ref_f,
    })


def model_rows(event: str, modes: Mapping[str, float], spin_rate_hz: float,
               references: Sequence[Reference], source: str = "fmm") -> pd.DataFrame:
    """One row per model mode at the event's spin rate, beside the published value of that mode."""
    names = list(modes)
    f = np.array([modes[n] for n in names])
    ref = [_reference(references, source, n) for n in names]
    ref_n = np.array([r.f_norm if r else np.nan for r in ref])
    return pd.DataFrame({
        "event": event,
        "source": source,
        "rank": pd.array([pd.NA] * len(names), dtype="Int64"),
        "f_hz": f * spin_rate_hz,
        "f_norm": f,
        "f_unc_hz": np.nan,
        "f_start_unc_hz": np.nan,
        "amplitude": np.nan,
        "spin_rate_hz": spin_rate_hz,
        "mode": names,
        "mode_f_norm": f,
        "dev_from_mode_pct": 0.0,
        "paper_f_hz": ref_n * spin_rate_hz,
        "paper_f_norm": ref_n,
        "dev_from_paper_pct": 100.0 * (f - ref_n) / ref_n,
    })


@dataclass(frozen=True)
class PeakSource:
    """One source's peaks for an event table: its name, peaks table and spin rate [Hz]."""

    source: str
    peaks: pd.DataFrame
    spin_rate_hz: float

    def __post_init__(self) -> None:
        arguments.text("source", self.source)
        arguments.data_frame("peaks", self.peaks, PEAK_TABLE_COLUMNS, real=True)
        arguments.positive("spin_rate_hz", self.spin_rate_hz, unit="Hz")


# What a source's peaks table needs for its rows (the peaks stage writes these and more).
PEAK_TABLE_COLUMNS = ("rank", "f_hz", "f_norm", "f_unc_hz", "amplitude")


def event_table(event: str, sources: Sequence[PeakSource], modes: Mapping[str, float],
                references: Sequence[Reference] = (), *, n_peaks: int = 3, strategy: str = DEFAULT_STRATEGY,
                tolerance: float = DEFAULT_TOLERANCE, lines: Mapping[str, float] | None = None) -> pd.DataFrame:
    """The comparison table of one event: each source's highest peaks, then the model's modes and the expected lines.

    The model rows are evaluated at the first source's spin rate (the telemetry's). Peaks are
    matched against the modes and the expected lines alike.

    Parameters
    ----------
    event : str
        The event's name, in every row.
    sources : sequence of PeakSource
        Each source's name (``"surrogate"``, ``"flight"``, ``"mpm"``), peaks table (``rank``,
        ``f_hz`` [Hz], ``f_norm`` [1], ``f_unc_hz`` [Hz], ``amplitude`` [rad/s]) and spin rate [Hz].
    modes : mapping of str to float
        Mode name -> f / f_spin [1] of the model (:func:`mode_dict`).
    references : sequence of Reference
        Published values to compare with (``paper_*`` columns); none by default.
    n_peaks : int
        The highest peaks of each source that get a row.
    strategy, tolerance
        As in :func:`assign_modes`: which peak stands for a mode, largest relative deviation [1].
    lines : mapping of str to float, optional
        Lines the event is expected to show besides the model's modes, name -> f / f_spin [1]
        (a campaign's ``[[event.expected_line]]``); their rows have source ``"expected"``.

    Returns
    -------
    pandas.DataFrame
        The columns of :data:`spinsail.core.schemas.MATCH_COLUMNS` (docs/data-products.md,
        Comparison tables): ``f_hz`` [Hz], ``f_norm`` [f/f_spin], ``dev_from_mode_pct`` [%], ...

    Examples
    --------
    >>> import pandas as pd
    >>> import spinsail
    >>> from spinsail.pipeline.compare.match import PeakSource
    >>> peaks = pd.DataFrame({"rank": [1], "f_hz": [0.0356], "f_norm": [0.89], "f_unc_hz": [3e-7],
    ...                       "amplitude": [1e-3]})
    >>> table = spinsail.event_table("demo", [PeakSource("surrogate", peaks, 0.04)],
    ...                              {"B0": 0.884, "B1": 1.497, "B2": 1.992})
    >>> table[["source", "f_norm", "mode", "dev_from_mode_pct"]].round(3)
          source  f_norm mode  dev_from_mode_pct
    0  surrogate   0.890   B0              0.679
    1        fmm   0.884   B0              0.000
    2        fmm   1.497   B1              0.000
    3        fmm   1.992   B2              0.000
    """
    arguments.identifier("event", event)
    arguments.integer("n_peaks", n_peaks, min=1, max=arguments.MAX_COUNT)
    arguments.choice("strategy", strategy, STRATEGIES)
    arguments.fraction("tolerance", tolerance, open=True)
    sources = list(arguments.instance("sources", sources, (list, tuple), "a list of PeakSource"))
    if not sources:
        raise arguments.BadValue("sources = []: an event table needs at least one source of peaks; give a PeakSource")
    for i, s in enumerate(sources):
        arguments.instance(f"sources[{i}]", s, PeakSource, "a spinsail.pipeline.compare.match.PeakSource")
    modes = arguments.mode_values("modes", modes)
    lines = expected_lines(modes, lines)
    for i, r in enumerate(arguments.instance("references", references, (list, tuple), "a list of Reference")):
        arguments.instance(f"references[{i}]", r, Reference, "a spinsail.pipeline.compare.match.Reference")
    parts = [peak_rows(event, s.source, s.peaks, s.spin_rate_hz, {**modes, **lines}, references, n_peaks,
                       strategy=strategy, tolerance=tolerance) for s in sources]
    parts.append(model_rows(event, modes, sources[0].spin_rate_hz, references))
    if lines:
        parts.append(model_rows(event, lines, sources[0].spin_rate_hz, references, source=EXPECTED_SOURCE))
    return pd.concat(parts, ignore_index=True)


def expected_lines(modes: Mapping[str, float], lines: Mapping[str, float] | None) -> dict[str, float]:
    """``lines`` checked (name -> f / f_spin, no name of a mode's); empty for None."""
    if lines is None:
        return {}
    lines = arguments.mode_values("lines", lines) if lines else {}
    clash = [name for name in lines if name in modes or name == UNMATCHED]
    if clash:
        raise arguments.BadValue(f"lines: {clash[0]!r} is already a mode's name; give the line a name of its own")
    return lines
