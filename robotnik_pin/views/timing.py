"""One definition of "µs per configuration", used by the reports and the benchmark.

**µs per configuration** = the wall time of one :func:`robotnik_pin.core.trajectory.simulate` call
(for every instant of the grid: the position by Newton–Raphson, the velocity, the acceleration
and the 17-point table of positions, velocities and accelerations) divided by the number of
configurations (instants) of the grid; the **median of several such calls** in the same process,
on the same grid. Nothing else is in the clock: no model loading, no file writing, no plotting, no
animation export, no notebook or report machinery. The first call is one of the runs, so the
median also removes the warm-up of a fresh process when ``runs ≥ 3``.

The index and the case pages of the report, the paper-formulation page and
``benchmarks/bench_cases.py`` all quote :func:`time_simulation`'s figure.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable
from dataclasses import dataclass
from time import perf_counter

import numpy as np

from robotnik_pin.core.trajectory import Motion, Trajectory, simulate
from robotnik_pin.exceptions import InputError
from robotnik_pin.robot.model import RobotModel

__all__ = ["DEFINITION", "SimulationTiming", "time_simulation"]

#: The definition, as quoted on the report pages and in the README.
DEFINITION = ("µs per configuration: wall time of one simulate() call (position by Newton, "
              "velocity, acceleration and the 17-point table at every instant) divided by the "
              "number of configurations; median of {runs} calls in the same process, without "
              "model loading, file writing, plotting, animation or notebook overhead.")

Simulator = Callable[..., Trajectory]


@dataclass(frozen=True)
class SimulationTiming:
    """Wall times of repeated solves of one grid.

    Attributes:
        configurations: Number of instants of the grid.
        seconds: Wall time of each call (s), in the order run.
        trajectory: The solution of the last call.
    """

    configurations: int
    seconds: tuple[float, ...]
    trajectory: Trajectory

    @property
    def runs(self) -> int:
        """Number of timed calls."""
        return len(self.seconds)

    @property
    def us_per_configuration(self) -> float:
        """Median over the runs of (wall time / configurations), in µs."""
        return statistics.median(self.seconds) / self.configurations * 1e6

    @property
    def spread_us(self) -> tuple[float, float]:
        """Fastest and slowest run, in µs per configuration."""
        return (min(self.seconds) / self.configurations * 1e6,
                max(self.seconds) / self.configurations * 1e6)

    @property
    def definition(self) -> str:
        """:data:`DEFINITION` with this timing's number of runs."""
        return DEFINITION.format(runs=self.runs)


def time_simulation(robot: RobotModel, motion: Motion, times: np.ndarray, *, runs: int = 5,
                    simulator: Simulator = simulate, **options) -> SimulationTiming:
    """Time ``runs`` calls of ``simulator(robot, motion, times, **options)``.

    Args:
        robot: The robot.
        motion: The driving-mode closure.
        times: The time grid (s).
        runs: Number of calls (≥ 1); the figure is their median.
        simulator: :func:`robotnik_pin.core.trajectory.simulate` (default) or
            :func:`robotnik_pin.paper.formulation.simulate_paper`.
        **options: Passed to ``simulator`` (e.g. ``name``).

    Returns:
        The wall times and the last solution.

    Raises:
        InputError: ``runs`` < 1 or not an integer; errors of ``simulator`` propagate.
    """
    if isinstance(runs, bool) or not isinstance(runs, int | np.integer) or runs < 1:
        raise InputError(f"must be an integer ≥ 1, got {runs!r}", name="runs")
    seconds = []
    traj: Trajectory | None = None
    for _ in range(int(runs)):
        t0 = perf_counter()
        traj = simulator(robot, motion, times, **options)
        seconds.append(perf_counter() - t0)
    assert traj is not None
    return SimulationTiming(int(traj.t.size), tuple(seconds), traj)
