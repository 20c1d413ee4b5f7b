"""Command line: ``robotnik-pin``.

Subcommands:

- ``case A|B|C [--duration S] [--dt S] [--out DIR] [--velocity V] [--radius R]`` — run a paper case,
  write ``DIR/case_<X>.csv`` and ``DIR/case_<X>.png``.
- ``modes`` — list the paper's driving modes and which are implemented.

Errors of the project's own type print one line ``robotnik-pin: error: …`` and exit with status 2;
outputs are written only after a successful run, atomically.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from .exceptions import RobotnikError

__all__ = ["main"]


class Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal, unless forced)."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last = 0.0
        self._start = time.perf_counter()

    def __call__(self, k: int, n: int) -> None:
        """Report k of n done."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if k < n and now - self._last < 0.1:
            return
        self._last = now
        width = 30
        filled = int(width * k / n)
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
                         f"{k}/{n} {now - self._start:5.1f} s")
        if k == n:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def _robot(args: argparse.Namespace, with_geometry: bool = False):
    from .model import load_robot, robot_from_parameters
    from .parameters import load_parameters

    if getattr(args, "parameters", None) is not None:
        return robot_from_parameters(load_parameters(args.parameters),
                                     with_geometry=with_geometry)
    return load_robot(with_geometry=with_geometry)


def _write_outputs(traj, out: Path, stem: str, figure: Callable[[], object]) -> list[Path]:
    """Write the CSV and the PNG of a trajectory atomically."""
    from .io import atomic_path
    from .plots import save_figure

    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{stem}.csv"
    png_path = out / f"{stem}.png"
    frame = traj.to_csv_frame()
    fig = figure()
    with atomic_path(csv_path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.17g")
    save_figure(fig, png_path)
    return [csv_path, png_path]


def _cmd_case(args: argparse.Namespace) -> int:
    from .cases import case_motion
    from .plots import case_figure
    from .trajectory import simulate, time_grid

    robot = _robot(args)
    spec = case_motion(args.case, robot.params, duration=args.duration, velocity=args.velocity,
                       radius=args.radius)
    times = time_grid(args.duration, args.dt)
    stem = f"case_{spec.name}"
    progress = Progress(f"case {spec.name}")
    traj = simulate(robot, spec.motion, times, name=stem, progress=progress)
    paths = _write_outputs(traj, args.out, stem, lambda: case_figure(traj, spec.title, spec.name.lower()))
    summary = traj.solver_summary()
    print(f"{spec.title}: {summary['configurations']} configurations, mode {spec.mode}, "
          f"max |Φ| = {summary['max_residual']:.2e}, "
          f"mean Newton iterations {summary['mean_iterations']:.2f}")
    for p in paths:
        print(p)
    return 0


def _cmd_modes(args: argparse.Namespace) -> int:
    from .modes import MODES

    for m in MODES:
        flag = "implemented" if m.implemented else "not implemented"
        print(f"{m.code:10s} {flag:16s} {m.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robotnik-pin``."""
    parser = argparse.ArgumentParser(
        prog="robotnik-pin",
        description="3D kinematics of the Robotnik four-wheeled, four-rocker skid-steer robot "
                    "(Pinocchio).")
    sub = parser.add_subparsers(dest="command", required=True)

    pc = sub.add_parser("case", help="run one of the paper's cases and write CSV + PNG")
    pc.add_argument("case", type=str.upper, choices=["A", "B", "C"], help="the paper's case")
    pc.add_argument("--duration", type=_positive, default=10.0, help="simulated time, s")
    pc.add_argument("--dt", type=_positive, default=0.01, help="time step, s")
    pc.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    pc.add_argument("--velocity", type=_positive, default=None,
                    help="case C: chassis speed v, m/s (default 6·R, case A's wheel speed)")
    pc.add_argument("--radius", type=_positive, default=None,
                    help="case C: curve radius R_c, m (default 2)")
    pc.add_argument("--parameters", type=Path, default=None,
                    help="robot parameter file (TOML); default: the shipped one")
    pc.set_defaults(func=_cmd_case)

    pm = sub.add_parser("modes", help="list the paper's driving modes")
    pm.set_defaults(func=_cmd_modes)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robotnik-pin`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RobotnikError as exc:
        print(f"robotnik-pin: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
