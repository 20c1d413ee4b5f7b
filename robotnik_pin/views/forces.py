"""A run's forces as files: the streamed table ``<stem>_forces.csv`` (and ``.parquet``), its
figure ``<stem>_forces.png`` and the feasibility summary (docs/dynamics.md §3).

:class:`ForcesSink` computes the forces of each chunk of a run as it is solved
(:class:`~robotnik_pin.core.dynamics.ContactDynamics`), appends them to the table, merges the
infeasible instants into intervals and keeps a decimated copy for :func:`forces_figure`: memory
stays bounded on a run of hours. :func:`write_forces` writes a table already in memory.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import IO, Any

import numpy as np

from robotnik_pin.core.dynamics import (
    FORCE_TABLE_COLUMNS,
    ContactDynamics,
    EventLog,
    FeasibilityEvent,
    ForceTable,
    check_state,
    check_values,
)
from robotnik_pin.core.trajectory import DEFAULT_PLOT_POINTS, Trajectory
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.io import atomic_path

__all__ = ["ForcesSink", "feasibility_lines", "forces_figure", "write_forces"]

_ROW = ",".join(["%.17g"] * len(FORCE_TABLE_COLUMNS)) + "\n"
_WHEELS = (6, 7, 8, 9)
_NAMES = {6: "6 rear-right", 7: "7 front-right", 8: "8 rear-left", 9: "9 front-left"}


def _rows(ft: ForceTable) -> str:
    return "".join(_ROW % tuple(r) for r in ft.array().tolist())


class ForcesSink:
    """Sink writing the forces of a run as it is solved.

    Args:
        robot: The robot of the run; terrain: its ground (default flat).
        path: ``<stem>_forces.csv`` (``None``: no table).
        parquet: ``<stem>_forces.parquet`` (``None``: none; needs pyarrow).
        figure: ``<stem>_forces.png``, drawn by :meth:`finish` (``None``: none).
        title: The figure's title.
        plot_points: Instants of the decimated copy for the figure.
    """

    def __init__(self, robot: RobotModel, terrain: Terrain | None = None, *,
                 path: str | Path | None = None, parquet: str | Path | None = None,
                 figure: str | Path | None = None, title: str = "forces",
                 plot_points: int = DEFAULT_PLOT_POINTS) -> None:
        self.robot, self.terrain = robot, terrain
        self.dynamics = ContactDynamics(robot, terrain)
        self.path = None if path is None else Path(path)
        self.parquet = None if parquet is None else Path(parquet)
        self.figure = None if figure is None else Path(figure)
        self.title = title
        self.plot_points = plot_points
        self._fh: IO[str] | None = None
        self._writer: Any = None
        self._stride = 1
        self._kept: list[ForceTable] = []
        self._last: ForceTable | None = None
        self.log = EventLog(self.dynamics.torque_limit)
        self._peaks = np.zeros(3)

    def open(self, times: np.ndarray, name: str) -> None:
        """Start the table (its header)."""
        self._stride = max(1, math.ceil(times.size / max(1, self.plot_points)))
        if self.path is not None:
            self._fh = open(self.path, "w", newline="", encoding="utf-8")
            self._fh.write(",".join(FORCE_TABLE_COLUMNS) + "\n")
        self._kept, self._last = [], None
        self.log = EventLog(self.dynamics.torque_limit)
        self._peaks[:] = 0.0

    def write(self, start: int, chunk: Trajectory) -> None:
        """The forces of the chunk's instants: appended, checked, decimated."""
        check_state(chunk, self.robot)
        ft = self.dynamics.evaluate(chunk.t, chunk.q, chunk.v, chunk.a)
        if self._fh is not None:
            self._fh.write(_rows(ft))
        if self.parquet is not None:
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.Table.from_pandas(ft.to_frame(), preserve_index=False)
            if self._writer is None:
                self._writer = pq.ParquetWriter(self.parquet, table.schema)
            self._writer.write_table(table)
        self.log.add(start, ft.t, ft.flags, check_values(ft))
        self._peaks = np.maximum(self._peaks, (float(np.abs(ft.torque).max()),
                                               float(np.abs(ft.power.sum(axis=1)).max()),
                                               float(ft.normal.max())))
        keep = ((start + np.arange(ft.t.size)) % self._stride) == 0
        self._kept.append(ft.take(keep))
        self._last = ft.take(np.arange(ft.t.size) == ft.t.size - 1)

    def close(self) -> None:
        """Close the files."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def decimated(self) -> ForceTable:
        """The kept instants (and the last)."""
        parts = [p for p in self._kept if p.t.size]
        if self._last is not None and (not parts or parts[-1].t[-1] != self._last.t[-1]):
            parts.append(self._last)
        return ForceTable.concatenate(parts)

    def events(self) -> list[FeasibilityEvent]:
        """The run's infeasible intervals (after the run)."""
        return self.log.close()

    def finish(self) -> None:
        """Draw the figure (after a run that succeeded)."""
        if self.figure is not None:
            from robotnik_pin.views.plots import save_figure

            save_figure(forces_figure(self.decimated(), self.title, self.events()), self.figure)

    def summary_lines(self) -> list[str]:
        """What ``--forces`` prints: the peaks and the infeasible intervals."""
        peak_torque, peak_power, peak_load = self._peaks.tolist()
        d = self.dynamics
        head = (f"forces ({d.drive} drive, μ = {d.mu:g}, motor limit {d.torque_limit:g} N·m): "
                f"peak wheel torque {peak_torque:.4g} N·m, peak drive power {peak_power:.4g} W, "
                f"largest normal force {peak_load:.4g} N")
        return [head, *feasibility_lines(self.events())]


def feasibility_lines(events: list[FeasibilityEvent]) -> list[str]:
    """The infeasible intervals, one line each (or one line saying there are none)."""
    if not events:
        return ["  feasible at every instant: no lift-off, within μλ, within the motors' limit"]
    return [f"  NOT feasible at {sum(e.samples for e in events)} wheel-instants:",
            *(e.line() for e in events)]


def write_forces(ft: ForceTable, path: str | Path) -> Path:
    """Write a force table as CSV (the columns and format of ``<stem>_forces.csv``), atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        fh.write(",".join(FORCE_TABLE_COLUMNS) + "\n")
        fh.write(_rows(ft))
    return Path(path)


def forces_figure(ft: ForceTable, title: str, events: list[FeasibilityEvent] | None = None):
    """Six panels over time: normal forces, tangential forces, driving torques (with the motor
    limit), friction use (with 1), spring torques and the closure wrench, drive power; the infeasible
    intervals shaded."""
    import matplotlib.pyplot as plt

    import robotnik_pin.views.plots  # noqa: F401  (the Agg backend)

    fig, axes = plt.subplots(3, 2, figsize=(15, 11), constrained_layout=True, sharex=True)
    t = ft.t
    colors = dict(zip(_WHEELS, ("tab:blue", "tab:orange", "tab:green", "tab:red"), strict=True))
    ax = axes[0, 0]
    for i, w in enumerate(_WHEELS):
        ax.plot(t, ft.normal[:, i], color=colors[w], label=f"wheel {_NAMES[w]}")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_ylabel("normal force λ (N)")
    ax.set_title("normal forces")
    ax.legend(loc="best", fontsize=8)
    ax = axes[0, 1]
    for i, w in enumerate(_WHEELS):
        ax.plot(t, ft.longitudinal[:, i], color=colors[w], label=f"F{w} longitudinal")
        ax.plot(t, ft.lateral[:, i], color=colors[w], ls="--", label=f"L{w} lateral")
    ax.set_ylabel("tangential force (N)")
    ax.set_title("tangential forces in the surface's frame (solid: forward, dashed: left)")
    ax.legend(loc="best", fontsize=7, ncol=2)
    ax = axes[1, 0]
    for i, w in enumerate(_WHEELS):
        if np.any(ft.torque[:, i]):
            ax.plot(t, ft.torque[:, i], color=colors[w], label=f"wheel {_NAMES[w]}")
    top = float(np.abs(ft.torque).max()) if ft.torque.size else 0.0
    if top > 0.5 * ft.torque_limit:
        for s in (1, -1):
            ax.axhline(s * ft.torque_limit, color="black", ls=":", lw=1.0)
    ax.set_ylabel("driving torque (N·m)")
    ax.set_title(f"driving torques ({ft.drive} drive; motor limit ±{ft.torque_limit:g} N·m"
                 f"{'' if top > 0.5 * ft.torque_limit else ', off the scale'})")
    ax.legend(loc="best", fontsize=8)
    ax = axes[1, 1]
    for i, w in enumerate(_WHEELS):
        use = np.where(np.isfinite(ft.friction_use[:, i]), ft.friction_use[:, i], np.nan)
        ax.plot(t, use, color=colors[w], label=f"wheel {_NAMES[w]}")
    ax.axhline(1.0, color="black", ls=":", lw=1.0)
    ax.set_ylabel("|(F, L)| / (μλ)")
    ax.set_title("friction use (above 1: beyond Coulomb's cone)")
    ax.legend(loc="best", fontsize=8)
    ax = axes[2, 0]
    for i, j in enumerate((2, 3, 4, 5)):
        ax.plot(t, ft.spring_torque[:, i], color=colors[_WHEELS[i]],
                label=f"rocker {j} (wheel {_WHEELS[i]})")
    ax.set_ylabel("spring + damper torque (N·m)")
    ax.set_title("torques of the springs and dampers on the rockers")
    ax.legend(loc="best", fontsize=8)
    twin = ax.twinx()
    twin.plot(t, ft.closure[:, 0], color="black", ls="--", lw=1.0, label="closure force (N)")
    twin.plot(t, ft.closure[:, 1], color="grey", ls=":", lw=1.2, label="closure roll moment (N·m)")
    twin.plot(t, ft.closure[:, 2], color="grey", ls="-.", lw=1.0,
              label="closure pitch moment (N·m)")
    twin.set_ylabel("closure wrench on the chassis")
    twin.legend(loc="lower right", fontsize=7)
    ax = axes[2, 1]
    ax.plot(t, ft.power.sum(axis=1), color="black", label="drive")
    for i, w in enumerate(_WHEELS):
        if np.any(ft.power[:, i]):
            ax.plot(t, ft.power[:, i], color=colors[w], lw=0.9, label=f"wheel {w}")
    ax.set_ylabel("mechanical power (W)")
    ax.set_title("motor power τ·ω")
    ax.legend(loc="best", fontsize=8)
    for a in axes.ravel():
        a.grid(True, alpha=0.3)
        for e in events or []:
            a.axvspan(e.t_start, max(e.t_end, e.t_start + 1e-9), color="red", alpha=0.08)
    for a in axes[-1]:
        a.set_xlabel("t (s)")
    shaded = " (red: instants that are not feasible)" if events else ""
    fig.suptitle(title + shaded)
    return fig
