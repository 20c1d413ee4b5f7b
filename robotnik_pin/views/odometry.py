"""A run's pose error against a log's ground truth (docs/slip.md, "Odometry").

``robotnik-pin drive LOG.csv`` on an odometry log with ground truth (``x_1``, ``y_1``,
``phi_1``: the chassis CM's position and yaw) compares the solved chassis with it at every
true sample: the run's CM position and yaw (the table's point 1) are interpolated at the log's
times by cubic Hermite interpolation of the solved positions and their rates (an error of
O(Δt⁴): far below any odometry error), and

    e_x = x_true − x̂,  e_y = y_true − ŷ,  e_p = |(e_x, e_y)|,  e_φ = φ_true − φ̂,

the yaw error continuous over the run (both yaws unwrapped sample to sample, the first error
wrapped to (−π, π]), so that an odometry that drifts by a turn says so.

The final position error is reported as a percentage of the true path's length up to that
sample. :class:`OdometryErrorSink` does this chunk by chunk as the run is solved and streams the
table (``<stem>_odometry.csv``), so the memory stays bounded on a log of hours; it keeps a
decimated copy for :func:`odometry_figure`. :func:`pose_errors` applies it to a trajectory in
memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np

from robotnik_pin.core.trajectory import DEFAULT_PLOT_POINTS, Trajectory
from robotnik_pin.exceptions import RobotnikError
from robotnik_pin.util.rotations import wrap_to_pi

__all__ = ["ODOMETRY_TABLE_COLUMNS", "OdometryErrorSink", "OdometryErrors", "odometry_figure",
           "pose_errors"]

#: The columns of ``<stem>_odometry.csv``.
ODOMETRY_TABLE_COLUMNS = ("t", "x_true", "y_true", "phi_true", "x_est", "y_est", "phi_est",
                          "position_error", "yaw_error", "distance")
_PHI = 3  # the yaw's coordinate index in the table


@dataclass(frozen=True)
class OdometryErrors:
    """The summary of a run against a log's truth.

    Attributes:
        samples: True samples compared (those within the run's time span).
        distance: Length of the true path over them (m).
        final_position: Position error at the last of them (m); final_percent: the same as a
            percentage of ``distance``; final_yaw: yaw error there (rad).
        rms_position (m), max_position (m), rms_yaw (rad), max_yaw (rad, absolute).
        t_end: Time of the last sample compared (s).
    """

    samples: int
    distance: float
    final_position: float
    final_percent: float
    final_yaw: float
    rms_position: float
    max_position: float
    rms_yaw: float
    max_yaw: float
    t_end: float

    def lines(self) -> list[str]:
        """The summary as printed by ``drive``."""
        return [f"odometry against the log's truth ({self.samples} samples, "
                f"{self.distance:.4g} m driven):",
                f"  final position error {self.final_position:.4g} m = "
                f"{self.final_percent:.3g} % of the distance; final yaw error "
                f"{math.degrees(self.final_yaw):.3g}°",
                f"  RMS position error {self.rms_position:.4g} m (max {self.max_position:.4g} m), "
                f"RMS yaw error {math.degrees(self.rms_yaw):.3g}° "
                f"(max {math.degrees(self.max_yaw):.3g}°)"]


def _hermite(t: np.ndarray, ta: np.ndarray, tb: np.ndarray, pa: np.ndarray, pb: np.ndarray,
             ma: np.ndarray, mb: np.ndarray) -> np.ndarray:
    """The cubic Hermite interpolant of (p, ṗ) at ta and tb, at t (rows; p (n, k))."""
    h = (tb - ta)[:, None]
    s = ((t - ta) / (tb - ta))[:, None]
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * pa + (s3 - 2 * s2 + s) * h * ma
            + (-2 * s3 + 3 * s2) * pb + (s3 - s2) * h * mb)


class OdometryErrorSink:
    """Sink comparing a run with ground truth as it is solved (module docstring).

    Args:
        t: The log's times (n,), increasing (s).
        truth: (n, 3) the chassis CM's true x, y (m) and yaw (rad) at them.
        path: ``<stem>_odometry.csv`` (written on ``open``; ``None``: no file).
        figure: ``<stem>_odometry.png``, drawn by :meth:`finish` (``None``: no figure).
        title: The figure's title.
        plot_points: Samples of the decimated copy for the figure.
    """

    def __init__(self, t: np.ndarray, truth: np.ndarray, path: str | Path | None = None, *,
                 figure: str | Path | None = None, title: str = "odometry",
                 plot_points: int = DEFAULT_PLOT_POINTS) -> None:
        self.figure = None if figure is None else Path(figure)
        self.title = title
        self.t = np.asarray(t, dtype=float)
        self.truth = np.asarray(truth, dtype=float)
        if self.truth.shape != (self.t.size, 3):
            raise RobotnikError(f"truth must be (n, 3) for n = {self.t.size} times, got "
                                f"{self.truth.shape}")
        steps = np.hypot(*np.diff(self.truth[:, :2], axis=0).T)
        self.distance = np.concatenate([[0.0], np.cumsum(steps)])
        self.path = None if path is None else Path(path)
        self._stride = max(1, math.ceil(self.t.size / max(1, plot_points)))
        self._fh: IO[str] | None = None
        self._prev: np.ndarray | None = None  # the previous chunk's last row (t, p(3), ṗ(3))
        self._next = 0  # the next true sample to compare
        self._kept: list[np.ndarray] = []
        self._last: np.ndarray | None = None
        self._sums = np.zeros(2)
        self._max = np.zeros(2)
        self._count = 0
        self._yaws: tuple[float, float] | None = None  # the last unwrapped true and est yaws

    def open(self, times: np.ndarray, name: str) -> None:
        """Start the table (its header)."""
        if self.path is not None:
            self._fh = open(self.path, "w", newline="", encoding="utf-8")
            self._fh.write(",".join(ODOMETRY_TABLE_COLUMNS) + "\n")
        self._prev, self._next, self._kept, self._last = None, 0, [], None
        self._sums[:], self._max[:], self._count = 0.0, 0.0, 0
        self._yaws = None

    def write(self, start: int, chunk: Trajectory) -> None:
        """Compare the true samples within the chunk's times (and the gap from the previous)."""
        pos = chunk.table[:, 0, 0][:, [0, 1, _PHI]]
        vel = chunk.table[:, 1, 0][:, [0, 1, _PHI]]
        rows = np.column_stack([chunk.t, pos, vel])
        if self._prev is not None:
            rows = np.vstack([self._prev, rows])
        self._prev = rows[-1].copy()
        t = rows[:, 0]
        lo = self._next
        hi = int(np.searchsorted(self.t, t[-1] * (1 + 1e-12) + 1e-12, side="right"))
        lo = max(lo, int(np.searchsorted(self.t, t[0] - 1e-12 * max(1.0, abs(t[0])),
                                         side="left")))
        if hi <= lo:
            return
        tt = self.t[lo:hi]
        j = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, max(t.size - 2, 0))
        if t.size == 1:
            est = np.repeat(rows[:, 1:4], tt.size, axis=0)
        else:
            pa, pb = rows[j, 1:4].copy(), rows[j + 1, 1:4].copy()
            pb[:, 2] = pa[:, 2] + wrap_to_pi(pb[:, 2] - pa[:, 2])  # the yaw continuous
            est = _hermite(tt, t[j], t[j + 1], pa, pb, rows[j, 4:7], rows[j + 1, 4:7])
        true = self.truth[lo:hi]
        ep = np.hypot(true[:, 0] - est[:, 0], true[:, 1] - est[:, 1])
        ey = self._yaw_error(true[:, 2], est[:, 2])
        out = np.column_stack([tt, true, est[:, :2], wrap_to_pi(est[:, 2]), ep, ey,
                               self.distance[lo:hi]])
        if self._fh is not None:
            self._fh.write("".join(",".join(f"{v:.17g}" for v in r) + "\n"
                                   for r in out.tolist()))
        self._sums += (float(ep @ ep), float(ey @ ey))
        self._max = np.maximum(self._max, (float(ep.max()), float(np.abs(ey).max())))
        keep = (np.arange(lo, hi) % self._stride) == 0
        self._kept.append(out[keep])
        self._last = out[-1].copy()
        self._next = hi
        self._count += hi - lo

    def _yaw_error(self, true: np.ndarray, est: np.ndarray) -> np.ndarray:
        """φ_true − φ̂, continuous over the run (both yaws unwrapped sample to sample; the first
        error wrapped to (−π, π]): an odometry that drifts by a turn and more says so."""
        if self._yaws is None:
            first = float(wrap_to_pi(true[0] - est[0]))
            self._yaws = (float(true[0]), float(true[0]) - first)
        prev = np.array(self._yaws)
        both = np.unwrap(np.vstack([prev, np.column_stack([true, est])]), axis=0)[1:]
        self._yaws = (float(both[-1, 0]), float(both[-1, 1]))
        return both[:, 0] - both[:, 1]

    def close(self) -> None:
        """Close the table."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def finish(self) -> None:
        """Draw the figure (after a run that succeeded)."""
        if self.figure is not None:
            from robotnik_pin.views.plots import save_figure

            save_figure(odometry_figure(self.decimated(), self.summary(), self.title),
                        self.figure)

    def summary(self) -> OdometryErrors:
        """The errors of the samples compared.

        Raises:
            RobotnikError: no true sample lies within the run's times.
        """
        if self._last is None:
            raise RobotnikError("no ground-truth sample lies within the run's times")
        n = self._count
        last = self._last
        dist = float(last[9])
        return OdometryErrors(
            samples=n, distance=dist, final_position=float(last[7]),
            final_percent=100.0 * float(last[7]) / dist if dist > 0 else math.inf,
            final_yaw=float(last[8]), rms_position=math.sqrt(self._sums[0] / n),
            max_position=float(self._max[0]), rms_yaw=math.sqrt(self._sums[1] / n),
            max_yaw=float(self._max[1]), t_end=float(last[0]))

    def decimated(self) -> np.ndarray:
        """(m, 10) every stride-th compared sample and the last (the table's columns)."""
        parts = [k for k in self._kept if k.size]
        if self._last is not None and not (parts and np.array_equal(parts[-1][-1], self._last)):
            parts.append(self._last[None])
        return np.vstack(parts) if parts else np.zeros((0, len(ODOMETRY_TABLE_COLUMNS)))


def pose_errors(traj: Trajectory, t: np.ndarray, truth: np.ndarray
                ) -> tuple[OdometryErrors, np.ndarray]:
    """A solved trajectory in memory against ground truth: the summary and the table (n, 10)
    (:data:`ODOMETRY_TABLE_COLUMNS`) of the true samples within its times."""
    sink = OdometryErrorSink(t, truth, plot_points=max(1, np.asarray(t).size))
    sink.open(traj.t, traj.name)
    sink.write(0, traj)
    sink.close()
    return sink.summary(), sink.decimated()


def odometry_figure(table: np.ndarray, errors: OdometryErrors, title: str):
    """The estimated and true paths from above, and the position and yaw errors over time."""
    import matplotlib.pyplot as plt

    import robotnik_pin.views.plots  # noqa: F401  (the Agg backend)

    fig, axes = plt.subplots(1, 3, figsize=(16, 5), constrained_layout=True,
                             gridspec_kw={"width_ratios": [1.3, 1, 1]})
    ax = axes[0]
    ax.plot(table[:, 1], table[:, 2], color="black", lw=2.0, label="true (log)")
    ax.plot(table[:, 4], table[:, 5], color="tab:red", lw=1.3, ls="--", label="estimated")
    ax.plot(table[0, 1], table[0, 2], "o", color="black", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("paths of the chassis CM, from above")
    ax.legend(loc="best")
    axes[1].plot(table[:, 0], table[:, 7], color="tab:red")
    axes[1].set_xlabel("t (s)")
    axes[1].set_ylabel("position error (m)")
    axes[1].set_title(f"final {errors.final_position:.3g} m = {errors.final_percent:.3g} % "
                      f"of {errors.distance:.3g} m")
    axes[2].plot(table[:, 0], np.degrees(table[:, 8]), color="tab:blue")
    axes[2].set_xlabel("t (s)")
    axes[2].set_ylabel("yaw error (°)")
    axes[2].set_title(f"final {math.degrees(errors.final_yaw):.3g}°")
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.suptitle(title)
    return fig
