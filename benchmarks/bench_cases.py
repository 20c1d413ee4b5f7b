"""Time the direct kinematics of the paper's cases: µs per configuration.

"µs per configuration" is the one figure of :mod:`robotnik_pin.views.timing` (the report's index, case
pages and paper page quote the same): the wall time of one ``simulate`` call (position by Newton,
velocity, acceleration and the 17-point table at every instant) divided by the number of
configurations, median of ``--runs`` calls in the same process, without model loading, file
writing, plotting or notebook overhead. Each figure is quoted with its ratio to a baseline
measured in the same run: one bare ``pin.computeJointJacobians`` + ``updateFramePlacements`` call
(the least any Pinocchio-based solver must pay per Newton step). The paper's 102-variable
formulation is timed beside the Pinocchio one.

Each case runs on its own grid, the one the report pages time (its whole duration at ``--dt``);
``--duration`` cuts it to its first seconds instead (a shorter run carries the per-run fixed costs,
about 2 ms, over fewer configurations).

Usage::

    python benchmarks/bench_cases.py [--runs 7] [--duration S] [--dt 0.01] [--cases ACDW]
"""

from __future__ import annotations

import argparse
import statistics
import time

import pinocchio as pin

from robotnik_pin.core.trajectory import simulate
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
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated time per case (s; default: the whole case)")
    ap.add_argument("--dt", type=float, default=0.01, help="time step (s)")
    ap.add_argument("--cases", default="ACDW",
                    help="paper cases to time, e.g. ABCD; W: the wheel-driven mode driven by "
                         "case D's rear-wheel angles")
    args = ap.parse_args()
    robot = load_robot()
    base = statistics.median(_baseline_us(robot) for _ in range(args.runs))
    forms = {"pinocchio": simulate, "paper": simulate_paper}
    print(DEFINITION.format(runs=args.runs))
    print(f"grids: {'each case whole' if args.duration is None else f'{args.duration:g} s'} at "
          f"dt = {args.dt:g} s")
    print(f"baseline (computeJointJacobians + updateFramePlacements): {base:.2f} µs "
          f"(median of {args.runs})")
    print(f"{'case':4s} {'configs':>7s} {'formulation':12s} {'µs/config':>10s} {'baseline':>9s} "
          f"{'× baseline':>11s} {'× pinocchio':>12s}  spread (fastest–slowest run)")
    for case in args.cases.upper():
        spec = case_motion("D" if case == "W" else case, robot.params, duration=args.duration)
        times = spec.times(args.dt)
        if case == "W":  # the wheel-driven mode on case D's rear-wheel angles
            start = spec.motion.path.evaluate(0.0)
            motion = WheelDrivenMotion(robot.params, spec.motion.inputs, reference="ground",
                                       start=(start.position[0], start.position[1],
                                              start.heading))
            runs = {"pinocchio": simulate}
        else:
            motion = spec.motion
            runs = forms
        ref = None
        for name, fn in runs.items():
            # the baseline again beside every figure: the machine is shared and its speed drifts
            base = statistics.median(_baseline_us(robot, 5000) for _ in range(args.runs))
            timing = time_simulation(robot, motion, times, runs=args.runs, simulator=fn)
            us = timing.us_per_configuration
            ref = us if ref is None else ref
            fast, slow = timing.spread_us
            print(f"{case:4s} {times.size:7d} {name:12s} {us:10.1f} {base:9.2f} {us / base:11.1f} "
                  f"{us / ref:12.2f}  [{fast:.1f}, {slow:.1f}]")

if __name__ == "__main__":
    main()
