"""Direct kinematics along a time grid, and the results it returns.

:func:`simulate` solves, at every instant, the position problem (Newton, warm-started from the
previous configuration advanced by its velocity and acceleration), then the velocity and the
acceleration problems, and collects a :class:`Trajectory`: arrays t, q, v, a, the per-configuration
solver reports, and the paper's table of the 17 significant points.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from robotnik_pin.core.constraints import ConstraintSet
from robotnik_pin.core.formulation import BlockData, Formulation, FormulationData, TableBuilder
from robotnik_pin.core.pinocchio_formulation import PinocchioFormulation
from robotnik_pin.core.points import COORDINATES, NUM_POINTS
from robotnik_pin.core.solvers import solve_block, velocity_at
from robotnik_pin.core.spring_formulation import SpringFormulation
from robotnik_pin.exceptions import InputError, SolverError, TerrainError
from robotnik_pin.motion.modes import MotionGrid, MotionSample, PathMotion
from robotnik_pin.motion.scenario import Scenario, load_scenario
from robotnik_pin.motion.wheel_driven import WheelDrivenMotion
from robotnik_pin.robot.model import RobotModel, load_robot, robot_from_parameters
from robotnik_pin.robot.parameters import RobotParameters, default_parameters
from robotnik_pin.util.limits import check_run_size
from robotnik_pin.util.rotations import angles_from_matrix, matrix_from_angles
from robotnik_pin.util.validation import REAL_TYPES, check_number, uniform_times

if TYPE_CHECKING:
    import pandas as pd

    from robotnik_pin.terrain.planes import Terrain

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_PLOT_POINTS",
    "RunningSummary",
    "Trajectory",
    "TrajectoryCollector",
    "TrajectoryRecorder",
    "TrajectorySink",
    "check_times",
    "chunk_rows",
    "csv_columns",
    "run_scenario",
    "simulate",
    "simulate_to",
    "time_grid",
]

QUANTITIES = ("position", "velocity", "acceleration")
_PREFIX = {"position": "", "velocity": "d", "acceleration": "dd"}
_COLUMN_INDEX = {f"{_PREFIX[quantity]}{c}_{i + 1}": (qi, i, ci)
                 for i in range(NUM_POINTS) for ci, c in enumerate(COORDINATES)
                 for qi, quantity in enumerate(QUANTITIES)}


def csv_columns(extra: Sequence[str] = ()) -> list[str]:
    """CSV column names: ``t``, then ``c_i``, ``dc_i``, ``ddc_i`` for points i = 1..17, then the
    run's ``extra`` columns (e.g. the springs closure's forces, ``fz_10`` …)."""
    cols = ["t"]
    for i in range(1, NUM_POINTS + 1):
        for c in COORDINATES:
            cols += [f"{c}_{i}", f"d{c}_{i}", f"dd{c}_{i}"]
    return cols + list(extra)


def time_grid(duration: float, dt: float, t0: float = 0.0, *,
              max_configurations: int | None = None) -> np.ndarray:
    """Times t0, t0 + dt, …, t0 + duration (inclusive: the duration is a whole number of steps).

    The grid is :func:`~robotnik_pin.util.validation.uniform_times` with the inclusive end rule.

    Args:
        duration: Length of the grid (s).
        dt: Step (s).
        t0: First time (s).
        max_configurations: Size limit of the run (default
            :data:`~robotnik_pin.util.limits.DEFAULT_MAX_CONFIGURATIONS`).

    Raises:
        InputError: duration or dt not a positive finite number (named), a duration that is no
            positive multiple of dt (named ``dt``), or more configurations than the limit
            (checked before anything is allocated).
    """
    duration = check_number(duration, lambda m: InputError(m, name="duration"), types=REAL_TYPES,
                            positive=True)
    dt = check_number(dt, lambda m: InputError(m, name="dt"), types=REAL_TYPES, positive=True)
    return uniform_times(t0, duration, dt, end="inclusive",
                         error=lambda m: InputError(m, name="dt"),
                         max_configurations=max_configurations)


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
        extra: (N, k) further columns of the run (the springs closure's forces and torques,
            docs/suspension.md), or None.
        extra_names: Their names, in the CSV after the table's.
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
    extra: np.ndarray | None = None
    extra_names: tuple[str, ...] = ()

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
        if name in self.extra_names and self.extra is not None:
            return self.extra[:, self.extra_names.index(name)]
        qi, i, c = _COLUMN_INDEX[name]
        return self.table[:, qi, i, c]

    def to_frame(self) -> pd.DataFrame:
        """The table as a DataFrame, columns MultiIndex (quantity, point, coordinate), index t."""
        import pandas as pd  # imported when a table is asked for: it costs ~60 MB

        cols = pd.MultiIndex.from_product(
            [QUANTITIES, range(1, NUM_POINTS + 1), COORDINATES],
            names=["quantity", "point", "coordinate"])
        return pd.DataFrame(self.table.reshape(len(self.t), -1), index=pd.Index(self.t, name="t"),
                            columns=cols)

    def to_csv_frame(self) -> pd.DataFrame:
        """The flat CSV layout: ``t``, then ``c_i``, ``dc_i``, ``ddc_i`` for i = 1..17."""
        import pandas as pd

        data = {"t": self.t}
        for i in range(NUM_POINTS):
            for ci, c in enumerate(COORDINATES):
                for qi, quantity in enumerate(QUANTITIES):
                    data[f"{_PREFIX[quantity]}{c}_{i + 1}"] = self.table[:, qi, i, ci]
        if self.extra is not None:
            for j, name in enumerate(self.extra_names):
                data[name] = self.extra[:, j]
        return pd.DataFrame(data, columns=self.csv_columns())

    def csv_columns(self) -> list[str]:
        """This run's CSV columns (:func:`csv_columns` with its extra columns)."""
        return csv_columns(self.extra_names)

    def csv_array(self) -> np.ndarray:
        """(N, 307 + k) the CSV's numbers in the order of :meth:`csv_columns` (a new array)."""
        n = self.t.size
        width = 1 + 3 * NUM_POINTS * len(COORDINATES)
        out = np.empty((n, width + len(self.extra_names)))
        out[:, 0] = self.t
        # table[k, quantity, point, coordinate] → columns ordered (point, coordinate, quantity)
        out[:, 1:width] = self.table.transpose(0, 2, 3, 1).reshape(n, -1)
        if self.extra is not None:
            out[:, width:] = self.extra
        return out

    def forces(self, robot: RobotModel, terrain: Terrain | None = None) -> pd.DataFrame:
        """The forces along this trajectory as a DataFrame (docs/dynamics.md): contact forces in
        the surface's frame, driving and spring torques, the closure wrench, power, friction use
        and feasibility per instant (:func:`robotnik_pin.core.dynamics.forces`, whose
        :class:`~robotnik_pin.core.dynamics.ForceTable` also lists the infeasible intervals).

        Args:
            robot: The robot it was solved for; terrain: its ground (default flat).
        """
        from robotnik_pin.core.dynamics import forces

        return forces(self, robot, terrain).to_frame()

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


#: Configurations per chunk of a streamed run: the memory of the solver loop is this many rows.
DEFAULT_CHUNK_SIZE = 2048
#: Largest number of configurations of the decimated copy drawn in the figures (plus the last).
DEFAULT_PLOT_POINTS = 10_000


@runtime_checkable
class TrajectorySink(Protocol):
    """Receives a run chunk by chunk (see :class:`TrajectoryRecorder`).

    ``open`` is called once before the first chunk, ``write`` once per chunk in time order (the
    chunk is a :class:`Trajectory` of consecutive configurations whose arrays are reused buffers,
    valid only during the call: a sink copies what it keeps), and ``close`` once at the end,
    also when the run fails.
    """

    def open(self, times: np.ndarray, name: str) -> None:
        """Start a run of ``times`` (the whole grid, s) labelled ``name``."""

    def write(self, start: int, chunk: Trajectory) -> None:
        """Configurations ``start`` … ``start + len(chunk.t) − 1`` of the run."""

    def close(self) -> None:
        """End of the run (success or failure)."""


class TrajectoryCollector:
    """Sink that keeps the run in memory: all of it, or an evenly spaced subset for figures.

    Args:
        max_points: ``None`` keeps every configuration (:func:`simulate`'s result). Otherwise at
            most ``max_points`` evenly spaced configurations, plus the last one: a decimated copy
            of bounded size, whatever the length of the run.
        history: Keep the Newton history of the kept configurations.
        max_memory: Memory limit of a whole run kept in memory (bytes; default
            :data:`~robotnik_pin.util.limits.DEFAULT_MAX_MEMORY`), checked on ``open`` with
            :func:`~robotnik_pin.util.limits.check_run_size` before anything is solved.
    """

    def __init__(self, max_points: int | None = None, *, history: bool = True,
                 max_memory: float | None = None) -> None:
        if max_points is not None and max_points < 1:
            raise InputError(f"must be a positive number, got {max_points}", name="max_points")
        self.max_points = max_points
        self.history = history
        self.max_memory = max_memory
        self._rows: np.ndarray = np.zeros(0, dtype=int)
        self._arrays: dict[str, np.ndarray] = {}
        self._history: list[list[float]] = []
        self._times: np.ndarray = np.zeros(0)
        self._name = "trajectory"
        self._names: tuple[str, ...] = ()

    def open(self, times: np.ndarray, name: str) -> None:
        """Choose the kept configurations of the run.

        Raises:
            InputError: the whole run kept in memory would exceed ``max_memory``.
        """
        n = times.size
        if self.max_points is None:  # the number of configurations is checked by the grids
            check_run_size(n, in_memory=True, max_configurations=n, max_memory=self.max_memory,
                           name="times")
        if self.max_points is None or n <= self.max_points + 1:
            self._rows = np.arange(n)
        else:
            step = -(-(n - 1) // self.max_points)  # ceil: at most max_points + 1 rows
            self._rows = np.unique(np.append(np.arange(0, n, step), n - 1))
        self._times, self._name = times, name
        self._arrays, self._history = {}, []

    def write(self, start: int, chunk: Trajectory) -> None:
        """Copy the kept rows of the chunk."""
        n = chunk.t.size
        lo, hi = np.searchsorted(self._rows, [start, start + n])
        dest = slice(int(lo), int(hi))
        local = self._rows[dest] - start
        keys = _ARRAY_FIELDS + (("extra",) if chunk.extra is not None else ())
        self._names = chunk.extra_names
        for key in keys:
            src = getattr(chunk, key)
            if key not in self._arrays:
                self._arrays[key] = np.zeros((self._rows.size, *src.shape[1:]), dtype=src.dtype)
            self._arrays[key][dest] = src[local]
        if self.history:
            self._history.extend(list(chunk.newton_history[int(i)]) for i in local)

    def close(self) -> None:
        """Nothing to release."""

    def trajectory(self) -> Trajectory:
        """The kept configurations as a :class:`Trajectory`.

        Raises:
            InputError: no run was recorded.
        """
        if not self._arrays:
            raise InputError("no configuration was recorded", name="trajectory")
        arr = self._arrays
        return Trajectory(self._times[self._rows], arr["q"], arr["v"], arr["a"], arr["table"],
                          arr["iterations"], arr["residual"], arr["velocity_residual"],
                          arr["acceleration_residual"], arr["modes"], arr["sections"],
                          self._history, self._name, arr.get("extra"), self._names)


class RunningSummary:
    """Sink that keeps only the solver summary of the run (running maxima and sums).

    :meth:`summary` equals :meth:`Trajectory.solver_summary` of the whole run.
    """

    def __init__(self) -> None:
        self.open(np.zeros(0), "")

    def open(self, times: np.ndarray, name: str) -> None:
        """Reset the statistics."""
        self.configurations = 0
        self.iteration_sum = 0
        self.max_iterations = 0
        self.max_residual = self.max_velocity_residual = self.max_acceleration_residual = -np.inf

    def write(self, start: int, chunk: Trajectory) -> None:
        """Fold the chunk into the statistics."""
        self.configurations += int(chunk.t.size)
        self.iteration_sum += int(chunk.iterations.sum())
        self.max_iterations = max(self.max_iterations, int(chunk.iterations.max()))
        self.max_residual = max(self.max_residual, float(chunk.residual.max()))
        self.max_velocity_residual = max(self.max_velocity_residual,
                                         float(chunk.velocity_residual.max()))
        self.max_acceleration_residual = max(self.max_acceleration_residual,
                                             float(chunk.acceleration_residual.max()))

    def close(self) -> None:
        """Nothing to release."""

    def summary(self) -> dict[str, float]:
        """Max residuals and mean/max Newton iterations, as :meth:`Trajectory.solver_summary`."""
        return {
            "configurations": self.configurations,
            "max_residual": self.max_residual,
            "max_velocity_residual": self.max_velocity_residual,
            "max_acceleration_residual": self.max_acceleration_residual,
            "mean_iterations": (self.iteration_sum / self.configurations
                                if self.configurations else float("nan")),
            "max_iterations": self.max_iterations,
        }


_ARRAY_FIELDS = ("q", "v", "a", "table", "iterations", "residual", "velocity_residual",
                 "acceleration_residual", "modes", "sections")


def chunk_rows(chunk_size: int, n: int) -> int:
    """Rows of the chunk buffers of a run of ``n`` configurations: min(chunk_size, n).

    Raises:
        InputError: ``chunk_size`` is not a positive integer.
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer) \
            or chunk_size < 1:
        raise InputError(f"must be a positive integer, got {chunk_size!r}", name="chunk_size")
    return int(min(chunk_size, n))


class TrajectoryRecorder:
    """Chunked storage of a solver loop, shared by both formulations.

    The loop records configuration k with :meth:`record`; every ``chunk_size`` configurations (and
    at :meth:`finish`) the chunk's table is computed by ``table`` and the chunk is handed to every
    sink, then the buffers are reused. The memory is therefore that of one chunk, whatever the
    length of the run; what is kept is up to the sinks.

    Args:
        times: The time grid (checked with :func:`check_times`).
        nq: Size of a configuration vector.
        nv: Size of a velocity vector.
        sinks: Receivers of the chunks (:class:`TrajectorySink`).
        table: ``table(n, q, v, a)`` → (n, 3, 17, 6) table of the n configurations of the chunk
            (q, v, a: its (n, nq), (n, nv), (n, nv) arrays).
        name: Label of the run.
        chunk_size: Configurations per chunk.
    """

    def __init__(self, times: np.ndarray, nq: int, nv: int, *,
                 sinks: Sequence[TrajectorySink],
                 table: Callable[[int, np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                 name: str = "trajectory", chunk_size: int = DEFAULT_CHUNK_SIZE) -> None:
        self.times = check_times(times)
        c = chunk_rows(chunk_size, self.times.size)
        self.chunk_size = c
        self.sinks = list(sinks)
        self.name = name
        self._table = table
        self.q = np.zeros((c, nq))
        self.v = np.zeros((c, nv))
        self.a = np.zeros((c, nv))
        self.iterations = np.zeros(c, dtype=int)
        self.residual = np.zeros(c)
        self.velocity_residual = np.zeros(c)
        self.acceleration_residual = np.zeros(c)
        self.modes = np.empty(c, dtype=object)
        self.sections = np.zeros(c, dtype=int)
        self.history: list[list[float]] = []
        self._start = 0  # index in the run of row 0 of the buffers
        self.slot = 0  # row of the buffers the next configuration goes to
        for sink in self.sinks:
            sink.open(self.times, name)

    def record(self, k: int, q: np.ndarray, v: np.ndarray, a: np.ndarray, *, iterations: int,
               residual: float, velocity_residual: float, acceleration_residual: float,
               sample, history: list[float]) -> None:
        """Store configuration k and its solver report (``sample``: its ``mode`` and ``section``);
        hand the chunk on once it is full."""
        self.record_block(k, q[None], v[None], a[None], iterations=[iterations],
                          residual=[residual], velocity_residual=[velocity_residual],
                          acceleration_residual=[acceleration_residual], modes=[sample.mode],
                          sections=[sample.section], histories=[history])

    def record_block(self, k: int, Q: np.ndarray, V: np.ndarray, A: np.ndarray, *,
                     iterations: Sequence[int], residual: Sequence[float] | np.ndarray,
                     velocity_residual: Sequence[float] | np.ndarray,
                     acceleration_residual: Sequence[float] | np.ndarray,
                     modes: Sequence[str] | np.ndarray, sections: Sequence[int] | np.ndarray,
                     histories: Sequence[list[float]]) -> None:
        """Store configurations k … k + m − 1 (rows of Q, V, A and of the reports), handing on
        every chunk that fills."""
        m = len(Q)
        if k != self._start + self.slot:
            raise InputError(f"configuration {k} recorded out of order (expected "
                             f"{self._start + self.slot})", name="k")
        done = 0
        while done < m:
            j = self.slot
            n = min(m - done, self.chunk_size - j)
            src, dst = slice(done, done + n), slice(j, j + n)
            self.q[dst], self.v[dst], self.a[dst] = Q[src], V[src], A[src]
            self.iterations[dst], self.residual[dst] = iterations[src], residual[src]
            self.velocity_residual[dst] = velocity_residual[src]
            self.acceleration_residual[dst] = acceleration_residual[src]
            self.modes[dst], self.sections[dst] = modes[src], sections[src]
            self.history.extend(histories[src])
            self.slot += n
            done += n
            if self.slot == self.chunk_size:
                self.flush()

    def flush(self) -> None:
        """Compute the table of the recorded rows and hand them to the sinks."""
        n = self.slot
        if n == 0:
            return
        rows = slice(0, n)
        q, v, a = self.q[rows], self.v[rows], self.a[rows]
        table = self._table(n, q, v, a)
        columns = getattr(self._table, "columns", None)  # a formulation's extra columns
        extra = columns(n, q, v, a) if columns is not None else None
        names = tuple(getattr(self._table, "column_names", ())) if extra is not None else ()
        chunk = Trajectory(self.times[self._start:self._start + n], q, v, a, table,
                           self.iterations[rows], self.residual[rows],
                           self.velocity_residual[rows], self.acceleration_residual[rows],
                           self.modes[rows], self.sections[rows], self.history, self.name,
                           extra, names)
        for sink in self.sinks:
            sink.write(self._start, chunk)
        self._start += n
        self.slot = 0
        self.history = []

    def finish(self) -> None:
        """Hand on the last chunk and close the sinks."""
        self.flush()
        self.close()

    def close(self) -> None:
        """Close every sink (also after a failure), each at most once."""
        sinks, self.sinks = self.sinks, []
        for sink in sinks:
            sink.close()


def _with_planar_pose(sample: MotionSample, x: float, y: float, yaw: float) -> MotionSample:
    """``sample`` with the chassis targets x, y and φ set (the rolling plan's integrated pose)."""
    pos = np.array([x, y, sample.position[2]])
    eul = np.array([yaw, sample.euler[1], sample.euler[2]])
    return dataclasses.replace(sample, position=pos, euler=eul)


def _stage_velocity(form: Formulation, data: FormulationData, half: MotionSample,
                    end: MotionSample) -> Callable[[np.ndarray, int], np.ndarray]:
    """The RKMK stages' v(q, stage): at t_n + h/2 (stage 1) or t_n + h (stage 2)."""
    def velocity(q: np.ndarray, stage: int) -> np.ndarray:
        return velocity_at(form, data, q, half if stage == 1 else end)
    return velocity


def rkmk4_step(form: Formulation, q: np.ndarray, v: np.ndarray, h: float,
               velocity: Callable[[np.ndarray, int], np.ndarray]) -> np.ndarray:
    """One step of the Runge–Kutta–Munthe-Kaas method of order 4 on the configuration manifold.

    q(t_n + τ) = q_n ⊕ ξ(τ) (the formulation's ``integrate``) with ξ̇ = dexp⁻¹_ξ(v(q_n ⊕ ξ, t)),
    where dexp⁻¹_ξ is the inverse of ``form.integrate_jacobian(q_n, ξ)`` (Pinocchio:
    ``pin.dIntegrate(model, q_n, ξ, ARG1)``, the right Jacobian of the exponential for the
    free-flyer, the identity for the revolute joints); classical RK4 on ξ.

    Args:
        form: The formulation (its integrate and integrate_jacobian).
        q, v: Configuration and velocity at t_n (v in the tangent space at q).
        h: Step (s).
        velocity: ``velocity(q, stage)`` → v at q and t_n + h/2 (stage 1) or t_n + h (stage 2).

    Returns:
        q at t_n + h.
    """
    def dexp_inv(xi: np.ndarray, w: np.ndarray) -> np.ndarray:
        return np.linalg.solve(form.integrate_jacobian(q, xi), w)

    k1 = v
    xi = 0.5 * h * k1
    k2 = dexp_inv(xi, velocity(form.integrate(q, xi), 1))
    xi = 0.5 * h * k2
    k3 = dexp_inv(xi, velocity(form.integrate(q, xi), 1))
    xi = h * k3
    k4 = dexp_inv(xi, velocity(form.integrate(q, xi), 2))
    return form.integrate(q, (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))


#: The motions :func:`simulate` drives: path-driven (the paper's modes) or wheel-driven.
Motion = PathMotion | WheelDrivenMotion


def simulate(
    robot: RobotModel,
    motion: Motion,
    times: np.ndarray,
    *,
    constraints: ConstraintSet | None = None,
    formulation: Formulation | None = None,
    name: str = "trajectory",
    progress: Callable[[int, int], None] | None = None,
    tol: float = 1e-13,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    max_memory: float | None = None,
) -> Trajectory:
    """Solve the direct kinematics at every time of ``times``, kept whole in memory.

    The same loop as :func:`simulate_to` with one :class:`TrajectoryCollector`; the result does not
    depend on ``chunk_size``, to the last bit.

    Args:
        robot: The robot model.
        motion: The driving mode: a path-driven :class:`PathMotion` (chassis targets from the
            path) or a :class:`WheelDrivenMotion` (x, y, φ from the wheels' rolling).
        times: Increasing, evenly spaced times (s).
        constraints: Constraint set of a path-driven motion; default the plan's
            (:func:`~robotnik_pin.core.wheel_rows.constraint_sets`) on the motion's terrain.
        formulation: The formulation to solve (default: the Pinocchio formulation of the
            motion's plan; see :func:`simulate_to`).
        name: Label of the result.
        progress: Called as ``progress(k, N)`` after each configuration.
        tol: Newton tolerance on ‖Φ‖∞.
        chunk_size: Configurations per chunk of the loop.
        max_memory: Memory limit of the result (bytes, default
            :data:`~robotnik_pin.util.limits.DEFAULT_MAX_MEMORY`); a longer run is refused before the
            solve (stream it to files with :func:`simulate_to` or
            :func:`~robotnik_pin.views.outputs.run_to_files` instead).

    Raises:
        InputError, ModeError: bad inputs (also a run above ``max_memory``); SolverError
        subclasses: a solve failed (GroundReachError when a rocker leaves its range or a wheel
        cannot touch the ground).
    """
    collector = TrajectoryCollector(max_memory=max_memory)
    simulate_to(robot, motion, times, [collector], constraints=constraints,
                formulation=formulation, name=name, progress=progress, tol=tol,
                chunk_size=chunk_size)
    return collector.trajectory()


def simulate_to(
    robot: RobotModel,
    motion: Motion,
    times: np.ndarray,
    sinks: Sequence[TrajectorySink],
    *,
    constraints: ConstraintSet | None = None,
    formulation: Formulation | None = None,
    name: str = "trajectory",
    progress: Callable[[int, int], None] | None = None,
    tol: float = 1e-13,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> None:
    """Solve the direct kinematics at every time of ``times``, streamed to ``sinks`` in chunks.

    The one simulate loop, for every formulation. The times go in blocks of up to the
    formulation's ``max_block`` configurations (1 for the Pinocchio formulation; the paper's
    doubles its blocks up to 16 while Newton takes at most one step, and halves them where it
    takes three or more). Each block: the guesses (configuration k of a block of m predicted from
    k − m, :class:`_Predictor`; a wheel-driven motion integrates its rolling rows instead, RKMK4,
    one configuration at a time), then :func:`~robotnik_pin.core.solvers.solve_block` (Newton,
    then the velocity and acceleration problems); the formulation's table builder keeps what the
    table needs, and computes it once per chunk. Memory: one chunk, whatever the length.

    Args:
        robot: The robot model.
        motion: The driving mode: a path-driven :class:`PathMotion` (chassis targets from the
            path) or a :class:`WheelDrivenMotion` (x, y, φ from the wheels' rolling).
        times: Increasing, evenly spaced times (s).
        sinks: Receivers of the chunks (:class:`TrajectorySink`); closed at the end, also on
            failure.
        constraints: Constraint set of a path-driven motion; default the plan's
            (:func:`~robotnik_pin.core.wheel_rows.constraint_sets`) on the motion's terrain.
        formulation: The formulation to solve (default: the Pinocchio formulation of the
            motion's plan, :class:`PinocchioFormulation`); e.g. the paper's
            (:func:`robotnik_pin.paper.formulation.simulate_paper_to`).
        name: Label of the run.
        progress: Called as ``progress(k, N)`` after each configuration.
        tol: Newton tolerance on ‖Φ‖∞.
        chunk_size: Configurations per chunk (the results do not depend on it).

    Raises:
        InputError, ModeError: bad inputs; SolverError subclasses: a solve failed
        (GroundReachError when a rocker leaves its range or a wheel cannot touch the ground), for
        the earliest configuration at fault.
    """
    times = check_times(times)
    if formulation is None and motion.plan.suspension == "springs":
        if constraints is not None:
            raise InputError("the springs closure has its own rows", name="constraints")
        formulation = SpringFormulation(robot, motion.terrain, motion.plan)
    elif formulation is None:
        formulation = PinocchioFormulation(robot, motion.terrain, motion.plan,
                                           constraints=constraints)
    elif constraints is not None:
        raise InputError("give the constraints to the formulation", name="constraints")
    rolling = motion.plan.planar is not None
    if rolling and not isinstance(formulation, PinocchioFormulation | SpringFormulation):
        raise InputError("a wheel-driven motion needs the Pinocchio formulation or the "
                         "springs'", name="formulation")
    # the largest block: one configuration at a time where the rolling rows are integrated
    block = 1 if rolling else max(1, int(formulation.max_block))
    table = formulation.table_builder(times, chunk_rows(chunk_size, times.size), block)
    rec = TrajectoryRecorder(times, formulation.nq, formulation.nv, sinks=sinks, table=table,
                             name=name, chunk_size=chunk_size)
    try:
        _solve_loop(formulation, motion, rec, table, block, progress, tol)
        rec.finish()
    finally:
        rec.close()


#: The longest time ahead (s) a block's predictor reaches: blocks span at most this (the largest
#: block at dt = 0.01 s is 50 configurations, at dt = 0.25 s two).
MAX_BLOCK_SPAN = 0.5
#: Times sampled at once by the simulate loop (a multiple of every block size; the memory of a
#: grid part stays that of a few hundred samples, whatever the chunk size).
GRID_ROWS = 256


class _Predictor:
    """t, q, v, a of the last 2·B configurations (a ring, B the largest block) and the guesses of
    a block.

    Configuration k of a block of m is predicted from configuration k − m, which an earlier block
    solved: q ⊕ (v·τ + ½a·τ² + ⅙j·τ³), τ = t_k − t_{k−m}, with the jerk j the difference of the
    accelerations at k − m and k − 2m over their time (where k ≥ 2m; docs/kinematics.md,
    "Solvers", the predictor). The tangent vectors of the Pinocchio formulation are in the local frame of the
    free-flyer, so their Taylor sum is the exponential coordinates of the step, to its order.
    """

    def __init__(self, form: Formulation, block: int) -> None:
        size = 2 * block
        self.form = form
        self.t = np.zeros(size)
        self.q = np.zeros((size, form.nq))
        self.v = np.zeros((size, form.nv))
        self.a = np.zeros((size, form.nv))

    def store(self, k: int, t: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        """Configurations k, k + 1, … (t (m,), q (m, nq), v, a (m, nv))."""
        size = self.t.size
        if t.size == 1:
            r = k % size
            self.t[r], self.q[r], self.v[r], self.a[r] = t[0], q[0], v[0], a[0]
            return
        j = (k + np.arange(t.size)) % size
        self.t[j], self.q[j], self.v[j], self.a[j] = t, q, v, a

    def previous(self, k: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """t, q, v, a of configuration k − 1 (rows of the ring)."""
        j = (k - 1) % self.t.size
        return float(self.t[j]), self.q[j], self.v[j], self.a[j]

    def predict(self, k: int, t: np.ndarray) -> np.ndarray:
        """Guesses (m, nq) of configurations k … k + m − 1 at times ``t`` (m,)."""
        m, size = t.size, self.t.size
        r = (k - 1) % size
        tau = t - self.t[r]
        if m == 1:
            h = float(tau[0])
            dq = (self.v[r] + (0.5 * h) * self.a[r]) * h
            if k >= 2:
                p = (r - 1) % size
                dq += (h ** 3 / 6.0 / float(self.t[r] - self.t[p])) * (self.a[r] - self.a[p])
            return self.form.integrate(self.q[r], dq)[None]
        taus = tau[:, None]
        dq = taus * (self.v[r] + (0.5 * taus) * self.a[r])
        if k >= 2:
            p = (r - 1) % size
            dq += (taus ** 3 / 6.0) * ((self.a[r] - self.a[p]) / (self.t[r] - self.t[p]))
        return self.form.integrate_block(np.broadcast_to(self.q[r], (m, self.q.shape[1])), dq)


def _rolling_start(robot: RobotModel, motion: Motion, sample: MotionSample) -> MotionSample:
    """The first sample of a wheel-driven run with the chassis at its start pose: the start is
    the ground point P under the CM, p₁ = P + h·R₁·e_z."""
    x0, y0, yaw0 = (float(c) for c in motion.start)  # type: ignore[union-attr]
    c = matrix_from_angles(np.array([yaw0, sample.euler[1], sample.euler[2]]), "zyx")[:, 2]
    h1 = robot.params.cm_height
    return _with_planar_pose(sample, x0 + h1 * c[0], y0 + h1 * c[1], yaw0)


class _Keeper:
    """``keep(i, count)``: the table builder keeps configurations i … i + count − 1 of a block in
    rows slot + i … (past the chunk's end for a block that straddles two chunks,
    :class:`TableBuilder`)."""

    def __init__(self, table: TableBuilder, slot: int, block: BlockData) -> None:
        self.table, self.slot, self.block = table, slot, block

    def __call__(self, i: int, count: int = 1) -> None:
        self.table.keep(self.slot + i, self.block, i, count)


def _solve_loop(form: Formulation, motion: Motion, rec: TrajectoryRecorder, table: TableBuilder,
                largest: int, progress: Callable[[int, int], None] | None, tol: float) -> None:
    """The one simulate loop (:func:`simulate_to`), in blocks of up to ``largest``."""
    times = rec.times
    N = times.size
    rolling = motion.plan.planar is not None
    if N > 1:  # blocks span at most MAX_BLOCK_SPAN
        largest = max(1, min(largest, int(MAX_BLOCK_SPAN / float(times[1] - times[0]) + 1e-9)))
    predictor = _Predictor(form, largest)
    # blocks double while Newton's worst configuration takes at most `grow` iterations, halve
    # where it takes two more
    grow = form.block_growth_iterations
    blocks: dict[int, BlockData] = {}  # the buffers of each block size, made when first needed
    stage = form.create_data()  # the integrator's stages: the step's data stays untouched
    size = 1  # the next block's size (and its predictor's lag)
    sample_grid: Callable[[np.ndarray], MotionGrid] | None = getattr(motion, "sample_grid", None)
    for start in range(0, N, GRID_ROWS):
        stop = min(start + GRID_ROWS, N)
        # The motion sampled vectorised (row j = motion.sample(times[start + j]) to the bit); the
        # grid stops before the first time the per-time sample might refuse, which then raises
        # its own error.
        grid = sample_grid(times[start:stop]) if sample_grid is not None else None
        end = start + (grid.valid if grid is not None else 0)
        lo = max(start, 1)
        mid = None  # the RKMK stages' midpoints of this part's steps
        if rolling and sample_grid is not None and lo < end:
            mid = sample_grid(0.5 * (times[lo - 1:end - 1] + times[lo:end]))
        k = start
        while k < stop:
            labels: list[MotionSample] | None = None  # None: the grid's rows
            if grid is not None and k < end:
                m = min(size, max(k, 1), end - k)
                row = k - start
                inputs = form.grid_inputs(grid, row, m)
                tk = grid.t[row:row + m]
            else:
                m, sample = 1, motion.sample(float(times[k]))
                inputs, tk, labels = form.inputs_of([sample]), times[k:k + 1], [sample]
            if k == 0 or rolling:
                sample = form.block_sample(inputs, 0)
                if k == 0:
                    if rolling:
                        sample = _rolling_start(form.robot, motion, sample)  # type: ignore
                    try:
                        guesses = form.initial_guess(sample)[None]
                    except TerrainError as exc:
                        raise TerrainError(f"t = {float(tk[0]):.6g} s: {exc.detail}",
                                           key=exc.key, source=exc.source) from None
                else:  # the rolling rows integrated from k − 1 (RKMK4), then x, y, φ held there
                    t0, q0, v0, _ = predictor.previous(k)
                    half = (mid.row(k - lo) if mid is not None and k - lo < mid.valid
                            else motion.sample(0.5 * (t0 + float(tk[0]))))
                    q1 = rkmk4_step(form, q0, v0, float(tk[0]) - t0,
                                    _stage_velocity(form, stage, half, sample))
                    kin = form.kinematics  # type: ignore[attr-defined]
                    kin.update(q1[:form.robot.nq])  # type: ignore[attr-defined]
                    yaw = float(angles_from_matrix(kin.R1, "zyx")[0])
                    sample = _with_planar_pose(sample, float(kin.p1[0]), float(kin.p1[1]), yaw)
                    guesses = q1[None]
                inputs, labels = form.inputs_of([sample]), [sample]
            else:
                guesses = predictor.predict(k, tk)
            block = blocks.get(m)
            if block is None:
                block = blocks[m] = form.create_block_data(m)
            try:
                res, rates = solve_block(form, block, guesses, inputs, tol=tol,
                                         max_iterations=40 if k == 0 else 25,
                                         keep=_Keeper(table, rec.slot, block))
            except TerrainError as exc:  # a wheel off a bounded terrain (a heightmap)
                if m == 1:
                    raise TerrainError(f"t = {float(tk[0]):.6g} s: {exc.detail}", key=exc.key,
                                       source=exc.source) from None
                size = 1
                continue
            except SolverError:
                if m == 1:
                    raise
                size = 1  # a block failed: its configurations again, one at a time, each from
                continue  # the one before (an error then is the configuration's own)
            Q = res.positions[0].q[None] if m == 1 else np.array([p.q for p in res.positions])
            predictor.store(k, tk, Q, rates.v, rates.a)
            positions = res.positions
            its = [p.iterations for p in positions]
            if labels is None:  # grid rows: their modes and sections from the grid
                modes, sections = grid.mode[row:row + m], grid.section[row:row + m]  # type: ignore
            else:
                modes, sections = [s.mode for s in labels], [s.section for s in labels]
            rec.record_block(k, Q, rates.v, rates.a, iterations=its,
                             residual=[p.residual_norm for p in positions],
                             velocity_residual=rates.velocity_residual,
                             acceleration_residual=rates.acceleration_residual, modes=modes,
                             sections=sections, histories=[p.history for p in positions])
            if progress is not None:
                for i in range(m):
                    progress(k + i + 1, N)
            worst = max(its)
            if k > 0:
                size = (max(1, m // 2) if worst > grow + 1 else min(largest, 2 * m)
                        if worst <= grow else m)
            k += m


def run_scenario(
    scenario: Scenario | str | Path,
    *,
    robot: RobotModel | None = None,
    params: RobotParameters | None = None,
    progress: Callable[[int, int], None] | None = None,
    max_configurations: int | None = None,
) -> tuple[Scenario, Trajectory]:
    """Load (if given a file) and solve a scenario along its time grid.

    Args:
        scenario: A :class:`~robotnik_pin.motion.scenario.Scenario` or its TOML file.
        robot: Robot model to use. Its parameters are the base for the ``[robot]`` overrides; if
            the overrides change them, a model is generated for the overridden parameters.
        params: Base parameters when ``robot`` is not given (default: the shipped ones).
        progress: Called as ``progress(k, N)`` after each configuration.
        max_configurations: Size limit of the run (see ``Scenario.times``).

    Returns:
        ``(scenario, trajectory)``, the trajectory named ``scenario_<name>``.

    Raises:
        ScenarioError: invalid for these parameters (raised before any configuration is solved,
            so nothing needs writing); SolverError subclasses: a solve failed.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    p = sc.parameters(robot.params if robot is not None else params)
    motion = sc.motion(p)
    times = sc.times(max_configurations=max_configurations)
    if robot is None or robot.params != p:
        robot = load_robot() if p == default_parameters() else robot_from_parameters(p)
    return sc, simulate(robot, motion, times, name=f"scenario_{sc.name}", progress=progress)
