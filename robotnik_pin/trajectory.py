"""Direct kinematics along a time grid, and the results it returns.

:func:`simulate` solves, at every instant, the position problem (Newton, warm-started from the
previous configuration advanced by its velocity and acceleration), then the velocity and the
acceleration problems, and collects a :class:`Trajectory`: arrays t, q, v, a, the per-configuration
solver reports, and the paper's table of the 17 significant points.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import pandas as pd
import pinocchio as pin

from .constraints import ConstraintSet, standard_constraints
from .exceptions import GroundReachError, InputError
from .kinematics import Kinematics
from .limits import check_run_size
from .model import RobotModel
from .modes import PathMotion
from .points import COORDINATES, NUM_POINTS, point_kinematics, points_table
from .solvers import solve_acceleration, solve_position, solve_velocity

__all__ = ["Trajectory", "TrajectoryRecorder", "check_times", "csv_columns", "simulate",
           "time_grid"]

QUANTITIES = ("position", "velocity", "acceleration")
_PREFIX = {"position": "", "velocity": "d", "acceleration": "dd"}
_COLUMN_INDEX = {f"{_PREFIX[quantity]}{c}_{i + 1}": (qi, i, ci)
                 for i in range(NUM_POINTS) for ci, c in enumerate(COORDINATES)
                 for qi, quantity in enumerate(QUANTITIES)}


def csv_columns() -> list[str]:
    """CSV column names: ``t``, then ``c_i``, ``dc_i``, ``ddc_i`` for points i = 1..17."""
    cols = ["t"]
    for i in range(1, NUM_POINTS + 1):
        for c in COORDINATES:
            cols += [f"{c}_{i}", f"d{c}_{i}", f"dd{c}_{i}"]
    return cols


def time_grid(duration: float, dt: float, t0: float = 0.0, *,
              max_configurations: int | None = None) -> np.ndarray:
    """Times t0, t0 + dt, …, t0 + duration (inclusive).

    Args:
        duration: Length of the grid (s).
        dt: Step (s).
        t0: First time (s).
        max_configurations: Size limit of the run (default
            :data:`~robotnik_pin.limits.DEFAULT_MAX_CONFIGURATIONS`).

    Raises:
        InputError: non-finite or non-positive duration or dt, dt > duration, or more
            configurations than the limit (checked before anything is allocated).
    """
    for name, val in (("duration", duration), ("dt", dt)):
        if not np.isfinite(val) or val <= 0:
            raise InputError(f"must be a positive finite number of seconds, got {val}", name=name)
    check_run_size(duration / dt + 1, max_configurations=max_configurations, name="duration/dt")
    n = round(duration / dt)
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise InputError(f"duration {duration} s must be a positive multiple of dt = {dt} s",
                         name="dt")
    return t0 + dt * np.arange(n + 1)


@dataclass
class Trajectory:
    """Solved kinematics on a time grid.

    Attributes:
        t: (N,) times (s).
        q: (N, 15) configurations (free-flyer: position, quaternion x y z w; then joints).
        v: (N, 14) velocities (free-flyer part in the body frame).
        a: (N, 14) accelerations.
        table: (N, 3, 17, 6) the paper's table (see :func:`points.points_table`).
        iterations: (N,) Newton iterations.
        residual: (N,) ‖Φ‖∞ at the solution.
        velocity_residual, acceleration_residual: (N,) residuals of the linear solves.
        modes: (N,) driving-mode code at each instant.
        sections: (N,) path-section index at each instant.
        newton_history: residual norms of every Newton iteration, per configuration.
        name: Label (e.g. ``case_A``).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    table: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    velocity_residual: np.ndarray
    acceleration_residual: np.ndarray
    modes: np.ndarray
    sections: np.ndarray
    newton_history: list[list[float]] = field(default_factory=list, repr=False)
    name: str = "trajectory"

    @property
    def dt(self) -> float:
        """Sampling step (s)."""
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0

    def point(self, i: int, quantity: str = "position") -> np.ndarray:
        """(N, 6) coordinates of point ``i`` (1..17) for ``quantity`` (position/velocity/acc.)."""
        return self.table[:, QUANTITIES.index(quantity), i - 1]

    def column(self, name: str) -> np.ndarray:
        """One CSV column by name, e.g. ``"dx_1"`` or ``"theta_6"``."""
        if name == "t":
            return self.t
        qi, i, c = _COLUMN_INDEX[name]
        return self.table[:, qi, i, c]

    def to_frame(self) -> pd.DataFrame:
        """The table as a DataFrame, columns MultiIndex (quantity, point, coordinate), index t."""
        cols = pd.MultiIndex.from_product(
            [QUANTITIES, range(1, NUM_POINTS + 1), COORDINATES],
            names=["quantity", "point", "coordinate"])
        return pd.DataFrame(self.table.reshape(len(self.t), -1), index=pd.Index(self.t, name="t"),
                            columns=cols)

    def to_csv_frame(self) -> pd.DataFrame:
        """The flat CSV layout: ``t``, then ``c_i``, ``dc_i``, ``ddc_i`` for i = 1..17."""
        data = {"t": self.t}
        for i in range(NUM_POINTS):
            for ci, c in enumerate(COORDINATES):
                for qi, quantity in enumerate(QUANTITIES):
                    data[f"{_PREFIX[quantity]}{c}_{i + 1}"] = self.table[:, qi, i, ci]
        return pd.DataFrame(data, columns=csv_columns())

    def solver_summary(self) -> dict[str, float]:
        """Max residuals and mean/max Newton iterations."""
        return {
            "configurations": int(self.t.size),
            "max_residual": float(self.residual.max()),
            "max_velocity_residual": float(self.velocity_residual.max()),
            "max_acceleration_residual": float(self.acceleration_residual.max()),
            "mean_iterations": float(self.iterations.mean()),
            "max_iterations": int(self.iterations.max()),
        }


def check_times(times: np.ndarray) -> np.ndarray:
    """The time grid as a float array.

    Raises:
        InputError: not a non-empty 1-D array of finite, strictly increasing times.
    """
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 1 or not np.all(np.isfinite(times)):
        raise InputError("must be a non-empty 1-D array of finite times", name="times")
    if times.size > 1 and np.any(np.diff(times) <= 0):
        raise InputError("must be strictly increasing", name="times")
    return times


class TrajectoryRecorder:
    """Per-configuration storage of a solver loop, shared by both formulations.

    Args:
        times: The time grid (checked with :func:`check_times`).
        nq: Size of a configuration vector.
        nv: Size of a velocity vector.
    """

    def __init__(self, times: np.ndarray, nq: int, nv: int) -> None:
        self.times = check_times(times)
        n = self.times.size
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.a = np.zeros((n, nv))
        self.iterations = np.zeros(n, dtype=int)
        self.residual = np.zeros(n)
        self.velocity_residual = np.zeros(n)
        self.acceleration_residual = np.zeros(n)
        self.modes = np.empty(n, dtype=object)
        self.sections = np.zeros(n, dtype=int)
        self.history: list[list[float]] = []

    def step(self, k: int) -> float:
        """Time from configuration k − 1 to k (s); 0 for k = 0."""
        return float(self.times[k] - self.times[k - 1]) if k > 0 else 0.0

    def record(self, k: int, q: np.ndarray, v: np.ndarray, a: np.ndarray, *, iterations: int,
               residual: float, velocity_residual: float, acceleration_residual: float,
               sample, history: list[float]) -> None:
        """Store configuration k and its solver report."""
        self.q[k], self.v[k], self.a[k] = q, v, a
        self.iterations[k], self.residual[k] = iterations, residual
        self.velocity_residual[k] = velocity_residual
        self.acceleration_residual[k] = acceleration_residual
        self.modes[k], self.sections[k] = sample.mode, sample.section
        self.history.append(history)

    def finish(self, table: np.ndarray, name: str) -> Trajectory:
        """The :class:`Trajectory` of the recorded configurations and their table."""
        return Trajectory(self.times, self.q, self.v, self.a, table, self.iterations,
                          self.residual, self.velocity_residual, self.acceleration_residual,
                          self.modes, self.sections, self.history, name)


def _initial_guess(robot: RobotModel, sample) -> np.ndarray:
    """Chassis at the mode's target pose, rockers at rest, wheels at the driver angles."""
    q = robot.rest_configuration()
    q[:3] = sample.position
    phi, theta, psi = sample.euler
    R = pin.rpy.rpyToMatrix(psi, theta, phi)
    q[3:7] = pin.Quaternion(R).coeffs()
    for c, val in ((robot.corner(6), sample.wheel_angles[0]),
                   (robot.corner(8), sample.wheel_angles[1]),
                   (robot.corner(7), sample.wheel_angles[0]),
                   (robot.corner(9), sample.wheel_angles[1])):
        q[c.wheel_q] = val - theta
    return q


def _joint_of_q(robot: RobotModel, iq: int) -> str:
    for jid in range(1, robot.model.njoints):
        if robot.model.joints[jid].idx_q == iq:
            return robot.model.names[jid]
    return f"q[{iq}]"


def simulate(
    robot: RobotModel,
    motion: PathMotion,
    times: np.ndarray,
    *,
    constraints: ConstraintSet | None = None,
    name: str = "trajectory",
    progress: Callable[[int, int], None] | None = None,
    tol: float = 1e-13,
) -> Trajectory:
    """Solve the direct kinematics at every time of ``times``.

    Args:
        robot: The robot model.
        motion: The driving mode closure (chassis targets and wheel inputs).
        times: Increasing, evenly spaced times (s).
        constraints: Constraint set; default :func:`standard_constraints` on the motion's terrain.
        name: Label of the result.
        progress: Called as ``progress(k, N)`` after each configuration.
        tol: Newton tolerance on ‖Φ‖∞.

    Raises:
        InputError, ModeError: bad inputs; SolverError subclasses: a solve failed
        (GroundReachError when a rocker leaves its range or a wheel cannot touch the ground).
    """
    rec = TrajectoryRecorder(times, robot.nq, robot.nv)
    times = rec.times
    cs = constraints if constraints is not None else standard_constraints(robot, motion.terrain)
    kin = Kinematics(robot)
    N = times.size
    lower, upper = robot.joint_limits()
    pks = []
    for k, t in enumerate(times):
        sample = motion.sample(float(t))
        if k == 0:
            guess = _initial_guess(robot, sample)
        else:
            h = rec.step(k)
            guess = pin.integrate(robot.model, rec.q[k - 1],
                                  rec.v[k - 1] * h + 0.5 * rec.a[k - 1] * h * h)
        pos = solve_position(kin, cs, sample, guess, tol=tol, raise_on_failure=True,
                             max_iterations=40 if k == 0 else 25)
        q = pos.q
        bad = np.nonzero((q[7:] < lower[7:]) | (q[7:] > upper[7:]))[0]
        if bad.size:
            names = [_joint_of_q(robot, 7 + int(b)) for b in bad]
            raise GroundReachError(
                f"joint(s) {', '.join(names)} beyond their limits to keep the wheels on the "
                f"ground: {q[7 + bad]} rad", q=q, rows=names, time=float(t))
        J = cast(np.ndarray, pos.jacobian)  # set: the solve converged
        vel = solve_velocity(kin, cs, sample, J)
        acc = solve_acceleration(kin, cs, sample, J, vel.v)
        rec.record(k, q, vel.v, acc.a, iterations=pos.iterations, residual=pos.residual_norm,
                   velocity_residual=vel.residual_norm, acceleration_residual=acc.residual_norm,
                   sample=sample, history=pos.history)
        pks.append(point_kinematics(robot, motion.terrain, q, vel.v, acc.a))
        if progress is not None:
            progress(k + 1, N)
    stacked = type(pks[0])(*(np.stack([getattr(p, f) for p in pks]) for f in
                             ("position", "rotation", "velocity", "omega", "acceleration",
                              "alpha")))
    dt = float(times[1] - times[0]) if N > 1 else None
    return rec.finish(points_table(stacked, dt), name)
