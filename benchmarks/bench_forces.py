"""Time the forces along a trajectory (issue 12): µs per instant of ``forces(traj, robot)``,
side by side with the solve of the same trajectory.

Each figure is the median of ``--runs`` calls in one process, on case C (10 s at ``--dt``):

- ``solve``: ``simulate`` of the paper's case C (Pinocchio formulation, the batched core), the
  baseline measured in the same run;
- ``forces``: :func:`robotnik_pin.core.dynamics.forces` on that trajectory (rnea, the frames and
  Jacobians of the wheels per instant, the contacts, the batched KKT solves at the loads' fixed
  point);
- ``forces-springs``: the same on the case's springs run;
- ``frames-only``: the Pinocchio part of ``forces`` (per instant: joint Jacobians, frame
  placements, five frame Jacobians, rnea), what a compiled split could not avoid.

Usage::

    python benchmarks/bench_forces.py [--runs 5] [--dt 0.01]
"""

from __future__ import annotations

import argparse
import statistics
import time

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
    motion = case_motion("C", robot.params).motion
    times = time_grid(10.0, args.dt)
    n = times.size
    traj = simulate(robot, motion, times)
    springs = simulate(robot, motion.with_suspension("springs"), times)
    cd = ContactDynamics(robot)
    rows = {
        "solve": _median_us(lambda: simulate(robot, motion, times), args.runs, n),
        "forces": _median_us(lambda: forces(traj, robot), args.runs, n),
        "forces-springs": _median_us(lambda: forces(springs, robot), args.runs, n),
        "frames-only": _median_us(lambda: cd._frames(traj.q, traj.v, traj.a), args.runs, n),
    }
    base = rows["solve"]
    print(f"case C, {n} instants, medians of {args.runs} runs (µs per instant):")
    for name, us in rows.items():
        print(f"  {name:15s} {us:8.1f} µs   × solve {us / base:5.2f}")


if __name__ == "__main__":
    main()
