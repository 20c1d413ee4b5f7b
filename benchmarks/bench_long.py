"""Long-run benchmark: 10⁶ configurations through the CLI's streaming path, with peak memory.

Runs one of the paper's cases (default case C, the circle, at dt = 10⁻³ s: 10⁶ configurations are
1000 s of driving, 660 m and 330 laps, far past the 117 m at which the old absolute Newton
tolerance stopped every run) through
:func:`robotnik_pin.views.outputs.run_to_files`, the function the ``case`` and ``run`` commands call:
the table is streamed in chunks to the chosen sink, the figure is drawn from the decimated copy,
and the files are staged and committed as the CLI does.

Reports:

- wall time of the whole call (solve + streamed writes + figures + commit), and of the solve with
  the streamed writes alone;
- the wall time per configuration written = that whole wall time / number of configurations
  (everything a user waits for per configuration of ``robotnik-pin case``). This is not the
  project's "µs per configuration" (:mod:`robotnik_pin.views.timing`: the solve alone, median of
  several runs, quoted by ``bench_cases.py`` and the reports); with ``--sink none`` the two
  measure nearly the same work;
- peak RSS of the process (``resource.getrusage(RUSAGE_SELF).ru_maxrss``), and the RSS before the
  run (Python, numpy, Pinocchio, matplotlib and the robot loaded), so the growth is visible;
- the size of the CSV (or Parquet) file.

Usage::

    python benchmarks/bench_long.py [--configurations 1000000] [--case C] [--dt 1e-3]
        [--sink csv|parquet|none] [--out DIR] [--formulation pinocchio|paper]

The figures of the closing note of issue 8 were measured with the defaults (and with
``--configurations 100000``).

Without ``--out`` the files go to a temporary folder that is removed at the end.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

from robotnik_pin.core.trajectory import simulate_to, time_grid
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.robot.model import load_robot
from robotnik_pin.views.outputs import StreamSolver, run_to_files


def _peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MB; ru_maxrss is in kB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class _Progress:
    """Prints a line every 10 % (for logs of long background runs)."""

    def __init__(self) -> None:
        self.start = time.perf_counter()
        self.next = 0.1

    def __call__(self, k: int, n: int) -> None:
        if k / n >= self.next:
            el = time.perf_counter() - self.start
            print(f"  {k}/{n} configurations, {el:.0f} s, peak RSS {_peak_rss_mb():.0f} MB",
                  file=sys.stderr, flush=True)
            self.next += 0.1


def main() -> None:
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configurations", type=int, default=1_000_000)
    ap.add_argument("--case", default="C", choices=["A", "B", "C"])
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--sink", choices=["csv", "parquet", "none"], default="csv")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--formulation", choices=["pinocchio", "paper"], default="pinocchio")
    args = ap.parse_args()
    if args.configurations < 2:
        ap.error("--configurations must be at least 2")
    robot = load_robot()
    n = args.configurations
    spec = case_motion(args.case, robot.params, duration=(n - 1) * args.dt)
    times = time_grid((n - 1) * args.dt, args.dt)
    solver: StreamSolver = simulate_to
    if args.formulation == "paper":
        from robotnik_pin.paper.formulation import simulate_paper_to

        solver = simulate_paper_to
    rss0 = _peak_rss_mb()
    with tempfile.TemporaryDirectory(prefix="bench_long_") as tmp:
        out = args.out if args.out is not None else Path(tmp)
        stem = f"case_{spec.name}"
        t0 = time.perf_counter()
        result = run_to_files(solver, robot, spec.motion, times, out, stem, title=spec.title,
                              panel=spec.name.lower(), csv=args.sink == "csv",
                              parquet=args.sink == "parquet", progress=_Progress())
        wall = time.perf_counter() - t0
        sizes = {p.suffix: p.stat().st_size for p in result.paths}
    s = result.summary
    print(f"case {spec.name} ({args.formulation}), dt = {args.dt:g} s, "
          f"{s['configurations']} configurations, sink {args.sink}")
    print(f"  wall time        {wall:9.1f} s   (solve + streamed writes {result.seconds:.1f} s, "
          f"figures and commit {wall - result.seconds:.1f} s)")
    print(f"  wall time per configuration written {wall / n * 1e6:8.1f} µs  "
          "(whole run_to_files call / N; not the solve-only µs per configuration of "
          "robotnik_pin.views.timing)")
    print(f"  peak RSS         {_peak_rss_mb():9.0f} MB  (before the run: {rss0:.0f} MB)")
    for suffix in (".csv", ".parquet"):
        if suffix in sizes:
            print(f"  {suffix[1:]} size {sizes[suffix] / 1e6:14.1f} MB")
    print(f"  max |Φ| = {s['max_residual']:.2e}, mean Newton iterations "
          f"{s['mean_iterations']:.3f}, decimated copy {result.trajectory.t.size} configurations")


if __name__ == "__main__":
    main()
