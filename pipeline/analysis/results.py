"""The in-memory results of the analysis: a spectrum and its peaks as arrays with their units.

:func:`spinsail.spectrum` returns a :class:`Spectrum` and :func:`spinsail.peaks` a :class:`Peaks`.
Each holds numpy arrays under names that carry their unit (``frequency_hz``), the unit of its
amplitude as a string, and the product's metadata, the same dict the file products carry
(docs/data-products.md). ``to_frame()`` gives the product's table, as the file functions write
it; ``to_xarray()`` an :class:`xarray.Dataset` whose variables carry CF-style ``units``
attributes (xarray is the optional extra ``spinsail[xarray]``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from spinsail.core import arguments
from spinsail.core.schemas import (FIGURE_RATE_SCALES, FIGURE_RATE_UNITS, SPECTRUM_AXES, SPECTRUM_QUANTITIES,
                                   spectrum_columns)
from spinsail.pipeline.analysis import guards

XARRAY_HINT = "to_xarray() needs xarray: pip install 'spinsail[xarray]'"
# The unit of an amplitude spectrum's and a PSD's values, by the spectrum's quantity.
AMPLITUDE_UNITS = {"amplitude": "rad/s", "psd": "(rad/s)^2/Hz"}


def _per_axis(name: str, value: object, unit: str) -> dict[str, np.ndarray]:
    """A dict of wx and wy -> 1-D arrays of real numbers (NaN allowed), refused otherwise."""
    arguments.mapping(name, value, "a dict of 'wx' and 'wy' to arrays")
    missing = [axis for axis in SPECTRUM_AXES if axis not in value]
    if missing:
        raise arguments.BadValue(f"{name}: no key(s) {', '.join(map(repr, missing))}; give a dict of 'wx' and 'wy' "
                                 "to arrays")
    return {axis: arguments.one_d_array(f"{name}[{axis!r}]", value[axis], unit=unit, finite=False)
            for axis in SPECTRUM_AXES}


@dataclass(frozen=True)
class Peak:
    """One peak of a :class:`Peaks`: its rank (1 = highest), frequency [Hz] and f / f_spin [1],
    amplitude (in ``amplitude_unit``) and the frequency's 1-sigma uncertainty [Hz]."""

    rank: int
    frequency_hz: float
    f_norm: float
    amplitude: float
    f_unc_hz: float
    amplitude_unit: str

    def __repr__(self) -> str:
        return (f"Peak({self.rank}: {self.frequency_hz:.6g} Hz = {self.f_norm:.5g} f_spin, "
                f"amplitude {self.amplitude:.4g} {self.amplitude_unit}, ±{self.f_unc_hz:.2g} Hz)")


def _rate_scale(rate_unit: str) -> float:
    """The factor from rad/s to ``rate_unit`` (one of the figures' units), refused otherwise."""
    return FIGURE_RATE_SCALES[arguments.choice("rate_unit", rate_unit, FIGURE_RATE_UNITS)]


def _axes(ax):
    """``ax``, or the Axes of a new figure (matplotlib imported only when a record is drawn)."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(9.5, 3.8))[1]


def _xarray():
    try:
        import xarray
    except ImportError:  # an optional extra
        raise ImportError(XARRAY_HINT) from None
    return xarray


def _scalar_attrs(meta: dict[str, Any]) -> dict[str, Any]:
    """The metadata fields a netCDF attribute can hold (strings, numbers, booleans as 0/1)."""
    out: dict[str, Any] = {}
    for key, value in meta.items():
        if isinstance(value, bool):
            out[key] = int(value)
        elif isinstance(value, (str, int, float)):
            out[key] = value
    return out


@dataclass(frozen=True)
class Spectrum:
    """A spectrum of the transverse rates wx and wy of one window.

    Parameters
    ----------
    frequency_hz : numpy.ndarray
        Bin frequencies [Hz], from 0 (one-sided).
    f_norm : numpy.ndarray
        The same frequencies in units of the spin rate [1, f / f_spin].
    amplitude : dict of str to numpy.ndarray
        Per axis (``"wx"``, ``"wy"``): the amplitude spectrum [rad/s] (a steady sinusoid of
        amplitude A peaks at A) for ``quantity == "amplitude"``, or the power spectral density
        [(rad/s)^2/Hz] for ``quantity == "psd"``.
    amplitude_unit : str
        The unit of ``amplitude``: ``"rad/s"`` or ``"(rad/s)^2/Hz"``.
    phase_rad : dict of str to numpy.ndarray, optional
        Per axis, the phase [rad] with the time origin at the window's first sample (FFT only).
    quantity : str
        ``"amplitude"`` (method fft) or ``"psd"`` (method welch).
    spin_rate_hz : float
        The spin rate [Hz] the frequencies are normalised by.
    resolution_hz : float
        1 / T [Hz], T the window (or Welch segment) length.
    metadata : dict
        The spectrum product's metadata (docs/data-products.md, Spectrum).
    window : tuple of (pandas.DataFrame, dict), optional
        The window the spectrum was taken of, when it was cut in memory: what
        :func:`spinsail.peaks` needs for its matrix-pencil modes (``modal=True``).

    Examples
    --------
    >>> import numpy as np
    >>> import spinsail
    >>> t = np.arange(2000.0)  # [s]
    >>> s = spinsail.spectrum(t, 1e-3 * np.sin(0.2 * t), 1e-3 * np.cos(0.2 * t), np.full(t.size, 0.25))
    >>> isinstance(s, spinsail.Spectrum), s.quantity, s.amplitude_unit
    (True, 'amplitude', 'rad/s')
    >>> s.to_frame().columns.tolist()
    ['f_hz', 'f_norm', 'amp_wx', 'phase_wx', 'amp_wy', 'phase_wy']
    """

    frequency_hz: np.ndarray
    f_norm: np.ndarray
    amplitude: dict[str, np.ndarray]
    amplitude_unit: str
    phase_rad: dict[str, np.ndarray] | None
    quantity: str
    spin_rate_hz: float
    resolution_hz: float
    metadata: dict[str, Any]
    window: tuple[pd.DataFrame, dict[str, Any]] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        f = arguments.one_d_array("frequency_hz", self.frequency_hz, unit="Hz", increasing=True)
        arrays = {"frequency_hz": f, "f_norm": arguments.one_d_array("f_norm", self.f_norm, unit="[f / f_spin]")}
        quantity = arguments.choice("quantity", self.quantity, tuple(SPECTRUM_QUANTITIES.values()))
        unit = arguments.choice("amplitude_unit", self.amplitude_unit, (AMPLITUDE_UNITS[quantity],))
        for axis, a in _per_axis("amplitude", self.amplitude, unit).items():
            arrays[f"amplitude[{axis!r}]"] = a
        if quantity == "amplitude" or self.phase_rad is not None:
            for axis, a in _per_axis("phase_rad", self.phase_rad, "rad").items():
                arrays[f"phase_rad[{axis!r}]"] = a
        arguments.same_length(arrays)
        arguments.positive("spin_rate_hz", self.spin_rate_hz, unit="Hz")
        arguments.positive("resolution_hz", self.resolution_hz, unit="Hz")
        arguments.mapping("metadata", self.metadata, "the spectrum product's metadata (a dict)")
        if self.window is not None:
            guards.window_pair(self.window)

    def __repr__(self) -> str:
        f = self.frequency_hz
        span = f"{f[0]:.4g}-{f[-1]:.4g} Hz" if f.size else "empty"
        return (f"Spectrum({self.quantity} of wx, wy [{self.amplitude_unit}], {f.size} bins over {span}, "
                f"resolution {self.resolution_hz:.4g} Hz, spin {self.spin_rate_hz:.6g} Hz, "
                f"source {self.metadata.get('source', '?')})")

    @property
    def f_hz(self) -> np.ndarray:
        """``frequency_hz`` under the product's column name [Hz]."""
        return self.frequency_hz

    def plot(self, ax=None, axis: str = "wx", rate_unit: str = "rad/s"):
        """Draw ``amplitude[axis]`` against frequency [Hz] (log scale, f / f_spin on the top axis)
        on ``ax`` (a matplotlib Axes; default a new figure's); returns the Axes. An amplitude
        spectrum is drawn in ``rate_unit`` ("rad/s" or "deg/s"), a PSD in its own unit."""
        arguments.choice("axis", axis, SPECTRUM_AXES)
        scale = _rate_scale(rate_unit) if self.quantity == "amplitude" else 1.0
        unit = rate_unit if self.quantity == "amplitude" else self.amplitude_unit
        ax = _axes(ax)
        keep = self.frequency_hz > 0
        ax.semilogy(self.frequency_hz[keep], np.maximum(self.amplitude[axis][keep] * scale, 1e-30), lw=0.8, color="k",
                    label=f"|{axis}|" if self.quantity == "amplitude" else f"PSD of {axis}")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"{'amplitude' if self.quantity == 'amplitude' else 'PSD'} [{unit}]")
        spin = self.spin_rate_hz
        top = ax.secondary_xaxis("top", functions=(lambda f: f / spin, lambda x: x * spin))
        top.set_xlabel("frequency / spin rate [f/f_spin]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize=8)
        return ax

    @classmethod
    def from_product(cls, table: pd.DataFrame, meta: dict[str, Any],
                     window: tuple[pd.DataFrame, dict[str, Any]] | None = None) -> Spectrum:
        """The spectrum of a product table and its metadata (as :func:`spinsail.read_spectrum` returns them)."""
        guards.spectrum_arguments(table, meta, "table", "meta")
        if window is not None:
            guards.window_pair(window)
        psd = meta["quantity"] == "psd"
        prefix = "psd" if psd else "amp"
        return cls(
            frequency_hz=table["f_hz"].to_numpy(),
            f_norm=table["f_norm"].to_numpy(),
            amplitude={axis: table[f"{prefix}_{axis}"].to_numpy() for axis in SPECTRUM_AXES},
            amplitude_unit="(rad/s)^2/Hz" if psd else "rad/s",
            phase_rad=None if psd else {axis: table[f"phase_{axis}"].to_numpy() for axis in SPECTRUM_AXES},
            quantity=meta["quantity"],
            spin_rate_hz=float(meta["spin_rate_hz"]),
            resolution_hz=float(meta["resolution_hz"]),
            metadata=meta,
            window=window,
        )

    def to_frame(self) -> pd.DataFrame:
        """The spectrum product's table: ``f_hz`` [Hz], ``f_norm`` [1], ``amp_*`` and ``phase_*``, or ``psd_*``."""
        method = "welch" if self.quantity == "psd" else "fft"
        data: dict[str, np.ndarray] = {"f_hz": self.frequency_hz, "f_norm": self.f_norm}
        for name in spectrum_columns(method):
            kind, _, axis = name.partition("_")
            if kind in ("amp", "psd"):
                data[name] = self.amplitude[axis]
            elif kind == "phase":
                data[name] = self.phase_rad[axis]
        return pd.DataFrame(data)

    def to_xarray(self):
        """An :class:`xarray.Dataset` on the dimension ``f_hz``, each variable with its CF ``units``.

        Needs the extra ``spinsail[xarray]``. The metadata's scalar fields become the
        dataset's attributes.
        """
        xr = _xarray()
        method = "welch" if self.quantity == "psd" else "fft"
        units = spectrum_columns(method)
        frame = self.to_frame()
        coords = {"f_hz": ("f_hz", frame["f_hz"].to_numpy(), {"units": "Hz", "long_name": "frequency"}),
                  "f_norm": ("f_hz", frame["f_norm"].to_numpy(),
                             {"units": "1", "long_name": "frequency over the spin rate"})}
        variables = {name: ("f_hz", frame[name].to_numpy(), {"units": unit})
                     for name, (_typ, unit) in units.items() if name not in coords}
        return xr.Dataset(variables, coords=coords, attrs=_scalar_attrs(self.metadata))


@dataclass(frozen=True)
class Peaks:
    """The ranked peaks of one axis of a spectrum, highest first.

    Parameters
    ----------
    rank : numpy.ndarray
        1 = highest.
    frequency_hz : numpy.ndarray
        Sub-bin peak frequency [Hz].
    f_norm : numpy.ndarray
        The same in units of the spin rate [1, f / f_spin].
    amplitude, prominence : numpy.ndarray
        Height and prominence, in ``amplitude_unit``.
    f_unc_hz : numpy.ndarray
        1-sigma uncertainty of ``frequency_hz`` [Hz].
    amplitude_unit : str
        ``"rad/s"`` (amplitude spectrum) or ``"(rad/s)^2/Hz"`` (PSD).
    spin_rate_hz : float
        The spin rate [Hz] of the spectrum.
    axis : str
        The rate whose peaks these are (``"wx"`` or ``"wy"``).
    columns : dict of str to numpy.ndarray
        Every column of the peaks table by its product name, the modal ones too where computed
        (``mode_f_hz`` [Hz], ``mode_f_norm`` [1], ``mode_zeta`` [1], ``f_start_unc_hz`` [Hz]).
    metadata : dict
        The peaks document (docs/data-products.md, Peaks); ``metadata["columns"]`` gives each column's unit.

    Examples
    --------
    >>> import numpy as np
    >>> import spinsail
    >>> t = np.arange(2000.0)  # [s]
    >>> p = spinsail.peaks(t, 1e-3 * np.sin(0.2 * t), 1e-3 * np.cos(0.2 * t), np.full(t.size, 0.25))
    >>> isinstance(p, spinsail.Peaks), len(p), p.metadata["columns"]["f_unc_hz"]
    (True, 1, 'Hz (1 sigma)')
    """

    rank: np.ndarray
    frequency_hz: np.ndarray
    f_norm: np.ndarray
    amplitude: np.ndarray
    prominence: np.ndarray
    f_unc_hz: np.ndarray
    amplitude_unit: str
    spin_rate_hz: float
    axis: str
    columns: dict[str, np.ndarray] = field(repr=False)
    metadata: dict[str, Any] = field(repr=False)

    def __post_init__(self) -> None:
        arrays = {name: arguments.one_d_array(name, getattr(self, name), finite=name != "f_unc_hz")
                  for name in ("rank", "frequency_hz", "f_norm", "amplitude", "prominence", "f_unc_hz")}
        arguments.same_length(arrays)
        arguments.choice("amplitude_unit", self.amplitude_unit, tuple(AMPLITUDE_UNITS.values()))
        arguments.positive("spin_rate_hz", self.spin_rate_hz, unit="Hz")
        arguments.choice("axis", self.axis, SPECTRUM_AXES)
        arguments.mapping("columns", self.columns, "a dict of column name -> array")
        arguments.mapping("metadata", self.metadata, "the peaks document (a dict)")

    @classmethod
    def from_product(cls, table: pd.DataFrame, doc: dict[str, Any]) -> Peaks:
        """The peaks of a peaks table and its document (as :func:`spinsail.read_peaks` returns them)."""
        guards.peaks_arguments(table, doc)
        columns = {name: table[name].to_numpy() for name in table.columns}
        return cls(rank=columns["rank"], frequency_hz=columns["f_hz"], f_norm=columns["f_norm"],
                   amplitude=columns["amplitude"], prominence=columns["prominence"], f_unc_hz=columns["f_unc_hz"],
                   amplitude_unit=doc["columns"]["amplitude"], spin_rate_hz=float(doc["spin_rate_hz"]),
                   axis=doc["axis"], columns=columns, metadata=doc)

    def __len__(self) -> int:
        return int(self.rank.size)

    def __iter__(self):
        """One :class:`Peak` per peak, highest first."""
        for k in range(len(self)):
            yield Peak(int(self.rank[k]), float(self.frequency_hz[k]), float(self.f_norm[k]),
                       float(self.amplitude[k]), float(self.f_unc_hz[k]), self.amplitude_unit)

    def __getitem__(self, k: int) -> Peak:
        arguments.integer("k", k, min=-len(self), max=len(self) - 1)
        return list(self)[k]

    def __repr__(self) -> str:
        shown = ", ".join(f"{p.frequency_hz:.5g} Hz ({p.f_norm:.4g} f_spin)" for p in list(self)[:3])
        more = f", ... {len(self) - 3} more" if len(self) > 3 else ""
        return (f"Peaks({len(self)} of {self.axis} [{self.amplitude_unit}], spin {self.spin_rate_hz:.6g} Hz: "
                f"{shown}{more})")

    @property
    def f_hz(self) -> np.ndarray:
        """``frequency_hz`` under the product's column name [Hz]."""
        return self.frequency_hz

    def plot(self, ax=None, rate_unit: str = "rad/s"):
        """Draw the peaks as stems of amplitude against frequency [Hz], each with its rank, on ``ax``
        (default a new figure's); returns the Axes. Amplitudes of an amplitude spectrum in
        ``rate_unit`` ("rad/s" or "deg/s"), a PSD's in its own unit."""
        scale = _rate_scale(rate_unit) if self.amplitude_unit == AMPLITUDE_UNITS["amplitude"] else 1.0
        unit = rate_unit if self.amplitude_unit == AMPLITUDE_UNITS["amplitude"] else self.amplitude_unit
        ax = _axes(ax)
        amplitude = self.amplitude * scale
        ax.vlines(self.frequency_hz, 0, amplitude, color="tab:orange", lw=1.5)
        ax.plot(self.frequency_hz, amplitude, "v", color="tab:orange", ms=7)
        for f, a, k in zip(self.frequency_hz, amplitude, self.rank):
            ax.annotate(str(int(k)), (f, a), xytext=(4, 3), textcoords="offset points", fontsize=9)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"peak amplitude of {self.axis} [{unit}]")
        spin = self.spin_rate_hz
        top = ax.secondary_xaxis("top", functions=(lambda f: f / spin, lambda x: x * spin))
        top.set_xlabel("frequency / spin rate [f/f_spin]")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        return ax

    def to_frame(self) -> pd.DataFrame:
        """The peaks table, its columns in the document's order, as :func:`spinsail.pick_peaks` writes it."""
        return pd.DataFrame({name: self.columns[name] for name in self.metadata["columns"]})

    def to_xarray(self):
        """An :class:`xarray.Dataset` on the dimension ``rank``, each variable with its CF ``units``.

        Needs the extra ``spinsail[xarray]``. A unit with a remark in brackets in the product
        (``"Hz (1 sigma)"``) keeps the unit as ``units`` and the remark as ``long_name``.
        """
        xr = _xarray()
        variables = {}
        for name, text in self.metadata["columns"].items():
            if name == "rank":
                continue
            unit, _, remark = text.partition(" (")
            attrs = {"units": unit}
            if remark:
                attrs["long_name"] = remark.rstrip(")")
            variables[name] = ("rank", self.columns[name], attrs)
        attrs = _scalar_attrs({k: v for k, v in self.metadata.items() if k != "peaks"})
        return xr.Dataset(variables, coords={"rank": ("rank", self.rank, {"units": "1", "long_name": "1 = highest"})},
                          attrs=attrs)
