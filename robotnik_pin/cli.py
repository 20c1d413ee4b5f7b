"""Command line: ``robotnik-pin``.

Subcommands:

- ``case A|B|C|D [--duration S] [--dt S] [--out DIR] [--velocity V] [--radius R]`` — run a paper
  case, write ``DIR/case_<X>.csv`` and ``DIR/case_<X>.png`` (case D also ``case_D_path.png``).
- ``run SCENARIO.toml [--out DIR]`` — run a user's path, write ``DIR/<name>.csv``, ``.png`` and
  ``_path.png``.
- ``view CASE`` — solve a case and play it in a live meshcat viewer (prints its URL).
- ``report [--out DIR] [--quick]`` — execute the notebooks and build the HTML reports.
- ``equations [--mode CODE] [--json]`` — the 102-variable formulation's equation breakdown and
  the names of the 102 variables.
- ``urdf [-p FILE] [-o FILE]`` — generate the URDF from a parameter file (to stdout without
  ``-o``); ``urdf --update-shipped`` regenerates the URDF shipped in the package (maintainers).
- ``modes`` — list the paper's driving modes, sorted by code, and which are implemented.

``case`` and ``run`` take ``--max-configurations N`` (the run size limit,
:mod:`robotnik_pin.util.limits`) and ``--quiet``; ``case``, ``run`` and ``report`` show a progress bar
(tqdm, on stderr) when stderr is a terminal, unless ``--quiet``.

Every bad input ends in one line ``robotnik-pin: error: …`` on stderr naming the option, key or
path and the reason, and exit status 2: errors of the project's own type and the parser's own.
Inputs are checked first, then the output folder (created if missing, probed for writing, output
names not taken by directories), and only then is anything solved; outputs are written only after a
successful run, atomically. A closed stdout (``robotnik-pin equations | head -2``) ends the command
quietly.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn, cast

from robotnik_pin.exceptions import InputError, OutputError, RobotnikError

__all__ = ["main"]


PROG = "robotnik-pin"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line ``robotnik-pin: error: …``, exit status 2."""

    def error(self, message: str) -> NoReturn:
        """Print the one-line error (naming the option) and exit with status 2."""
        self.exit(2, f"{PROG}: error: {message} (see '{self.prog} --help')\n")


@contextlib.contextmanager
def progress_bar(label: str, quiet: bool = False, unit: str = "conf"
                 ) -> Iterator[Callable[[int, int], None]]:
    """A ``progress(k, n)`` callback that drives a tqdm bar on stderr.

    The bar shows only when stderr is a terminal (tqdm's ``disable=None``) and not ``quiet``; it
    is created at the first call (when ``n`` is known) and closed when the block ends.

    Args:
        label: Text before the bar.
        quiet: Never show anything.
        unit: What the bar counts (configurations; a sweep's runs).
    """
    from tqdm import tqdm

    bars: list[tqdm] = []

    def progress(k: int, n: int) -> None:
        if not bars:
            bars.append(tqdm(total=n, desc=label, unit=unit, file=sys.stderr,
                             disable=True if quiet else None, dynamic_ncols=True))
        bars[0].update(k - bars[0].n)

    try:
        yield progress
    finally:
        for bar in bars:
            bar.close()


def _max_configurations(text: str) -> int:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not (value >= 1 and value < float("inf")) or value != int(value):
        raise argparse.ArgumentTypeError(f"must be a positive whole number, got {text}")
    return int(value)


@contextlib.contextmanager
def _output_folder(path: Path, files: Sequence[str], option: str = "--out") -> Iterator[Path]:
    """Check (and create) the output folder before a solve; remove what was created on failure.

    The folders this call creates (``path`` and missing parents) are removed again if the block
    fails and they are still empty, so that a failed run leaves nothing behind.
    """
    from robotnik_pin.util.io import prepare_output_dir

    created = []
    for folder in (path, *path.parents):
        if folder.exists() or folder.is_symlink():
            break
        created.append(folder)
    try:
        yield prepare_output_dir(path, option=option, files=files)
    except BaseException:
        for made in created:
            with contextlib.suppress(OSError):
                made.rmdir()
        raise


def _check_parquet(args: argparse.Namespace) -> None:
    from robotnik_pin.views.outputs import require_pyarrow

    if args.parquet:
        require_pyarrow("--parquet")


def _positive(text: str) -> float:
    """An option's positive finite number (:func:`~robotnik_pin.util.validation.check_number`); argparse
    names the option in its error."""
    from robotnik_pin.util.validation import check_number

    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    return check_number(value, argparse.ArgumentTypeError, positive=True)


def _robot(args: argparse.Namespace, with_geometry: bool = False):
    from robotnik_pin.robot.model import load_robot, robot_from_parameters
    from robotnik_pin.robot.parameters import load_parameters

    if getattr(args, "parameters", None) is not None:
        return robot_from_parameters(load_parameters(args.parameters),
                                     with_geometry=with_geometry)
    return load_robot(with_geometry=with_geometry)


def _case_times(spec, args: argparse.Namespace):
    from robotnik_pin.core.trajectory import time_grid

    limit = getattr(args, "max_configurations", None)
    if spec.name == "D":
        return spec.times(args.dt, max_configurations=limit)
    return time_grid(spec.duration, args.dt, max_configurations=limit)


def _output_names(stem: str, *, path_png: bool, parquet: bool) -> list[str]:
    names = [f"{stem}.csv", f"{stem}.png"]
    if path_png:
        names.append(f"{stem}_path.png")
    if parquet:
        names.append(f"{stem}.parquet")
    return names


def _plan(motion):
    from robotnik_pin.motion.scenario import plan_view

    return plan_view(motion)


def _print_result(headline: str, modes: str, summary: Mapping[str, float],
                  paths: list[Path]) -> None:
    """One summary line of a solved run (its solver summary), then the files written."""
    print(f"{headline}: {summary['configurations']} configurations, mode(s) {modes}, "
          f"max |Φ| = {summary['max_residual']:.2e}, "
          f"mean Newton iterations {summary['mean_iterations']:.2f}")
    for p in paths:
        print(p)


def _cmd_case(args: argparse.Namespace) -> int:
    from robotnik_pin.core.trajectory import simulate_to
    from robotnik_pin.paper.cases import case_motion
    from robotnik_pin.views.outputs import StreamSolver, run_to_files

    _check_parquet(args)
    robot = _robot(args)
    spec = case_motion(args.case, robot.params, duration=args.duration, velocity=args.velocity,
                       radius=args.radius)
    times = _case_times(spec, args)
    stem = f"case_{spec.name}"
    motion = spec.motion
    label = args.formulation
    if args.suspension == "springs":
        if args.formulation == "paper":
            raise InputError("the paper's formulation has no springs: --suspension springs goes "
                             "with the Pinocchio formulation", name="--suspension")
        motion = motion.with_suspension("springs")
        stem, label = f"{stem}_springs", "springs closure"
    solver: StreamSolver = simulate_to
    if args.formulation == "paper" and args.forces:
        raise InputError("the forces need the Pinocchio model's state: drop --formulation paper "
                         "(the two formulations agree to 1e-9)", name="--forces")
    if args.formulation == "paper":
        from robotnik_pin.paper.formulation import simulate_paper_to

        solver = cast(StreamSolver, simulate_paper_to)  # path-driven motions only: a case's
    plan = _plan(spec.motion) if spec.name == "D" else None
    names = _output_names(stem, path_png=plan is not None, parquet=args.parquet)
    sinks: list = []
    more = _forces_sinks(args, robot, motion.terrain, stem, f"{spec.title} [{label}]", names,
                         sinks)
    with (_output_folder(args.out, names),
          progress_bar(f"case {spec.name} ({label})", args.quiet) as progress):
        result = run_to_files(solver, robot, motion, times, args.out, stem,
                              title=spec.title, panel=spec.name.lower(), path=plan,
                              parquet=args.parquet, progress=progress, more_sinks=more)
    _print_result(f"{spec.title} [{label}]" if args.suspension == "springs" else
                  f"{spec.title} [{args.formulation} formulation]", spec.mode, result.summary,
                  result.paths)
    _print_sinks(sinks)
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from robotnik_pin.core.trajectory import simulate_to
    from robotnik_pin.motion.scenario import load_scenario
    from robotnik_pin.robot.parameters import load_parameters
    from robotnik_pin.views.outputs import run_to_files

    _check_parquet(args)
    sc = load_scenario(args.scenario)
    base = load_parameters(args.parameters) if args.parameters is not None else None
    robot = sc.robot(base)
    motion = sc.motion(sc.parameters(base))  # every check of the scenario for these parameters
    times = sc.times(max_configurations=args.max_configurations)  # the size limit
    names = _output_names(sc.name, path_png=True, parquet=args.parquet)
    sinks: list = []
    more = _forces_sinks(args, robot, motion.terrain, sc.name, f"scenario {sc.name}", names,
                         sinks)
    with (_output_folder(args.out, names),
          progress_bar(sc.name, args.quiet) as progress):
        result = run_to_files(simulate_to, robot, motion, times, args.out, sc.name,
                              title=f"Scenario {sc.name}", path=sc.plan_view(),
                              parquet=args.parquet, name=f"scenario_{sc.name}",
                              progress=progress, more_sinks=more)
    _print_result(f"scenario {sc.name}", ", ".join(dict.fromkeys(sc.modes)), result.summary,
                  result.paths)
    _print_sinks(sinks)
    return 0


def _cmd_drive(args: argparse.Namespace) -> int:
    from robotnik_pin.core.trajectory import simulate_to
    from robotnik_pin.motion.modes import WheelInputs
    from robotnik_pin.motion.wheel_driven import WheelDrivenMotion, log_motion
    from robotnik_pin.util.validation import uniform_times
    from robotnik_pin.views.odometry import OdometryErrorSink
    from robotnik_pin.views.outputs import run_to_files

    _check_parquet(args)
    robot = _robot(args)
    terrain = None
    if args.terrain is not None:
        from robotnik_pin.terrain.contact import as_terrain
        from robotnik_pin.terrain.loading import load_terrain

        terrain = as_terrain(load_terrain(args.terrain))
    truth = None
    plan = None
    start = (0.0, 0.0, 0.0)
    inputs: WheelInputs
    if args.input.suffix.lower() == ".toml":  # a scenario's path: the inverse of the slip map
        from robotnik_pin.motion.scenario import load_scenario
        from robotnik_pin.motion.slip import SlipPathInputs

        sc = load_scenario(args.input)
        if args.terrain is not None:
            raise InputError("a scenario names its own terrain", name="--terrain")
        params = sc.parameters(robot.params)
        sc.motion(params)  # the scenario's own checks for these parameters
        robot = sc.robot(robot.params)
        terrain = sc.terrain
        inputs = SlipPathInputs(params, sc.path, sc.profile)
        start, plan = inputs.start, sc.plan_view()
    else:  # a wheel log, or an odometry log (its truth, when it has one, gives the start)
        motion, log = log_motion(robot.params, args.input, terrain, reference=args.reference,
                                 suspension=args.suspension,
                                 start=None if args.start is None else tuple(args.start))
        inputs = cast(Any, motion.inputs)  # a log's inputs: SplineInputs (t_start, t_end)
        truth = log.truth if log is not None else None
    if plan is not None:
        if args.start is not None:
            start = tuple(args.start)
        motion = WheelDrivenMotion(robot.params, inputs, terrain, start=start,
                                   reference=args.reference, suspension=args.suspension)
    duration = inputs.t_end - inputs.t_start
    if args.dt > duration:
        raise InputError(f"{args.dt:g} s is longer than the wheel log's duration, {duration:g} s "
                         f"({inputs.t_start:g} to {inputs.t_end:g} s)", name="--dt")
    times = uniform_times(inputs.t_start, duration, args.dt, end="floor",
                          error=lambda m: InputError(m, name="--dt"),
                          max_configurations=args.max_configurations)
    stem = args.input.stem
    names = _output_names(stem, path_png=True, parquet=args.parquet)
    extra = None
    if plan is not None:  # the wheel commands, a wheel log that drive reads back
        names.append(f"{stem}_wheels.csv")
        extra = {f"{stem}_wheels.csv": _wheel_commands(inputs, times)}
    sinks: list = []
    forces = _forces_sinks(args, robot, motion.terrain, stem, f"drive {args.input.name}", names,
                           sinks)
    more = forces
    if truth is not None:
        names += [f"{stem}_odometry.csv", f"{stem}_odometry.png"]

        def more(stage):
            sinks.append(OdometryErrorSink(
                log.t, truth, stage(f"{stem}_odometry.csv"),
                figure=stage(f"{stem}_odometry.png"),
                title=f"Odometry of {args.input.name} ({motion.slip.model} slip model) "
                      "against the log's truth"))
            return forces(stage) if forces is not None else sinks

    with (_output_folder(args.out, names),
          progress_bar(f"drive {args.input.name}", args.quiet) as progress):
        result = run_to_files(simulate_to, robot, motion, times, args.out, stem,
                              title=f"Wheel-driven: {args.input.name}", path_png=True,
                              path=plan, parquet=args.parquet, name=f"drive_{stem}",
                              progress=progress, more_sinks=more, extra=extra)
    closure = ("" if motion.suspension == "paper" else
               f", on the springs over {args.terrain or 'flat ground'}")
    _print_result(f"drive {args.input.name} ({args.reference}-referenced wheel angles, "
                  f"{robot.params.drive_configuration} drive, {motion.slip.model} slip"
                  f"{closure})", motion.mode, result.summary, result.paths)
    _print_sinks(sinks)
    return 0


def _forces_sinks(args: argparse.Namespace, robot, terrain, stem: str, title: str,
                  names: list[str], sinks: list):
    """With ``--forces``: the forces' files joined to ``names`` and the ``more_sinks`` factory
    that appends a :class:`~robotnik_pin.views.forces.ForcesSink` to ``sinks``; else None."""
    if not args.forces:
        return None
    from robotnik_pin.views.forces import ForcesSink

    names += [f"{stem}_forces.csv", f"{stem}_forces.png"]
    if args.parquet:
        names.append(f"{stem}_forces.parquet")

    def more(stage):
        sinks.append(ForcesSink(
            robot, terrain, path=stage(f"{stem}_forces.csv"),
            parquet=stage(f"{stem}_forces.parquet") if args.parquet else None,
            figure=stage(f"{stem}_forces.png"), title=f"Forces: {title}"))
        return sinks

    return more


def _print_sinks(sinks: list) -> None:
    """The summaries of the extra sinks of a run (odometry errors, forces)."""
    for sink in sinks:
        lines = sink.summary_lines() if hasattr(sink, "summary_lines") else \
            sink.summary().lines()
        print("\n".join(lines))


def _wheel_commands(inputs, times) -> str:
    """The wheel angles at the run's times as a wheel log that ``drive`` reads back (t, theta_6,
    theta_8; relative to the chassis, :func:`~robotnik_pin.motion.wheel_inputs.wheel_log_text`)."""
    from robotnik_pin.motion.wheel_inputs import wheel_log_text

    D = inputs.derivatives_at(times)
    return wheel_log_text(times, D[:, 0])


def _cmd_sweep(args: argparse.Namespace) -> int:
    from robotnik_pin.views.sweep import load_sweep, run_sweep

    sweep = load_sweep(args.sweep)
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"{args.out} is not a folder", name="--out")

    def started(dashboard: str | None, total: int, done: int) -> None:
        where = f"scheduler {args.scheduler}" if args.scheduler else "a local Dask cluster"
        print(f"sweep {sweep.name}: {total} runs ({done} already done) on {where}"
              + (f"; dashboard {dashboard}" if dashboard else ""), flush=True)

    with progress_bar(f"sweep {sweep.name}", args.quiet, unit="run") as progress:
        result = run_sweep(sweep, args.out, workers=args.workers, scheduler=args.scheduler,
                           progress=progress, on_start=started)
    rate = result.ran / result.seconds if result.seconds > 0 else 0.0
    print(f"sweep {sweep.name}: {result.total} runs, {result.ran} run now ({rate:.3g} runs/s), "
          f"{result.resumed} found finished, {result.failed} failed (rows with their errors)")
    print(result.folder)
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from robotnik_pin.motion.calibration import (
        CalibrationError,
        calibrate,
        load_odometry_log,
        write_parameters,
    )
    from robotnik_pin.robot.parameters import default_parameters, load_parameters

    params = (load_parameters(args.parameters) if args.parameters is not None
              else default_parameters())
    if args.configuration is not None:
        params = params.with_overrides({"drive": {"configuration": args.configuration}})
    logs = [load_odometry_log(path, params.drive_configuration) for path in args.logs]
    models = [args.model] if args.model is not None else ["icr", "power"]
    fits = []
    for model in models:
        try:
            fits.append(calibrate(logs, params, model))
        except CalibrationError as exc:
            if len(models) == 1:
                raise
            print(f"{model}: no fit ({exc})")
    if not fits:
        raise CalibrationError("no model could be fitted to these logs", name="--model")
    for fit in fits:
        held = (f"held-out final error {', '.join(f'{e:.3g}' for e in fit.held_out)} % "
                f"(mean {fit.held_out.mean():.3g} %)" if fit.held_out.size
                else "held-out error: needs two logs or more")
        print(f"{fit.model}: {held}")
        for name, value, sigma in zip(fit.names, fit.values, fit.sigma, strict=True):
            print(f"  slip.{name:15s} = {value:.6g} ± {sigma:.2g} (1σ)")
        for log, rp_, ry, fe in zip(logs, fit.rms_position, fit.rms_yaw, fit.final_error,
                                     strict=True):
            print(f"  {log.name}: RMS position {rp_:.3g} m, RMS yaw {ry:.3g} rad, final "
                  f"error {fe:.3g} % of {log.distance:.3g} m")

    def score(f):  # the held-out error chooses; with one log, the fit's own final error
        return float(f.held_out.mean() if f.held_out.size else f.final_error.mean())

    best = min(fits, key=score)
    if len(models) > 1:
        print(f"chosen: {best.model} (the lower {'held-out' if best.held_out.size else 'final'} "
              "error)" if len(fits) > 1 else f"chosen: {best.model} (the only fit)")
    if args.out is not None:
        write_parameters(args.out, best.parameters)
        print(f"wrote {args.out}")
    return 0


def _case_or_scenario(text: str) -> str:
    """A case letter (any case) or a scenario file name (.toml)."""
    if text.upper() in ("A", "B", "C", "D"):
        return text.upper()
    if text.lower().endswith(".toml"):
        return text
    raise argparse.ArgumentTypeError(f"expected A, B, C, D or a scenario file (.toml), got "
                                     f"{text!r}")


def _cmd_view(args: argparse.Namespace) -> int:
    from robotnik_pin.core.trajectory import simulate
    from robotnik_pin.paper.cases import case_motion

    try:
        from robotnik_pin.views.viz import view_trajectory
    except ImportError as exc:
        print(f"robotnik-pin: error: {exc}", file=sys.stderr)
        return 2
    robot = _robot(args, with_geometry=True)
    terrain = None
    if args.case.upper() in ("A", "B", "C", "D"):
        spec = case_motion(args.case, robot.params, duration=args.duration)
        with progress_bar(f"case {spec.name}") as progress:
            traj = simulate(robot, spec.motion, _case_times(spec, args),
                            name=f"case_{spec.name}", progress=progress)
    else:  # a scenario file, on its terrain
        from robotnik_pin.motion.scenario import load_scenario

        sc = load_scenario(Path(args.case))
        terrain = sc.terrain
        with progress_bar(f"scenario {sc.name}") as progress:
            traj = simulate(robot, sc.motion(robot.params), sc.times(),
                            name=f"scenario_{sc.name}", progress=progress)
    url = view_trajectory(robot, traj, open_url=args.open, terrain=terrain)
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
    from robotnik_pin.util.io import prepare_output_dir
    from robotnik_pin.views.reports import build_report

    prepare_output_dir(args.out, option="--out")  # before executing any notebook
    index = build_report(args.out, quick=args.quick, progress=False if args.quiet else None)
    print(index)
    return 0


def _cmd_equations(args: argparse.Namespace) -> int:
    import json

    from robotnik_pin.core.statics import springs_row_table
    from robotnik_pin.core.wheel_rows import row_table
    from robotnik_pin.motion.wheel_driven import WHEEL_DRIVEN_MODE, plan_for_mode
    from robotnik_pin.paper.analysis import equation_breakdown
    from robotnik_pin.paper.cases import mode_example
    from robotnik_pin.paper.formulation import VARIABLE_NAMES
    from robotnik_pin.terrain.planes import FlatTerrain

    robot = _robot(args)
    plan = plan_for_mode(args.mode, args.suspension)
    springs = plan.suspension == "springs"
    unknowns: list[dict[str, str]] = []
    if springs:
        rows, unknowns = springs_row_table(robot, drivers=plan.drivers,
                                           rolling=plan.planar is not None)
    else:
        rows = row_table(robot, FlatTerrain(), plan)
    wheel_driven = args.mode.strip() == WHEEL_DRIVEN_MODE
    paper = not wheel_driven and not springs  # the paper's formulation: its own modes
    info: dict = equation_breakdown(robot, mode_example(args.mode, robot.params),
                                    t=args.time) if paper else {"mode": args.mode.strip()}
    info["plan"] = {"prescribed": list(plan.prescribed), "planar": plan.planar,
                    "drivers": plan.drivers, "suspension": plan.suspension}
    info["rows"] = rows
    if springs:
        info["unknowns"] = unknowns
    if paper:
        info["variable_names"] = list(info.get("variable_names") or VARIABLE_NAMES)
    if args.json:
        print(json.dumps(info, indent=2, ensure_ascii=False))
        return 0
    free = [c for c in ("x", "y", "z", "phi", "theta", "psi") if c not in plan.prescribed]
    if springs:
        forces = [u["unknown"] for u in unknowns[robot.nv:]]
        per = sum(r["problems"] != "velocity" for r in rows)
        where = (f"{per} rows per problem ({len(rows)} listed: x, y, φ held in the position "
                 "problem, the tyres' rolling rows in the velocity problem)"
                 if plan.planar is not None else f"{len(rows)} rows")
        decided = ("x, y, phi come from the rear tyres rolling on the surface, z, theta, psi "
                   "and the rockers from the equilibrium" if plan.planar is not None else
                   f"{', '.join(free)} and the rockers come from the equilibrium")
        print(f"driving mode {info['mode']} on the springs closure: {where}, "
              f"{len(unknowns)} unknowns = {robot.nv} (q, tangent space) + {len(forces)} forces "
              f"({', '.join(forces)}); the mode prescribes "
              f"{', '.join(plan.prescribed) or 'nothing of the chassis'}; {decided} "
              "(docs/suspension.md)")
    else:
        print(f"driving mode {info['mode']}: the Pinocchio formulation's rows, {robot.nv} per "
              f"problem (nv = {robot.nv}); the mode prescribes {', '.join(plan.prescribed)}"
              + (f"; {', '.join(free)} come from the rolling rows, integrated on the manifold"
                 if free else ""))
    print(f"  {'row':18s} {'group':15s} {'problems':18s} says")
    for r in rows:
        print(f"  {r['row']:18s} {r['group']:15s} {r['problems']:18s} {r['says']}")
    if springs:
        print("  force unknowns:")
        for u in unknowns[robot.nv:]:
            print(f"  {u['unknown']:18s} {u['says']}")
        print("the paper's 102-variable formulation reproduces the paper's closure on flat "
              "ground; it has no springs")
        return 0
    if wheel_driven:
        print("the paper's 102-variable formulation here drives the path-driven modes only; "
              "its breakdown is shown for the paper's codes (robotnik-pin modes)")
        return 0
    names = info["variable_names"]  # point-major: x_1 … psi_17
    print()
    print(f"the paper's formulation at t = {info['time']:g} s: {info['variables']} variables "
          f"(17 points × 6), {info['equations']} equations, DOF eliminated: "
          f"{', '.join(info['dof']['names'])} (columns {info['dof']['indices']})")
    print(f"{'group':44s} {'count':>5s}  {'rows':>9s}  paper")
    for g in info["groups"]:
        span = f"{g['rows'][0]}–{g['rows'][1]}"
        print(f"({g['key']}) {g['name']:40s} {g['count']:5d}  {span:>9s}  {g['printed']}")
    for key, label in (("reduced", "reduced Jacobian"), ("full", "full Jacobian")):
        r = info[key]
        print(f"{label} {r['shape'][0]}×{r['shape'][1]}: rank {r['rank']}, "
              f"condition number {r['condition']:.4g}, smallest singular value "
              f"{r['singular_value_min']:.4g}")
    print(f"‖Φ‖∞ at the solved sample configuration: {info['residual']:.2e}")
    print(f"the {len(names)} variables (6 per point: x, y, z, φ, θ, ψ of points 1–17):")
    for i in range(0, len(names), 6):
        print("  " + ", ".join(names[i:i + 6]))
    return 0


def _cmd_urdf(args: argparse.Namespace) -> int:
    from robotnik_pin.robot.parameters import load_parameters
    from robotnik_pin.robot.urdf_build import build_urdf, shipped_urdf_path
    from robotnik_pin.util.io import atomic_write_text, prepare_output_dir

    if args.update_shipped and (args.output is not None or args.parameters is not None):
        raise RobotnikError("--update-shipped regenerates the shipped URDF from the shipped "
                            "parameters; it takes neither -p nor -o")
    text = build_urdf(load_parameters(args.parameters))
    if args.update_shipped:
        out = shipped_urdf_path()
    elif args.output is not None:
        out = args.output
        if out.is_dir():
            raise OutputError("is a directory; give the URDF file's name", path=out, option="-o")
        prepare_output_dir(out.parent, option="-o")
    else:
        sys.stdout.write(text)
        return 0
    atomic_write_text(out, text)
    print(out)
    return 0


def _cmd_modes(args: argparse.Namespace) -> int:
    from robotnik_pin.motion.modes import MODES

    for m in sorted(MODES, key=lambda m: m.code):
        flag = "implemented" if m.implemented else "not implemented"
        closure = "paper|springs" if m.surface == "a" else "springs"
        print(f"{m.code:10s} {flag:16s} {closure:14s} {m.description}")
    print(f"{'a.w':10s} {'implemented':16s} {'paper':14s} smooth flat horizontal surface; "
          "trajectory from the rear wheels' angles (direct kinematics, robotnik-pin drive)")
    print("(closures: paper = the chassis' height, roll and pitch imposed, flat horizontal "
          "ground only; springs = from the contacts and the torsion springs, any terrain, "
          "docs/suspension.md)")
    return 0


def _run_options(p: argparse.ArgumentParser) -> None:
    from robotnik_pin.util.limits import DEFAULT_MAX_CONFIGURATIONS

    p.add_argument("--forces", action="store_true",
                   help="also the forces along the run (docs/dynamics.md): DIR/<stem>_forces.csv "
                        "(and .parquet with --parquet) and _forces.png: contact forces, driving, "
                        "spring and pivot torques, power; prints where the run is not feasible "
                        "(lift-off, beyond μλ, beyond the motors' limit)")

    p.add_argument("--max-configurations", type=_max_configurations, default=None, metavar="N",
                   help="size limit of the run, in configurations (default "
                        f"{DEFAULT_MAX_CONFIGURATIONS:.0e}; docs/scenarios.md)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robotnik-pin``."""
    parser = _Parser(
        prog=PROG,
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
    pc.add_argument("--suspension", choices=["paper", "springs"], default="paper",
                    help="the paper's closure (default: imposed height, roll and pitch) or the "
                         "springs (the equilibrium on the contacts and the torsion springs; "
                         "writes case_<X>_springs.* with the force columns)")
    pc.add_argument("--parquet", action="store_true",
                    help="also write DIR/case_<X>.parquet (needs the 'parquet' extra)")
    _run_options(pc)
    pc.set_defaults(func=_cmd_case)

    pe = sub.add_parser("equations", help="the rows a driving mode puts in the constraint set, "
                                          "and the paper formulation's breakdown, rank and "
                                          "condition number")
    pe.add_argument("--mode", default="a.1.2.2",
                    help="driving-mode code: a paper code (robotnik-pin modes) or a.w, the "
                         "wheel-driven mode (default a.1.2.2)")
    pe.add_argument("--time", type=float, default=0.5, help="sample time of the mode's motion, s")
    pe.add_argument("--suspension", choices=("paper", "springs"), default=None,
                    help="the closure: paper (imposed height, roll, pitch; surface a) or springs "
                         "(the equilibrium on the contacts and springs); default paper on "
                         "surface a, springs on b, c, d")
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
    _run_options(pu)
    pu.set_defaults(func=_cmd_run)

    pd_ = sub.add_parser("drive", help="drive from the wheels' angles or rates (CSV) and "
                                       "write CSV + PNG + the path seen from above; on an "
                                       "odometry log with ground truth also the pose errors")
    pd_.add_argument("input", type=Path,
                     help="wheel log: t with theta_6, theta_8 (rad) or omega_6, omega_8 (rad/s), "
                          "docs/wheel-driven.md; or an odometry log: t, omega_6..9 (rad/s; "
                          "7 and 9 for awd) and optionally the truth x_1, y_1, phi_1, "
                          "docs/slip.md; or a scenario (TOML): its path followed through the "
                          "parameters' slip map, the wheel commands written as <stem>_wheels.csv")
    pd_.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    pd_.add_argument("--dt", type=_positive, default=0.01, help="time step, s (default 0.01)")
    pd_.add_argument("--parameters", type=Path, default=None,
                     help="robot parameter file (TOML); default: the shipped one")
    pd_.add_argument("--reference", choices=["chassis", "ground"], default="chassis",
                     help="the angles are relative to the chassis (encoders, default) or the "
                          "paper's ground-referenced spin angles θ_w")
    pd_.add_argument("--start", type=float, nargs=3, default=None,
                     metavar=("X", "Y", "YAW"),
                     help="start pose of the ground point under the CM: m, m, rad (default "
                          "0 0 0, or the first true pose of an odometry log)")
    pd_.add_argument("--parquet", action="store_true",
                     help="also write DIR/<name>.parquet (needs the 'parquet' extra)")
    pd_.add_argument("--terrain", type=Path, default=None, metavar="TERRAIN.toml",
                     help="a file holding just a [terrain] table (docs/terrain.md): the robot "
                          "rides on its springs, the rear tyres rolling on the surface")
    pd_.add_argument("--suspension", choices=["paper", "springs"], default=None,
                     help="the closure: paper (the gain law; the default on flat ground) or "
                          "springs (the equilibrium on the contacts and springs; the default on "
                          "terrain; with a slip map on flat ground the friction law leans a skid "
                          "turn, docs/dynamics.md)")
    _run_options(pd_)
    pd_.set_defaults(func=_cmd_drive)

    pw = sub.add_parser("sweep", help="run a sweep file (TOML): many drives over parameters, "
                                       "scenario keys and terrains on Dask, one row of metrics "
                                       "per run in a Parquet dataset (docs/sweeps.md)")
    pw.add_argument("sweep", type=Path, metavar="SWEEP.toml", help="the sweep file")
    pw.add_argument("--out", type=Path, default=Path("out"),
                    help="folder of the datasets (the sweep's: DIR/<name>/); started again with "
                         "the same file and folder, a sweep runs only what is missing")
    pw.add_argument("--workers", type=_max_configurations, default=None, metavar="N",
                    help="worker processes of the embedded LocalCluster (default: the cores)")
    pw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="an existing Dask scheduler (tcp://host:port) instead of a local cluster")
    pw.add_argument("--quiet", action="store_true", help="no progress bar")
    pw.set_defaults(func=_cmd_sweep)

    pk = sub.add_parser("calibrate", help="fit a skid-steer slip model to odometry logs "
                                           "(CSV) and write a parameter file")
    pk.add_argument("logs", type=Path, nargs="+", metavar="LOG.csv",
                    help="t, omega_6, omega_8 [, omega_7, omega_9] (rad/s), x_1, y_1 (m), "
                         "phi_1 (rad); docs/slip.md")
    pk.add_argument("--model", choices=["icr", "power"], default=None,
                    help="the model to fit (default: both, chosen by held-out error)")
    pk.add_argument("--configuration", choices=["rear", "awd"], default=None,
                    help="the logs' drive configuration (default: the parameters')")
    pk.add_argument("--parameters", type=Path, default=None,
                    help="robot parameter file (TOML) to start from; default: the shipped one")
    pk.add_argument("--out", type=Path, default=None, metavar="FILE.toml",
                    help="write the fitted parameters here (a file --parameters accepts)")
    pk.set_defaults(func=_cmd_calibrate)

    pv = sub.add_parser("view", help="solve a case or a scenario and play it in a live meshcat "
                                     "viewer")
    pv.add_argument("case", type=_case_or_scenario, metavar="CASE|SCENARIO.toml",
                    help="the paper's case (A, B, C, D) or a scenario file (drawn on its "
                         "terrain)")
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
    pr.add_argument("--quiet", action="store_true", help="no progress bar")
    pr.set_defaults(func=_cmd_report)

    pg = sub.add_parser("urdf", help="generate the URDF from a parameter file")
    pg.add_argument("-p", "--parameters", type=Path, default=None,
                    help="parameter file (default: the shipped one)")
    pg.add_argument("-o", "--output", type=Path, default=None,
                    help="output URDF file (default: print the URDF to stdout)")
    pg.add_argument("--update-shipped", action="store_true",
                    help="maintainers: regenerate the URDF shipped inside the package from the "
                         "shipped parameters")
    pg.set_defaults(func=_cmd_urdf)

    pm = sub.add_parser("modes", help="list the paper's driving modes")
    pm.set_defaults(func=_cmd_modes)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robotnik-pin`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at the interpreter's exit
    except RobotnikError as exc:
        print(f"{PROG}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away (``robotnik-pin equations | head -2``): stop quietly. Python
        # flushes stdout at exit, so point it at devnull first (the recipe of the Python docs,
        # "Note on SIGPIPE").
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    return code


def _one_line(message: str) -> str:
    """The message on one line (a name with a newline or a NUL byte stays one line)."""
    return message.replace("\x00", "\\x00").replace("\r", "\\r").replace("\n", "\\n")


if __name__ == "__main__":
    sys.exit(main())
