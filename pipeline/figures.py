"""Figures like the paper's Figs. 7, 8, 14 and 15, the mode diagram and the sail mesh.

Each function takes arrays and returns a matplotlib Figure; `save` writes it
atomically as PNG. Nothing here reads a file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spinsail.core.atomic import atomic_path  # noqa: E402

RAD_TO_DEG = 180.0 / np.pi
MODE_COLOURS = {"B0": "tab:red", "B1": "tab:green", "B2": "tab:purple"}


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
        for name, fm in modes_hz.items():
            ax.axvline(fm, color=MODE_COLOURS.get(name, "tab:blue"), ls="--", lw=1, label=f"FMM {name} {fm:.4f} Hz")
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
