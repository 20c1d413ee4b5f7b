"""Time the springs closure on terrain (issue 10): µs per configuration, side by side with flat.

The figure is :mod:`robotnik_pin.views.timing`'s "µs per configuration" (median of ``--runs``
``simulate`` calls in one process; Newton, velocities, accelerations, the table and the forces).
Runs, each on its whole grid at ``--dt``:

- ``bump-heightmap``: case E (a 5 cm, 0.6 m cosine bump under the left wheels, 0.3 m/s) with the
  bump sampled on a 2 cm heightmap (biquintic spline), on the springs — the issue's figure;
- ``bump-analytic``: the same on the analytic bump;
- ``flat-springs``: the same path on flat ground, on the springs (closed-form plane contact);
- ``flat-paper``: the same path on flat ground with the paper's closure (the batched core).

Each figure is quoted with its ratio to ``flat-paper`` measured in the same run, and beside the
bare ``computeJointJacobians + updateFramePlacements`` baseline of ``bench_cases.py``.

Usage::

    python benchmarks/bench_terrain.py [--runs 5] [--dt 0.01]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
from bench_cases import _baseline_us

from robotnik_pin.core.trajectory import time_grid
from robotnik_pin.motion.paths import Line
from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment, drive
from robotnik_pin.robot.model import load_robot
from robotnik_pin.terrain.contact import SurfaceTerrain
from robotnik_pin.terrain.surfaces import CosineBump, Heightmap
from robotnik_pin.views.timing import DEFINITION, time_simulation

BUMP = CosineBump(0.05, 0.6, 0.5, y_min=0.0, edge=0.1)


def _heightmap(step: float = 0.02) -> Heightmap:
    x = np.arange(-1.0, 3.5 + 1e-9, step)
    y = np.arange(-1.0, 1.0 + 1e-9, step)
    X, Y = np.meshgrid(x, y)
    return Heightmap(BUMP.height(X, Y), x[0], x[-1], y[0], y[-1], source="bench: bump")


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="simulate() calls per figure (median)")
    ap.add_argument("--dt", type=float, default=0.01, help="time step (s)")
    args = ap.parse_args()
    robot = load_robot()
    profile = SpeedProfile([SpeedSegment(2.4)], speed=0.3)
    path = Line(length=2.4)
    times = time_grid(profile.duration, args.dt)
    runs = {
        "flat-paper": drive(robot.params, path, profile),
        "flat-springs": drive(robot.params, path, profile, suspension="springs"),
        "bump-analytic": drive(robot.params, path, profile, terrain=SurfaceTerrain(BUMP)),
        "bump-heightmap": drive(robot.params, path, profile,
                                terrain=SurfaceTerrain(_heightmap())),
    }
    print(DEFINITION.format(runs=args.runs))
    print(f"grid: {times.size} configurations ({times[-1]:g} s at dt = {args.dt:g} s)")
    print(f"{'run':15s} {'µs/config':>10s} {'× flat-paper':>13s} {'baseline':>9s} "
          f"{'× baseline':>11s}  spread (fastest–slowest run)")
    ref = None
    for name, motion in runs.items():
        base = statistics.median(_baseline_us(robot, 5000) for _ in range(args.runs))
        timing = time_simulation(robot, motion, times, runs=args.runs)
        us = timing.us_per_configuration
        ref = us if ref is None else ref
        fast, slow = timing.spread_us
        print(f"{name:15s} {us:10.1f} {us / ref:13.1f} {base:9.2f} {us / base:11.1f}  "
              f"[{fast:.1f}, {slow:.1f}]")


if __name__ == "__main__":
    main()
