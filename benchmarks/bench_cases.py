"""Time the direct kinematics of the paper's cases: µs per configuration.

"µs per configuration" is the one figure of :mod:`robotnik_pin.views.timing` (the report's index, case
pages and paper page quote the same): the wall time of one ``simulate`` call (position by Newton,
velocity, acceleration and the 17-point table at every instant) divided by the number of
configurations, median of ``--runs`` calls in the same process, without model loading, file
writing, plotting or notebook overhead. Each figure is quoted with its ratio to a baseline
measured in the same run: one bare ``pin.computeJointJacobians`` + ``updateFramePlacements`` call
(the least any Pinocchio-based solver must pay per Newton step). The paper's 102-variable
formulation is timed beside the Pinocchio one.

Usage::

    python benchmarks/bench_cases.py [--runs 7] [--duration 2.0] [--dt 0.01] [--cases ACDW]
"""

from __future__ import annotations

import argparse
import statistics
import time

import pinocchio as pin

from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.motion.wheel_driven import WheelDrivenMotion
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import simulate_paper
from robotnik_pin.robot.model import load_robot
from robotnik_pin.views.timing import DEFINITION, time_simulation


def _baseline_us(robot, repeats: int = 20000) -> float:
    m, d = robot.model, robot.data
    q = robot.rest_configuration()
    t0 = time.perf_counter()
    for _ in range(repeats):
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
    return (time.perf_counter() - t0) / repeats * 1e6


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="simulate() calls per figure (median)")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time per case (s)")
    ap.add_argument("--dt", type=float, default=0.01, help="time step (s)")
    ap.add_argument("--cases", default="ACDW",
                    help="paper cases to time, e.g. ABCD; W: the wheel-driven mode driven by "
                         "case D's rear-wheel angles")
    args = ap.parse_args()
    robot = load_robot()
    times = time_grid(args.duration, args.dt)
    base = statistics.median(_baseline_us(robot) for _ in range(args.runs))
    forms = {"pinocchio": simulate, "paper": simulate_paper}
    print(DEFINITION.format(runs=args.runs))
    print(f"grid: {times.size} configurations ({args.duration:g} s at dt = {args.dt:g} s)")
    print(f"baseline (computeJointJacobians + updateFramePlacements): {base:.2f} µs "
          f"(median of {args.runs})")
    print(f"{'case':4s} {'formulation':12s} {'µs/config':>10s} {'baseline':>9s} "
          f"{'× baseline':>11s} {'× pinocchio':>12s}  spread (fastest–slowest run)")
    for case in args.cases.upper():
        if case == "W":  # the wheel-driven mode on case D's rear-wheel angles
            spec = case_motion("D", robot.params, duration=args.duration)
            start = spec.motion.path.evaluate(0.0)
            motion = WheelDrivenMotion(robot.params, spec.motion.inputs, reference="ground",
                                       start=(start.position[0], start.position[1],
                                              start.heading))
            runs = {"pinocchio": simulate}
        else:
            motion = case_motion(case, robot.params, duration=args.duration).motion
            runs = forms
        ref = None
        for name, fn in runs.items():
            # the baseline again beside every figure: the machine is shared and its speed drifts
            base = statistics.median(_baseline_us(robot, 5000) for _ in range(args.runs))
            timing = time_simulation(robot, motion, times, runs=args.runs, simulator=fn)
            us = timing.us_per_configuration
            ref = us if ref is None else ref
            fast, slow = timing.spread_us
            print(f"{case:4s} {name:12s} {us:10.1f} {base:9.2f} {us / base:11.1f} "
                  f"{us / ref:12.2f}  [{fast:.1f}, {slow:.1f}]")

if __name__ == "__main__":
    main()
