"""The paper's formulation through the one Newton, one configuration at a time, against its batched
loop (`simulate_paper`, blocks of up to 16) and the Pinocchio formulation, in the same run.

What it times, per configuration of a 2 s run at dt = 0.01 s: ``solvers.newton`` (from the
predictor q + q̇·h + ½q̈·h²) and ``solvers.solve_rates`` on ``PaperSystem``; the table is not built
(the paper's variables are the table). Medians of ``--runs`` runs.

Usage::

    python benchmarks/bench_one_newton.py [--runs 3] [--cases ACD]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import robotnik_pin as rp
from robotnik_pin.core.solvers import newton, solve_rates
from robotnik_pin.paper.formulation import PaperFormulation, PaperSystem


def _one_newton_us(robot, motion, times: np.ndarray) -> float:
    grid = motion.sample_grid(times)
    pf = PaperFormulation(robot, motion)
    form = PaperSystem(pf)
    data = form.create_data()
    t0 = time.perf_counter()
    q = pf.initial_guess(float(times[0]))
    v = a = np.zeros(form.nv)
    for k in range(times.size):
        sample = grid.row(k)
        if k:
            h = float(times[k] - times[k - 1])
            q = q + (v + 0.5 * h * a) * h
        res = newton(form, data, q, sample, tol=1e-12, raise_on_failure=True,
                     max_iterations=40 if k == 0 else 25)
        q = res.q
        vel, acc = solve_rates(form, data, sample, check=res.iterations == 0)
        v, a = vel.v, acc.a
    return (time.perf_counter() - t0) / times.size * 1e6


def _timed_us(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return (time.perf_counter() - t0) / args[-1].size * 1e6


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per figure (median)")
    ap.add_argument("--cases", default="ACD", help="paper cases, e.g. ACD")
    args = ap.parse_args()
    robot = rp.load_robot()
    times = rp.time_grid(2.0, 0.01)
    print(f"µs per configuration, median of {args.runs} runs, {times.size} configurations")
    print(f"{'case':4s} {'paper, one Newton':>18s} {'paper, blocks':>14s} {'pinocchio':>10s}")
    for case in args.cases.upper():
        motion = rp.case_motion(case, robot.params).motion
        one, blocks, pin_us = [], [], []
        for _ in range(args.runs):
            one.append(_one_newton_us(robot, motion, times))
            blocks.append(_timed_us(rp.simulate_paper, robot, motion, times))
            pin_us.append(_timed_us(rp.simulate, robot, motion, times))
        print(f"{case:4s} {statistics.median(one):18.1f} {statistics.median(blocks):14.1f} "
              f"{statistics.median(pin_us):10.1f}")


if __name__ == "__main__":
    main()
