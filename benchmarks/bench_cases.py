"""Time the direct kinematics of the paper's cases: median µs per configuration.

Each configuration = position (Newton) + velocity + acceleration + the 17-point table. Every figure
is the median of ``--runs`` runs on the same machine in the same process, and is quoted with its
ratio to a baseline measured in the same run: one bare ``pin.computeJointJacobians`` +
``updateFramePlacements`` call (the least any Pinocchio-based solver must pay per Newton step).
The paper's 102-variable formulation is timed beside the Pinocchio one when available.

Usage::

    python benchmarks/bench_cases.py [--runs 7] [--duration 2.0] [--dt 0.01]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin

from robotnik_pin.cases import case_motion
from robotnik_pin.model import load_robot
from robotnik_pin.trajectory import simulate, time_grid


def _baseline_us(robot, repeats: int = 20000) -> float:
    m, d = robot.model, robot.data
    q = robot.rest_configuration()
    t0 = time.perf_counter()
    for _ in range(repeats):
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
    return (time.perf_counter() - t0) / repeats * 1e6


def _formulations():
    out = {"pinocchio": simulate}
    try:
        from robotnik_pin.paper_formulation import simulate_paper
    except ImportError:
        return out
    out["paper"] = simulate_paper
    return out


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--dt", type=float, default=0.01)
    args = ap.parse_args()
    robot = load_robot()
    times = time_grid(args.duration, args.dt)
    baselines = []
    results: dict[tuple[str, str], list[float]] = {}
    forms = _formulations()
    for _ in range(args.runs):
        baselines.append(_baseline_us(robot))
        for case in ("A", "C"):
            spec = case_motion(case, robot.params, duration=args.duration)
            for name, fn in forms.items():
                t0 = time.perf_counter()
                fn(robot, spec.motion, times)
                results.setdefault((case, name), []).append(
                    (time.perf_counter() - t0) / times.size * 1e6)
    base = statistics.median(baselines)
    print(f"baseline (computeJointJacobians + updateFramePlacements): {base:.2f} µs "
          f"(median of {args.runs})")
    print(f"{'case':4s} {'formulation':12s} {'µs/config':>10s} {'× baseline':>11s} "
          f"{'× pinocchio':>12s}  spread")
    for (case, name), vals in sorted(results.items()):
        med = statistics.median(vals)
        ref = statistics.median(results[(case, "pinocchio")])
        print(f"{case:4s} {name:12s} {med:10.1f} {med / base:11.1f} {med / ref:12.2f}  "
              f"[{min(vals):.1f}, {max(vals):.1f}]")
    np.set_printoptions()


if __name__ == "__main__":
    main()
