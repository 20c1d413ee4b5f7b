"""Time the forces along a trajectory (issue 12): µs per instant of ``forces(traj, robot)``,
side by side with the solve of the same trajectory.

Each figure is the median of ``--runs`` calls in one process, on case C (10 s at ``--dt``, a
steady turn) and case D (19.89 s, nine sections, the speed's jumps):

- ``solve``: ``simulate`` of the paper's case (Pinocchio formulation, the batched core), the
  baseline measured in the same run;
- ``forces``: :func:`robotnik_pin.core.dynamics.forces` on that trajectory (rnea, the frames and
  Jacobians of the wheels per instant, the contacts, the batched KKT solves at the loads' fixed
  point);
- ``forces-cold``: the same without the warm start of the loads' fixed point (every instant
  from the rest loads, as before it), the baseline of the warm start;
- ``forces-springs`` (case C): the same on the case's springs run;
- ``frames-only`` (case C): the Pinocchio part of ``forces`` (per instant: joint Jacobians, frame
  placements, five frame Jacobians, rnea), what a compiled split could not avoid.

Usage::

    python benchmarks/bench_forces.py [--runs 5] [--dt 0.01]
"""

from __future__ import annotations

import argparse
import statistics
import time

from robotnik_pin.core import dynamics
from robotnik_pin.core.dynamics import ContactDynamics, forces
from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.robot.model import load_robot


def _median_us(fn, runs: int, n: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times) / n


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="calls per figure (median)")
    ap.add_argument("--dt", type=float, default=0.01, help="time step (s)")
    args = ap.parse_args()
    robot = load_robot()
    for case, duration in (("C", 10.0), ("D", 19.89)):
        _case(robot, case, duration, args.runs, args.dt)


def _cold(traj, robot):
    """``forces`` without the warm start: every instant's fixed point from the rest loads."""
    stride = dynamics.WARM_STRIDE
    dynamics.WARM_STRIDE = 10 ** 9
    try:
        return forces(traj, robot)
    finally:
        dynamics.WARM_STRIDE = stride


def _case(robot, case: str, duration: float, runs: int, dt: float) -> None:
    motion = case_motion(case, robot.params).motion
    times = time_grid(duration, dt)
    n = times.size
    traj = simulate(robot, motion, times)
    rows = {
        "solve": _median_us(lambda: simulate(robot, motion, times), runs, n),
        "forces": _median_us(lambda: forces(traj, robot), runs, n),
        "forces-cold": _median_us(lambda: _cold(traj, robot), runs, n),
    }
    if case == "C":
        springs = simulate(robot, motion.with_suspension("springs"), times)
        cd = ContactDynamics(robot)
        rows["forces-springs"] = _median_us(lambda: forces(springs, robot), runs, n)
        rows["frames-only"] = _median_us(lambda: cd._frames(traj.q, traj.v, traj.a), runs, n)
    base = rows["solve"]
    print(f"case {case}, {n} instants, medians of {runs} runs (µs per instant):")
    for name, us in rows.items():
        print(f"  {name:15s} {us:8.1f} µs   × solve {us / base:5.2f}")
    print(f"  warm start: {rows['forces-cold'] / rows['forces']:.2f}x faster than the cold one")


if __name__ == "__main__":
    main()
