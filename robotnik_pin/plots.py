"""Matplotlib figures laid out like the paper's (Figs. 11, 12, 14): one plotting code path.

The CLI and the notebooks both call :func:`case_figure`; the report pages embed the PNGs the CLI
writes, so a figure in a report is the figure of the CLI.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from .io import atomic_path
from .trajectory import Trajectory

__all__ = ["case_figure", "path_figure", "save_figure"]

_WHEELS = ((6, "wheel 6 (rear-right)"), (8, "wheel 8 (rear-left)"))
_ROD = (("x", "X"), ("y", "Y"), ("z", "Z"))


def _readable_limits(ax) -> None:
    """Show a flat line as flat: round-off noise (span < 1e-9) must not fill the axis."""
    lo, hi = ax.dataLim.intervaly
    if hi - lo < 1e-9 * max(1.0, abs(lo), abs(hi)):
        mid = 0.5 * (lo + hi)
        half = max(1.0, 0.1 * abs(mid))
        ax.set_ylim(mid - half, mid + half)


def case_figure(traj: Trajectory, title: str | None = None, panel: str = "") -> Figure:
    """The paper's six graphs: wheel angle, angular velocity, angular acceleration of the rear
    wheels (1–3), then rod 1's position, velocity and acceleration (4–6).

    Args:
        traj: A solved trajectory.
        title: Figure title; defaults to the trajectory's name.
        panel: Letter of the panel labels, as the paper's a1–a6 for case A.
    """
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    t = traj.t
    for ax, (prefix, label, unit) in zip(
        axes[0],
        (("", "rotated angle θ", "rad"), ("d", "angular velocity θ̇", "rad/s"),
         ("dd", "angular acceleration θ̈", "rad/s²")), strict=True,
    ):
        for i, name in _WHEELS:
            ax.plot(t, traj.column(f"{prefix}theta_{i}"), label=name,
                    linestyle="-" if i == 6 else "--")
        ax.set_title(f"Rear wheels: {label}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{label} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    for ax, (prefix, label, unit) in zip(
        axes[1], (("", "position", "m"), ("d", "velocity", "m/s"),
                  ("dd", "acceleration", "m/s²")), strict=True,
    ):
        for c, name in _ROD:
            ax.plot(t, traj.column(f"{prefix}{c}_1"), label=f"{name}₁")
        ax.set_title(f"Rod 1 (chassis CM): {label}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{label} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    for k, ax in enumerate(axes.flat):
        _readable_limits(ax)
        if panel:
            ax.text(0.01, 0.98, f"{panel}{k + 1})", transform=ax.transAxes, va="top",
                    fontsize="small", color="0.4")
    fig.suptitle(title or traj.name)
    return fig


def path_figure(traj: Trajectory, path_xy=None, title: str | None = None) -> Figure:
    """The path seen from above (the paper's Fig. 15), coloured by path section.

    Args:
        traj: A solved trajectory (its ``sections`` colour rod 1's track).
        path_xy: Optional (M, 2) requested path of G, drawn thin and black.
        title: Figure title.
    """
    fig, ax = plt.subplots(figsize=(8, 7), constrained_layout=True)
    x, y = traj.column("x_1"), traj.column("y_1")
    if path_xy is not None:
        ax.plot(path_xy[:, 0], path_xy[:, 1], color="k", lw=0.8, label="requested path (G)")
    cmap = plt.get_cmap("tab10")
    for sec in sorted(set(int(s) for s in traj.sections)):
        mask = traj.sections == sec
        modes = sorted(set(traj.modes[mask]))
        ax.plot(x[mask], y[mask], color=cmap(sec % 10), lw=2.5,
                label=f"section {sec} ({', '.join(modes)})")
    for i, style in ((10, ":"), (12, ":")):
        ax.plot(traj.column(f"x_{i}"), traj.column(f"y_{i}"), style, color="0.5", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(title or f"{traj.name}: trajectory seen from above")
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG atomically and close it."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return Path(path)
