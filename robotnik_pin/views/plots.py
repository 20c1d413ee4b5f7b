"""Matplotlib figures laid out like the paper's (Figs. 11, 12, 14): one plotting code path.

The CLI and the notebooks both call :func:`case_figure`; the report pages embed the PNGs the CLI
writes, so a figure in a report is the figure of the CLI.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from robotnik_pin.core.trajectory import Trajectory
from robotnik_pin.motion.scenario import PlanView
from robotnik_pin.util.io import atomic_path

__all__ = ["case_figure", "closure_figure", "path_figure", "save_figure", "section_labels",
           "suspension_figure"]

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


_CORNERS = ((2, 6, 10, "rear-right"), (3, 7, 11, "front-right"), (4, 8, 12, "rear-left"),
            (5, 9, 13, "front-left"))  # rocker, wheel, contact point


def suspension_figure(traj: Trajectory, rocker_angles: np.ndarray,
                      title: str | None = None) -> Figure:
    """The sprung suspension along a run: the chassis' roll and pitch, the rocker joint angles,
    the normal forces and the longitudinal and lateral forces of the four contacts.

    Args:
        traj: A solved trajectory of the springs closure (its force columns ``fz_10`` …).
        rocker_angles: (N, 4) the rocker joint angles α of rockers 2–5 (rad), e.g.
            ``traj.q[:, [c.rocker_q for c in robot.corners]]``.
        title: Figure title; defaults to the trajectory's name.
    """
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), constrained_layout=True)
    t = traj.t
    ax = axes[0, 0]
    ax.plot(t, np.degrees(traj.column("psi_1")), label="roll ψ₁ (left side up > 0)")
    ax.plot(t, np.degrees(traj.column("theta_1")), label="pitch θ₁ (nose up < 0)")
    ax.set_title("Chassis: roll and pitch")
    ax.set_ylabel("angle (°)")
    ax = axes[0, 1]
    for k, (r, _, _, name) in enumerate(_CORNERS):
        ax.plot(t, np.degrees(rocker_angles[:, k]), label=f"rocker {r} ({name})")
    ax.set_title("Rocker joint angles α (0 at the rest geometry)")
    ax.set_ylabel("angle (°)")
    ax = axes[1, 0]
    for _, w, c, name in _CORNERS:
        ax.plot(t, traj.column(f"fz_{c}"), label=f"wheel {w} ({name})")
    ax.set_title("Normal forces λ")
    ax.set_ylabel("force (N)")
    ax = axes[1, 1]
    for _, w, c, _ in _CORNERS:
        ax.plot(t, traj.column(f"fx_{c}"), label=f"longitudinal, wheel {w}")
    for _, w, c, _ in _CORNERS:
        ax.plot(t, traj.column(f"fy_{c}"), linestyle="--", label=f"lateral, wheel {w}")
    ax.set_title("Tangential forces (longitudinal: driven wheels 6, 8 only)")
    ax.set_ylabel("force (N)")
    for ax in axes.flat:
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
        _readable_limits(ax)
    fig.suptitle(title or traj.name)
    return fig


def closure_figure(runs: dict[str, Trajectory], title: str) -> Figure:
    """The chassis' roll, pitch and height of the same motion under different closures (e.g. the
    paper's gains and the springs), overlaid."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
    for label, traj in runs.items():
        axes[0].plot(traj.t, np.degrees(traj.column("psi_1")), label=label)
        axes[1].plot(traj.t, np.degrees(traj.column("theta_1")), label=label)
        axes[2].plot(traj.t, 1e3 * traj.column("z_1"), label=label)
    for ax, name in zip(axes, ("roll ψ₁ (°)", "pitch θ₁ (°)", "CM height z₁ (mm)"),
                        strict=True):
        ax.set_title(name)
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        _readable_limits(ax)
    fig.suptitle(title)
    return fig


#: Margin around the drawn data of a path figure: this share of the larger span, at least
#: :data:`PATH_MIN_MARGIN`.
PATH_MARGIN = 0.04
PATH_MIN_MARGIN = 0.1  # m
PATH_MAX_HEIGHT = 8.0  # in, height of a path figure's axes at most
PATH_WIDTH = 9.0  # in, width of a path figure's axes (less when the height is capped)
_TRACKS = ((10, "tyre track, contact point 10 (rear-right)"),
           (12, "tyre track, contact point 12 (rear-left)"))


def _sections(traj: Trajectory) -> list[int]:
    """Section indices of the trajectory in driving order."""
    return list(dict.fromkeys(int(s) for s in traj.sections))


def section_labels(traj: Trajectory, plan: PlanView | None = None) -> dict[int, str]:
    """Legend text of each section of ``traj``: number from 1, kind, driving mode(s).

    The number is the 0-based section index + 1, the kind (``line``, ``arc``, ``clothoid``)
    comes from the plan view's pieces of that section (left out without a plan), and the mode
    is the driving-mode code of the trajectory in that section (several joined by ``/``, in the
    order driven). Example: ``"3 clothoid a.2.1"``.

    Args:
        traj: A solved trajectory.
        plan: The plan view of the requested path (:func:`robotnik_pin.motion.scenario.plan_view`).

    Returns:
        ``{section index: label}``.
    """
    labels = {}
    for sec in _sections(traj):
        modes = "/".join(dict.fromkeys(str(m) for m in traj.modes[traj.sections == sec]))
        kinds = "/".join(dict.fromkeys(
            p.kind for p in (plan.pieces if plan is not None else ()) if p.section == sec))
        labels[sec] = " ".join(x for x in (str(sec + 1), kinds, modes) if x)
    return labels


def _travel_direction(xy: np.ndarray, reach: float) -> np.ndarray | None:
    """First point of ``xy`` at least ``reach`` from ``xy[0]`` (the way the robot leaves)."""
    far = np.nonzero(np.linalg.norm(xy - xy[0], axis=1) >= reach)[0]
    return xy[far[0]] if far.size else None


def path_figure(traj: Trajectory, path: PlanView | np.ndarray | None = None,
                title: str | None = None) -> Figure:
    """The path seen from above (the paper's Fig. 15), coloured by path section.

    Drawn: the track of rod 1 (the chassis CM, point 1), one colour per section, labelled by
    :func:`section_labels` and numbered from 1 on the plot; the requested path of G dashed black
    on top of it; the tracks of the rear tyres' contact points (10, 12) dotted grey; the start
    (white dot, with an arrow in the direction of travel) and the end (black square); an
    arrowhead in the middle of each section. Every line has a legend entry (below the axes).
    The axes are cropped to the drawn data plus :data:`PATH_MARGIN`, with equal scales, and
    the figure's size follows the data's aspect.

    Args:
        traj: A solved trajectory (its ``sections`` and ``modes`` colour and label rod 1's
            track).
        path: The requested path: a :class:`~robotnik_pin.motion.scenario.PlanView` (then the labels
            carry the section kinds), or an (M, 2) array of positions of G (m), or ``None``.
        title: Figure title.
    """
    x, y = traj.column("x_1"), traj.column("y_1")
    plan = path if isinstance(path, PlanView) else None
    path_xy = plan.xy if plan is not None else (None if path is None else np.asarray(path, float))
    drawn = [np.column_stack([x, y])]
    drawn += [np.column_stack([traj.column(f"x_{i}"), traj.column(f"y_{i}")]) for i, _ in _TRACKS]
    if path_xy is not None:
        drawn.append(path_xy)
    pts = np.concatenate(drawn)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = max(PATH_MARGIN * float(np.max(hi - lo)), PATH_MIN_MARGIN)
    lo, hi = lo - margin, hi + margin
    span = hi - lo
    width, height = PATH_WIDTH, PATH_WIDTH * span[1] / span[0]
    if height > PATH_MAX_HEIGHT:
        width, height = PATH_MAX_HEIGHT * span[0] / span[1], PATH_MAX_HEIGHT
    sections = _sections(traj)
    legend_rows = math.ceil((len(sections) + 5) / (3 if max(width, 6.0) >= 9.0 else 2))
    fig, ax = plt.subplots(figsize=(max(width, 6.0), height + 0.9 + 0.25 * legend_rows),
                           layout="constrained")
    diag = float(np.linalg.norm(span))

    for i, label in _TRACKS:
        ax.plot(traj.column(f"x_{i}"), traj.column(f"y_{i}"), ":", color="0.55", lw=0.9,
                label=label, zorder=1)
    cmap = plt.get_cmap("tab10")
    labels = section_labels(traj, plan)
    for k, sec in enumerate(sections):
        idx = np.nonzero(traj.sections == sec)[0]
        if k + 1 < len(sections):  # join the next section's first sample: no gap in the track
            idx = np.append(idx, min(idx[-1] + 1, x.size - 1))
        color = cmap(k % 10)
        ax.plot(x[idx], y[idx], color=color, lw=2.8, solid_capstyle="butt", label=labels[sec],
                zorder=2)
        along = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x[idx]), np.diff(y[idx])))])
        m = idx[min(int(np.searchsorted(along, along[-1] / 2)), idx.size - 1)]  # half-way
        ahead = min(m + 1, x.size - 1)
        d = np.array([x[ahead] - x[m], y[ahead] - y[m]])
        if np.linalg.norm(d) > 0:
            d /= np.linalg.norm(d)
            ax.annotate("", xy=(x[m] + 0.015 * diag * d[0], y[m] + 0.015 * diag * d[1]),
                        xytext=(x[m], y[m]), zorder=3,
                        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 0,
                                    "mutation_scale": 16})
            nx, ny = -d[1], d[0]  # number on the left of the direction of travel
            ax.annotate(str(sec + 1), (x[m], y[m]),
                        xytext=(x[m] + 0.035 * diag * nx, y[m] + 0.035 * diag * ny),
                        ha="center", va="center", fontsize="small", zorder=6,
                        bbox={"boxstyle": "circle,pad=0.25", "fc": "white", "ec": color})
    if path_xy is not None:
        ax.plot(path_xy[:, 0], path_xy[:, 1], color="k", lw=1.1, ls=(0, (5, 3)),
                label="requested path of G", zorder=4)
    start = np.array([x[0], y[0]])
    ahead_pt = _travel_direction(np.column_stack([x, y]), 0.06 * diag)
    ax.plot(*start, "o", color="white", ms=10, mec="k", mew=1.5,
            label="start (arrow: direction of travel)", zorder=6)
    if ahead_pt is not None:
        d = (ahead_pt - start) / np.linalg.norm(ahead_pt - start)
        ax.annotate("", xy=tuple(start + 0.05 * diag * d), xytext=tuple(start), zorder=5,
                    arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.5,
                                "mutation_scale": 20})
    ax.plot(x[-1], y[-1], "s", color="k", ms=8, label="end", zorder=5)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or f"{traj.name}: trajectory seen from above")
    handles, texts = ax.get_legend_handles_labels()
    first = len(_TRACKS)  # sections and the requested path first, then tracks, start, end
    order = [*range(first, len(handles) - 2), *range(first), len(handles) - 2, len(handles) - 1]
    # Three columns of legend entries need about 9 inches; a narrow (tall) path gets two.
    ncols = 3 if fig.get_figwidth() >= 9.0 else 2
    fig.legend([handles[i] for i in order], [texts[i] for i in order], loc="outside lower center",
               ncols=ncols, fontsize="small", frameon=False)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG atomically and close it."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return Path(path)
