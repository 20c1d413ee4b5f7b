"""Time a sweep (issue 13): runs per second of a 200-run sweep on 1 and on 2 local workers, side by
side in one run.

The sweep: case E (the bump under the left wheels, on the springs) at dt = 0.04 s (61
configurations per run), the spring stiffness (20 values) × the bump's height (10 values), every
shipped metric. Each figure is the wall time of ``run_sweep`` from a fresh folder, the embedded
``LocalCluster``'s start included (``--runs`` repeats, the median; the two worker counts take
turns, so a slow spell of this shared machine falls on both), and the scaling is the ratio of the
two rates measured here.

Usage::

    python benchmarks/bench_sweep.py [--runs 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from robotnik_pin.motion.scenario import example_scenarios
from robotnik_pin.views.sweep import load_sweep, run_sweep


def _sweep_file(folder: Path) -> Path:
    scenario = example_scenarios()["case-e"].read_text().replace("dt = 0.01", "dt = 0.04")
    (folder / "case-e-coarse.toml").write_text(scenario)
    ks = ", ".join(f"{k:.6g}" for k in np.geomspace(40.0, 800.0, 20))
    hs = ", ".join(f"{h:.6g}" for h in np.linspace(0.005, 0.05, 10))
    path = folder / "bench.toml"
    path.write_text(f'name = "bench"\nbase = "case-e-coarse.toml"\n[[axis]]\n'
                    f'key = "rocker.spring_stiffness"\nvalues = [{ks}]\n[[axis]]\n'
                    f'key = "terrain.height"\nvalues = [{hs}]\n')
    return path


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="sweeps per worker count (median)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sweep = load_sweep(_sweep_file(Path(tmp)))
        n = len(sweep.runs())
        walls: dict[int, list[float]] = {1: [], 2: []}
        for r in range(args.runs):
            for workers in walls:
                t0 = time.perf_counter()
                res = run_sweep(sweep, Path(tmp) / f"out-{workers}-{r}", workers=workers)
                walls[workers].append(time.perf_counter() - t0)
                assert res.ran == n
        rates = {w: n / statistics.median(times) for w, times in walls.items()}
        print(f"{n}-run sweep (case E at dt = 0.04 s), median of {args.runs}:")
        for workers, rate in rates.items():
            print(f"  {workers} worker{'s' if workers > 1 else ' '}  {rate:6.2f} runs/s")
        print(f"  scaling 2 / 1 workers: {rates[2] / rates[1]:.2f}×")


if __name__ == "__main__":
    main()
