"""Command line: ``robotnik-pin``.

Subcommands:

- ``case A|B|C|D [--duration S] [--dt S] [--out DIR] [--velocity V] [--radius R]`` — run a paper
  case, write ``DIR/case_<X>.csv`` and ``DIR/case_<X>.png`` (case D also ``case_D_path.png``).
- ``run SCENARIO.toml [--out DIR]`` — run a user's path, write ``DIR/<name>.csv``, ``.png`` and
  ``_path.png``.
- ``view CASE`` — solve a case and play it in a live meshcat viewer (prints its URL).
- ``report [--out DIR] [--quick]`` — execute the notebooks and build the HTML reports.
- ``equations [--mode CODE] [--json]`` — the 102-variable formulation's equation breakdown.
- ``urdf [-p FILE] [-o FILE]`` — generate the URDF from a parameter file.
- ``modes`` — list the paper's driving modes and which are implemented.

Errors of the project's own type print one line ``robotnik-pin: error: …`` and exit with status 2;
outputs are written only after a successful run, atomically.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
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


def _case_times(spec, args: argparse.Namespace):
    from .trajectory import time_grid

    if spec.name == "D":
        return spec.times(args.dt)
    return time_grid(spec.duration, args.dt)


def _path_xy(motion):
    from .scenario import plan_view

    return plan_view(motion).xy


def _print_result(headline: str, modes: str, summary: Mapping[str, float],
                  paths: list[Path]) -> None:
    """One summary line of a solved run (its solver summary), then the files written."""
    print(f"{headline}: {summary['configurations']} configurations, mode(s) {modes}, "
          f"max |Φ| = {summary['max_residual']:.2e}, "
          f"mean Newton iterations {summary['mean_iterations']:.2f}")
    for p in paths:
        print(p)


def _cmd_case(args: argparse.Namespace) -> int:
    from .cases import case_motion
    from .outputs import StreamSolver, run_to_files
    from .trajectory import simulate_to

    robot = _robot(args)
    spec = case_motion(args.case, robot.params, duration=args.duration, velocity=args.velocity,
                       radius=args.radius)
    times = _case_times(spec, args)
    stem = f"case_{spec.name}"
    solver: StreamSolver = simulate_to
    if args.formulation == "paper":
        from .paper_formulation import simulate_paper_to

        solver = simulate_paper_to
    path_xy = _path_xy(spec.motion) if spec.name == "D" else None
    result = run_to_files(solver, robot, spec.motion, times, args.out, stem, title=spec.title,
                          panel=spec.name.lower(), path_xy=path_xy, parquet=args.parquet,
                          progress=Progress(f"case {spec.name} ({args.formulation})"))
    _print_result(f"{spec.title} [{args.formulation} formulation]", spec.mode, result.summary,
                  result.paths)
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from .outputs import run_to_files
    from .parameters import load_parameters
    from .scenario import load_scenario
    from .trajectory import simulate_to

    sc = load_scenario(args.scenario)
    base = load_parameters(args.parameters) if args.parameters is not None else None
    robot = sc.robot(base)
    motion = sc.motion(sc.parameters(base))
    result = run_to_files(simulate_to, robot, motion, sc.times(), args.out,
                          sc.name, title=f"Scenario {sc.name}", path_xy=sc.plan_view().xy,
                          parquet=args.parquet, name=f"scenario_{sc.name}",
                          progress=Progress(sc.name))
    _print_result(f"scenario {sc.name}", ", ".join(dict.fromkeys(sc.modes)), result.summary,
                  result.paths)
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from .cases import case_motion
    from .trajectory import simulate

    try:
        from .viz import view_trajectory
    except ImportError as exc:
        print(f"robotnik-pin: error: {exc}", file=sys.stderr)
        return 2
    robot = _robot(args, with_geometry=True)
    spec = case_motion(args.case, robot.params, duration=args.duration)
    traj = simulate(robot, spec.motion, _case_times(spec, args), name=f"case_{spec.name}",
                    progress=Progress(f"case {spec.name}"))
    url = view_trajectory(robot, traj, open_url=args.open)
    print(f"meshcat viewer: {url}", flush=True)
    if args.no_wait:
        return 0
    print("playing in a loop; press Ctrl-C to stop the viewer", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .reports import build_report

    index = build_report(args.out, quick=args.quick)
    print(index)
    return 0


def _cmd_equations(args: argparse.Namespace) -> int:
    import json

    from .cases import mode_example
    from .paper_formulation import equation_breakdown

    robot = _robot(args)
    motion = mode_example(args.mode, robot.params)
    info = equation_breakdown(robot, motion, t=args.time)
    if args.json:
        print(json.dumps(info, indent=2, ensure_ascii=False))
        return 0
    print(f"driving mode {info['mode']} at t = {info['time']:g} s: {info['variables']} variables "
          f"(17 points × 6), {info['equations']} equations, DOF eliminated: "
          f"{', '.join(info['dof']['names'])} (columns {info['dof']['indices']})")
    print(f"{'group':44s} {'count':>5s}  {'rows':>9s}  paper")
    for g in info["groups"]:
        rows = f"{g['rows'][0]}–{g['rows'][1]}"
        print(f"({g['key']}) {g['name']:40s} {g['count']:5d}  {rows:>9s}  {g['printed']}")
    for key, label in (("reduced", "reduced Jacobian"), ("full", "full Jacobian")):
        r = info[key]
        print(f"{label} {r['shape'][0]}×{r['shape'][1]}: rank {r['rank']}, "
              f"condition number {r['condition']:.4g}, smallest singular value "
              f"{r['singular_value_min']:.4g}")
    print(f"‖Φ‖∞ at the solved sample configuration: {info['residual']:.2e}")
    return 0


def _cmd_urdf(args: argparse.Namespace) -> int:
    from .io import atomic_write_text
    from .parameters import load_parameters
    from .urdf_build import build_urdf, shipped_urdf_path

    out = args.output or shipped_urdf_path()
    atomic_write_text(out, build_urdf(load_parameters(args.parameters)))
    print(out)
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
    pc.add_argument("case", type=str.upper, choices=["A", "B", "C", "D"],
                    help="the paper's case")
    pc.add_argument("--duration", type=_positive, default=None,
                    help="simulated time, s (default 10; case D: its whole path, 19.9)")
    pc.add_argument("--dt", type=_positive, default=0.01, help="time step, s")
    pc.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    pc.add_argument("--velocity", type=_positive, default=None,
                    help="case C: chassis speed v, m/s (default 6·R, case A's wheel speed)")
    pc.add_argument("--radius", type=_positive, default=None,
                    help="case C: curve radius R_c, m (default 2)")
    pc.add_argument("--parameters", type=Path, default=None,
                    help="robot parameter file (TOML); default: the shipped one")
    pc.add_argument("--formulation", choices=["pinocchio", "paper"], default="pinocchio",
                    help="Pinocchio model + constraints (default) or the paper's 102 variables")
    pc.add_argument("--parquet", action="store_true",
                    help="also write DIR/case_<X>.parquet (needs the 'parquet' extra)")
    pc.set_defaults(func=_cmd_case)

    pe = sub.add_parser("equations", help="the paper formulation's equation breakdown, rank and "
                                          "condition number for a driving mode")
    pe.add_argument("--mode", default="a.1.2.2", help="driving-mode code (default a.1.2.2)")
    pe.add_argument("--time", type=float, default=0.5, help="sample time of the mode's motion, s")
    pe.add_argument("--json", action="store_true", help="machine-readable output")
    pe.add_argument("--parameters", type=Path, default=None, help="robot parameter file")
    pe.set_defaults(func=_cmd_equations)

    pu = sub.add_parser("run", help="run a scenario file (TOML) and write CSV + PNG")
    pu.add_argument("scenario", type=Path, help="scenario file, see docs/scenarios.md")
    pu.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    pu.add_argument("--parameters", type=Path, default=None,
                    help="robot parameter file the scenario's [robot] table overrides")
    pu.add_argument("--parquet", action="store_true",
                    help="also write DIR/<name>.parquet (needs the 'parquet' extra)")
    pu.set_defaults(func=_cmd_run)

    pv = sub.add_parser("view", help="solve a case and play it in a live meshcat viewer")
    pv.add_argument("case", type=str.upper, choices=["A", "B", "C", "D"],
                    help="the paper's case")
    pv.add_argument("--duration", type=_positive, default=None,
                    help="simulated time, s (default 10; case D: its whole path)")
    pv.add_argument("--dt", type=_positive, default=0.01, help="time step, s")
    pv.add_argument("--open", action="store_true", help="open the URL in a browser")
    pv.add_argument("--no-wait", action="store_true",
                    help="print the URL and exit (the viewer stops with the process)")
    pv.add_argument("--parameters", type=Path, default=None, help="robot parameter file")
    pv.set_defaults(func=_cmd_view)

    pr = sub.add_parser("report", help="execute the notebooks and build the HTML reports")
    pr.add_argument("--out", type=Path, default=Path("reports"), help="output directory")
    pr.add_argument("--quick", action="store_true", help="short durations (for CI)")
    pr.set_defaults(func=_cmd_report)

    pg = sub.add_parser("urdf", help="generate the URDF from a parameter file")
    pg.add_argument("-p", "--parameters", type=Path, default=None,
                    help="parameter file (default: the shipped one)")
    pg.add_argument("-o", "--output", type=Path, default=None,
                    help="output URDF (default: rewrite the shipped urdf/robotnik.urdf)")
    pg.set_defaults(func=_cmd_urdf)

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
