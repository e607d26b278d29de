"""Figures like the paper's Figs. 7, 8, 14 and 15, the mode diagram and the sail mesh.

The plotting functions take arrays and return a matplotlib Figure; `save` writes it
atomically as PNG. `event_figures` and `mesh_figure` read products (telemetry, spectra,
MPM snapshots) and save the figures of one event.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spinsail.core.atomic import atomic_path  # noqa: E402
from spinsail.core.errors import InputError  # noqa: E402
from spinsail.core.inputs import input_file  # noqa: E402
from spinsail.ingest.canonical import read_telemetry  # noqa: E402
from spinsail.ingest.canonical import source_label as canonical_label  # noqa: E402
from spinsail.pipeline.analysis import guards  # noqa: E402
from spinsail.pipeline.analysis.chain import read_spectrum  # noqa: E402
from spinsail.pipeline.compare import fmmtables  # noqa: E402
from spinsail.sim import fmm  # noqa: E402

RAD_TO_DEG = 180.0 / np.pi
# A model's modes in its order (the FMM's B0, B1, B2); further modes are drawn in OTHER_MODE_COLOUR.
MODE_COLOURS = ("tab:red", "tab:green", "tab:purple")
OTHER_MODE_COLOUR = "tab:blue"
SWEEP_COLOURS = ("C0", "C1", "C2")


def save(fig, path: Path, dpi: int = 110) -> Path:
    # Fixed metadata: the same figure gives the same bytes (no creation date).
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return path


def body_rates(series: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
               title: str, event_t_s: float | None = None):
    """Body rates through an event (Figs. 7, 14): spin on top, transverse rates below, in deg/s.

    series: (label, t [s], wx, wy, wz [rad/s]) per source.
    """
    fig, axes = plt.subplots(2 * len(series), 1, figsize=(9, 2.6 * 2 * len(series)), sharex=False)
    for k, (label, t, wx, wy, wz) in enumerate(series):
        ax_z, ax_xy = axes[2 * k], axes[2 * k + 1]
        ax_z.plot(t, wz * RAD_TO_DEG, color="k", lw=0.8, label="ωz")
        ax_z.set_ylabel("spin rate ωz [deg/s]")
        ax_z.set_title(f"{title}: {label}")
        ax_xy.plot(t, wx * RAD_TO_DEG, lw=0.5, label="ωx")
        ax_xy.plot(t, wy * RAD_TO_DEG, lw=0.5, label="ωy", alpha=0.8)
        ax_xy.set_ylabel("ωx, ωy [deg/s]")
        ax_xy.set_xlabel("time since epoch [s]")
        ax_xy.legend(loc="upper right")
        for ax in (ax_z, ax_xy):
            ax.grid(alpha=0.3)
            if event_t_s is not None and t.size and t[0] <= event_t_s <= t[-1]:
                ax.axvline(event_t_s, color="tab:orange", ls="--", lw=1)
    fig.tight_layout()
    return fig


def spectra(series: Sequence[tuple[str, np.ndarray, np.ndarray]], modes_hz: Mapping[str, float],
            title: str, f_max_hz: float = 0.5):
    """Amplitude spectra of wx on log axes (Figs. 8, 15), with the FMM modes marked.

    series: (label, f [Hz], amplitude [rad/s]) per source; modes_hz: mode -> frequency [Hz].
    """
    fig, axes = plt.subplots(len(series), 1, figsize=(9, 3.2 * len(series)), squeeze=False)
    for ax, (label, f, amp) in zip(axes[:, 0], series):
        keep = (f > 0) & (f <= f_max_hz)
        ax.semilogy(f[keep], np.maximum(amp[keep], 1e-30), lw=0.7, color="k")
        positive = amp[keep][amp[keep] > 0]
        if positive.size:
            ax.set_ylim(max(positive.min(), positive.max() * 1e-7), positive.max() * 3)
        for i, (name, fm) in enumerate(modes_hz.items()):
            ax.axvline(fm, color=_mode_colour(i, MODE_COLOURS), ls="--", lw=1, label=f"FMM {name} {fm:.4f} Hz")
        ax.set_xlim(0, f_max_hz)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("|wx| amplitude [rad/s]")
        ax.set_title(f"{title}: {label}")
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def sail_mesh(positions_m: np.ndarray, triangles: np.ndarray, title: str, snapshots: Sequence[str] = ()):
    """The sail mesh: plan view and out-of-plane deflection, coloured by z [m]."""
    frames = positions_m if positions_m.ndim == 3 else positions_m[None]
    labels = list(snapshots) or [f"snapshot {i}" for i in range(len(frames))]
    fig, axes = plt.subplots(1, len(frames), figsize=(4.2 * len(frames), 4.2), squeeze=False)
    zmax = max(float(np.abs(p[:, 2]).max()) for p in frames) or 1.0
    # One scale for every snapshot, so that the sail's spreading is seen as it is.
    half = 1.05 * max(float(np.abs(p[:, :2]).max()) for p in frames)
    for ax, p, label in zip(axes[0], frames, labels):
        tpc = ax.tripcolor(p[:, 0], p[:, 1], triangles, p[:, 2], cmap="coolwarm", vmin=-zmax, vmax=zmax,
                           shading="gouraud")
        ax.triplot(p[:, 0], p[:, 1], triangles, lw=0.15, color="k", alpha=0.4)
        ax.set_aspect("equal")
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_xlabel("x [m] (inertial)")
        ax.set_ylabel("y [m]")
        ax.set_title(label, fontsize=9)
    fig.colorbar(tpc, ax=axes[0].tolist(), label="out-of-plane z [m]", shrink=0.8)
    fig.suptitle(title)
    return fig


def _mode_colour(index: int, palette: Sequence[str]) -> str:
    """The colour of a model's ``index``-th mode."""
    return palette[index] if index < len(palette) else OTHER_MODE_COLOUR


def mode_diagram(rows: Sequence[Mapping], nsc: float, i1_over_ix: float, source: str,
                 printed: Sequence[tuple[str, Sequence[str]]] = ()):
    """The FMM's modes [f / f_spin] against I2/I1 (rows of a mode sweep), published values as crosses.

    printed: (I2/I1, (one value per mode)) as printed in a publication (e.g. the paper's Table 2).
    """
    q = np.array([r["i2_over_i1"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for name in fmm.MODE_NAMES:
        key = fmmtables.sweep_column(name, "over_fspin")
        y = np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)
        ax.plot(q, y, label=f"{name} (nutation)" if name == fmm.NUTATION else name)
    for qs, row in printed:
        ax.plot([float(qs)] * len(row), [float(v) for v in row], "kx", ms=6)
    if printed:
        ax.plot([], [], "kx", label="published (Table 2)")
    ax.set_yscale("log")
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("I2 / I1 (dimensionless)")
    ax.set_ylabel("mode frequency / spin rate, f / f_spin (dimensionless)")
    ax.set_title(f"FMM modes, Nsc = {nsc:.4g}, I1/Ix = {i1_over_ix:.4g} ({source})", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def sweep_modes(frame, keys: Sequence[str], name: str, mode_names: Sequence[str]):
    """A sweep's measured MPM modes (dots), linear MPM lines (squares) and FMM modes (lines) [f / f_spin]
    against each varied key.

    mode_names: the modes' column keys (``fmm_KEY``, ``mpm_KEY``), as the sweep writes them.
    """
    done = frame[frame["status"] == "done"]
    fig, axes = plt.subplots(1, len(keys), figsize=(5.5 * len(keys), 4.2), squeeze=False)
    colors = {m: _mode_colour(i, SWEEP_COLOURS) for i, m in enumerate(mode_names)}
    for ax, key in zip(axes[0], keys):
        others = [k for k in keys if k != key]
        groups = done.groupby(others, dropna=False) if others else [((), done)]
        for _, g in groups:
            g = g.sort_values(key)
            for m in mode_names:
                if f"fmm_{m}" in g and g[f"fmm_{m}"].notna().any():
                    ax.plot(g[key], g[f"fmm_{m}"], "-", color=colors[m], lw=1.2, alpha=0.8)
                if f"mpm_{m}" in g and g[f"mpm_{m}"].notna().any():
                    ax.plot(g[key], g[f"mpm_{m}"], "o", color=colors[m], ms=5)
                if f"linear_{m}" in g and g[f"linear_{m}"].notna().any():
                    ax.plot(g[key], g[f"linear_{m}"], "s", mfc="none", color=colors[m], ms=5)
        kinds = [label for column, label in (("mpm", "MPM peak (o)"), ("linear", "linear MPM (squares)"),
                                             ("fmm", "FMM (line)"))
                 if any(f"{column}_{m}" in done for m in mode_names)]
        for m in mode_names:
            ax.plot([], [], "-o", color=colors[m], label=f"{m.upper()}: " + ", ".join(kinds))
        ax.set_xlabel(key)
        ax.set_ylabel("peak frequency / spin rate [1]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    failed = int((frame["status"] != "done").sum())
    fig.suptitle(f"sweep {name}: {len(done)} runs" + (f" ({failed} failed, not shown)" if failed else ""))
    fig.tight_layout()
    return fig


def source_label(meta: dict) -> str:
    """The label of a product's data in a figure: its source in words (spinsail.ingest.canonical.source_label)."""
    return canonical_label(meta.get("source"))


def event_figures(title: str, telemetry: Sequence[Path], spectrum_files: Sequence[Path], modes: dict[str, float],
                  rates_png: Path, spectra_png: Path, event_t_s: float | None = None,
                  f_max_hz: float = 0.5) -> tuple[Path, Path]:
    """Body rates through an event and the wx spectra with the model's modes marked (two PNGs)."""
    series = []
    for path in telemetry:
        frame, meta = read_telemetry(path)
        series.append((source_label(meta), frame["t"].to_numpy(), frame["wx"].to_numpy(), frame["wy"].to_numpy(),
                       frame["wz"].to_numpy()))
    save(body_rates(series, title, event_t_s), rates_png)
    spec_series, spin = [], None
    for path in spectrum_files:
        frame, meta = read_spectrum(path)
        if "amp_wx" not in frame:
            raise InputError(f"{path}: no amp_wx column; make an amplitude spectrum with spinsail spectrum")
        spin = spin or meta.get("spin_rate_hz")
        spec_series.append((f"{source_label(meta)}, spin {meta.get('spin_rate_hz', math.nan):.4f} Hz",
                            frame["f_hz"].to_numpy(), frame["amp_wx"].to_numpy()))
    if spin is None:
        raise InputError(f"{spectrum_files[0]}: no spin_rate_hz in its metadata; rerun spinsail spectrum")
    save(spectra(spec_series, {n: b * spin for n, b in modes.items()}, title, f_max_hz), spectra_png)
    return rates_png, spectra_png


def mesh_figure(snapshots: Path, dest: Path, title: str, count: int = 4) -> Path:
    """The sail mesh at a few instants of an MPM run (its snapshots file)."""
    if not Path(snapshots).is_file():
        if Path(snapshots).exists():
            input_file(snapshots, "product")  # says what it is instead (a folder, a pipe, a device)
        raise InputError(f"{snapshots}: no such snapshot file; spinsail mpm run writes one beside its output")
    try:
        data = np.load(snapshots)
        t, x, tri = data["t"], data["x"], data["triangles"]  # s, m (inertial), node indices
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{snapshots}: not an MPM snapshot file ({type(exc).__name__}: {exc})") from None
    guards.snapshot_arrays(t, x, tri, snapshots)
    pick = np.unique(np.linspace(0, len(t) - 1, min(count, len(t))).round().astype(int))
    # Plot in the body's spin plane: remove each snapshot's mean offset along z.
    frames = x[pick] - x[pick].mean(axis=1, keepdims=True) * np.array([0.0, 0.0, 1.0])
    return save(sail_mesh(frames, tri, title, [f"t = {t[i]:.0f} s" for i in pick]), dest)
