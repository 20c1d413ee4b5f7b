"""Sweeps: many independent drives over parameters and scenario keys, on Dask (docs/sweeps.md).

:func:`load_sweep` reads a sweep file into a :class:`Sweep` (the base scenario, the axes, how they
combine, the metrics), checking every key before any run; :meth:`Sweep.runs` lists the runs (an
id from the overrides' canonical JSON, the overrides); :func:`run_one` is one run on the
ordinary single-run API (``scenario_from_dict`` with the overrides, ``run_scenario``, the forces,
the metrics), a failed run a row with its typed error; :func:`run_sweep` submits the missing
runs to a ``dask.distributed`` cluster (an embedded ``LocalCluster``, or an existing scheduler)
and writes each row atomically as its own Parquet file as it completes; :func:`read_results`
reads the dataset; :func:`sweep_figure` draws a metric against one or two axes.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robotnik_pin.exceptions import RobotnikError, SweepError
from robotnik_pin.robot.parameters import parameter_choices, parameter_ranges
from robotnik_pin.util.io import (
    atomic_write_text,
    atomic_write_with,
    clean_stale,
    parse_toml,
    read_toml,
)

if TYPE_CHECKING:
    import pandas as pd

    from robotnik_pin.core.dynamics import ForceTable
    from robotnik_pin.core.trajectory import Trajectory
    from robotnik_pin.motion.scenario import Scenario
    from robotnik_pin.robot.model import RobotModel

__all__ = ["METRICS", "Run", "Sweep", "SweepResult", "load_sweep", "read_results", "run_one",
           "run_sweep", "sweep_figure"]

_TOP_KEYS = ("name", "description", "base", "parameters", "combine", "samples", "seed",
             "metrics", "axis", "metric", "tables", "dt", "suspension")
#: The keys of a drive base (a wheel or odometry log) besides the robot parameters.
_DRIVE_KEYS = ("input", "dt", "suspension")
_AXIS_KEYS = ("key", "values", "start", "stop", "num", "low", "high")
_COMBINE = ("grid", "zip", "random")
#: The sections of the robot parameter file: a key under one of them is a robot parameter.
_PARAMETER_SECTIONS = ("wheel", "chassis", "rocker", "driving", "drive", "slip", "friction",
                       "motor")
#: The largest sweep (runs) a file may ask for.
MAX_RUNS = 100_000


# -- metrics -----------------------------------------------------------------------------------
@dataclass
class Run:
    """What a metric reads of one solved run.

    Attributes:
        trajectory: The solved run; forces: its forces (docs/dynamics.md); scenario: the scenario
            with the run's overrides (None for a drive input); robot: the robot model;
            overrides: the run's axis values; truth: an odometry log's (t, true CM poses), or
            None.
    """

    trajectory: Trajectory
    forces: ForceTable
    scenario: Scenario | None
    robot: RobotModel
    overrides: dict[str, Any]
    truth: tuple[np.ndarray, np.ndarray] | None = None


def _path_error(run: Run) -> float:
    """Max horizontal distance from the path's point G(s(t)) of the chassis point the mode holds
    on it (m): the ground point P = p₁ − h·R₁e_z under the paper's closure, the CM's vertical
    projection on the springs (docs/suspension.md, "What the path holds")."""
    import pinocchio as pin

    tr, sc = run.trajectory, run.scenario
    if sc is None:
        return math.nan
    motion = sc.motion(run.robot.params)
    grid = motion.sample_grid(tr.t)
    G = np.asarray(sc.path.evaluate(np.clip(grid.s_derivs[:, 0], 0.0, sc.length)).position)
    q = tr.q[:, :run.robot.nq]
    P = q[:, :2].copy()
    if motion.suspension == "paper":
        h = run.robot.params.cm_height
        P -= h * np.array([pin.XYZQUATToSE3(x[:7]).rotation[:2, 2] for x in q])
    return float(np.max(np.hypot(*(P - G.reshape(-1, 2)).T)))


def _odometry_error(run: Run) -> float:
    """The final position error against an odometry log's truth (m), NaN without one."""
    if run.truth is None:
        return math.nan
    from robotnik_pin.views.odometry import pose_errors

    return float(pose_errors(run.trajectory, *run.truth)[0].final_position)


#: The shipped metrics, name → f(run) → float (docs/sweeps.md).
METRICS: dict[str, Callable[[Run], float]] = {
    "max_residual": lambda r: float(r.trajectory.residual.max()),
    "min_normal_force": lambda r: float(r.forces.normal.min()),
    "max_normal_force": lambda r: float(r.forces.normal.max()),
    "max_roll": lambda r: float(np.abs(r.trajectory.table[:, 0, 0, 5]).max()),
    "max_pitch": lambda r: float(np.abs(r.trajectory.table[:, 0, 0, 4]).max()),
    "max_rocker_excursion": lambda r: float(np.abs(
        r.trajectory.q[:, [c.rocker_q for c in r.robot.corners]]).max()),
    "path_error": _path_error,
    "odometry_error": lambda r: _odometry_error(r),
    "peak_wheel_torque": lambda r: float(np.abs(r.forces.torque).max()),
    "feasible": lambda r: float(r.forces.feasible.all()),
}


def _user_metric(spec: str, key: str, source: Any) -> Callable[[Run], float]:
    """Import ``module:function`` (this runs the user's code)."""
    module, _, name = spec.partition(":")
    if not module or not name:
        raise SweepError(f"must be 'module:function', got {spec!r}", key=key, source=source)
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise SweepError(f"cannot import {spec!r}: {exc}", key=key, source=source) from None
    if not callable(fn):
        raise SweepError(f"{spec!r} is not callable", key=key, source=source)
    return fn


# -- the sweep file ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """One axis: its key and its values (grid, zip; random: a choice), or a range to draw from
    (random: low, high)."""

    key: str
    values: tuple[Any, ...] | None
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class Sweep:
    """A parsed, checked sweep file (docs/sweeps.md).

    Attributes:
        name: The dataset's name; base: the scenario document (a mapping); base_source: the
            scenario file; parameters: the base robot parameters as a nested mapping (or None:
            the shipped ones); axes; combine; samples, seed (random); metrics: the shipped
            metrics' names; user_metrics: name → ``module:function``; source: the sweep file;
            kind: ``"scenario"`` or ``"drive"`` (the base is a wheel or odometry log, base_source
            its file); dt, suspension: a drive base's time step and closure; tables: each run's
            table also goes to ``<out>/<name>_tables/run-<id>.parquet``.
    """

    name: str
    base: Mapping[str, Any]
    base_source: str
    parameters: Mapping[str, Any] | None
    axes: tuple[Axis, ...]
    combine: str
    samples: int | None
    seed: int
    metrics: tuple[str, ...]
    user_metrics: Mapping[str, str] = field(default_factory=dict)
    source: str | None = None
    kind: str = "scenario"
    dt: float = 0.01
    suspension: str | None = None
    tables: bool = False

    @property
    def metric_names(self) -> tuple[str, ...]:
        """Every metric column, the shipped ones first."""
        return (*self.metrics, *self.user_metrics)

    def runs(self) -> list[tuple[str, dict[str, Any]]]:
        """``(run id, overrides)`` of every run, in the combination's order."""
        keys = [a.key for a in self.axes]
        if self.combine == "grid":
            points = list(itertools.product(*(a.values or () for a in self.axes)))
        elif self.combine == "zip":
            points = list(zip(*(a.values or () for a in self.axes), strict=True))
        else:
            rng = np.random.default_rng(self.seed)
            cols = []
            assert self.samples is not None
            for a in self.axes:
                if a.values is not None:
                    idx = rng.integers(0, len(a.values), self.samples)
                    cols.append([a.values[i] for i in idx.tolist()])
                else:
                    assert a.low is not None and a.high is not None
                    cols.append(rng.uniform(a.low, a.high, self.samples).tolist())
            points = list(zip(*cols, strict=True))
        return [(run_id(dict(zip(keys, p, strict=True))), dict(zip(keys, p, strict=True)))
                for p in points]


def run_id(overrides: Mapping[str, Any]) -> str:
    """The first 16 hex digits of the SHA-256 of the overrides' canonical JSON (sorted keys,
    floats as their shortest exact repr)."""
    text = json.dumps(dict(overrides), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(value: Any, key: str, source: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SweepError(f"must be a finite number, got {value!r}", key=key, source=source)
    return float(value)


def _axis(table: Any, i: int, combine: str, source: Any) -> Axis:
    where = f"axis.{i}"
    if not isinstance(table, Mapping):
        raise SweepError("must be a table [[axis]]", key=where, source=source)
    unknown = [k for k in table if k not in _AXIS_KEYS]
    if unknown:
        raise SweepError(f"unknown key (known: {', '.join(_AXIS_KEYS)})",
                         key=f"{where}.{unknown[0]}", source=source)
    key = table.get("key")
    if not isinstance(key, str) or not key:
        raise SweepError("every axis needs a key, e.g. 'rocker.spring_stiffness'",
                         key=f"{where}.key", source=source)
    has_values = "values" in table
    has_range = any(k in table for k in ("start", "stop", "num"))
    has_draw = any(k in table for k in ("low", "high"))
    if sum((has_values, has_range, has_draw)) != 1:
        raise SweepError("give exactly one of values, start/stop/num (a linspace) or low/high "
                         "(random)", key=f"{where} ({key})", source=source)
    if has_draw:
        if combine != "random":
            raise SweepError("low/high draw values: for combine = 'random' only",
                             key=f"{where}.low", source=source)
        low = _number(table.get("low"), f"{where}.low", source)
        high = _number(table.get("high"), f"{where}.high", source)
        if not low < high:
            raise SweepError(f"low must be below high, got {low:g} ≥ {high:g}",
                             key=f"{where}.low", source=source)
        return Axis(key, None, low, high)
    if has_range:
        start = _number(table.get("start"), f"{where}.start", source)
        stop = _number(table.get("stop"), f"{where}.stop", source)
        num = table.get("num")
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise SweepError(f"must be a positive whole number, got {num!r}", key=f"{where}.num",
                             source=source)
        values: tuple[Any, ...] = tuple(np.linspace(start, stop, num).tolist())
    else:
        raw = table["values"]
        if not isinstance(raw, list):
            raise SweepError("must be a list", key=f"{where}.values", source=source)
        values = tuple(raw)
    if not values:
        raise SweepError(f"the axis of {key!r} is empty", key=f"{where}.values", source=source)
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise SweepError(f"values must be finite, got {v!r}", key=f"{where}.values",
                             source=source)
    return Axis(key, values)


def _check_key(key: str, base: Mapping[str, Any], where: str, source: Any) -> None:
    """A parameter key must be one of the parameter file's; a scenario key must lead into the
    scenario document (its last part may be a key the scenario leaves at its default)."""
    parts = key.split(".")
    if parts[0] in _PARAMETER_SECTIONS:
        if key not in parameter_ranges() and key not in parameter_choices():
            raise SweepError(f"unknown robot parameter {key!r}", key=where, source=source)
        return
    node: Any = base
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise SweepError(f"the scenario has no {'.'.join(parts[:i + 1])!r} (its sections "
                                 f"are 0..{len(node) - 1})", key=where, source=source)
            node = node[int(part)]
        elif isinstance(node, Mapping) and part in node:
            node = node[part]
        else:
            raise SweepError(f"the scenario has no table {'.'.join(parts[:i + 1])!r}", key=where,
                             source=source)
    if not isinstance(node, Mapping):
        raise SweepError(f"the scenario's {'.'.join(parts[:-1]) or 'document'} is not a table",
                         key=where, source=source)


def load_sweep(path: str | Path, text: str | None = None) -> Sweep:
    """Read and check a sweep file (docs/sweeps.md).

    Raises:
        SweepError: an unknown or missing key, an empty axis, a key that names nothing, a zip of
            unequal axes, a random sweep without samples, more than MAX_RUNS runs.
    """
    from robotnik_pin.motion.scenario import example_scenarios

    path = Path(path)
    source = str(path)
    data = (parse_toml(text, lambda m: SweepError(m, source=source)) if text is not None
            else read_toml(path, lambda m: SweepError(m, source=source)))
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        raise SweepError(f"unknown key (known: {', '.join(_TOP_KEYS)})", key=unknown[0],
                         source=source)
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\") or name[0] == ".":
        raise SweepError(f"must be a plain file-name stem, got {name!r}", key="name",
                         source=source)
    base = data.get("base")
    if not isinstance(base, str) or not base:
        raise SweepError("needs a base: a shipped scenario's name or a scenario file",
                         key="base", source=source)
    shipped = {p.stem: p for p in example_scenarios().values()}
    kind = "drive" if base.lower().endswith(".csv") else "scenario"
    base_path = shipped.get(base) if kind == "scenario" else None
    base_path = (base_path or (path.parent / base)).resolve()
    if not base_path.is_file():
        what = "drive input (a wheel or odometry log)" if kind == "drive" else "scenario"
        raise SweepError(f"no {what} {base!r} (shipped scenarios: {', '.join(sorted(shipped))}, "
                         "or a file relative to the sweep file)", key="base", source=source)
    base_doc: Mapping[str, Any] = ({} if kind == "drive" else
                                   read_toml(base_path, lambda m: SweepError(m, key="base",
                                                                            source=source)))
    for key in ("dt", "suspension"):
        if key in data and kind != "drive":
            raise SweepError(f"{key} is a drive base's (a scenario names its own: an axis key "
                             f"{key!r})", key=key, source=source)
    dt = _number(data.get("dt", 0.01), "dt", source)
    if not dt > 0:
        raise SweepError(f"must be positive, got {dt:g}", key="dt", source=source)
    suspension = data.get("suspension")
    if suspension not in (None, "paper", "springs"):
        raise SweepError(f"must be paper or springs, got {suspension!r}", key="suspension",
                         source=source)
    tables = data.get("tables", False)
    if not isinstance(tables, bool):
        raise SweepError(f"must be true or false, got {tables!r}", key="tables", source=source)
    params = None
    if "parameters" in data:
        from robotnik_pin.robot.parameters import load_parameters

        p_path = path.parent / str(data["parameters"])
        try:
            params = load_parameters(p_path).to_dict()
        except RobotnikError as exc:
            raise SweepError(str(exc), key="parameters", source=source) from None
    combine = data.get("combine", "grid")
    if combine not in _COMBINE:
        raise SweepError(f"must be one of {', '.join(_COMBINE)}, got {combine!r}", key="combine",
                         source=source)
    samples = data.get("samples")
    if combine == "random":
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise SweepError(f"a random sweep needs samples, a positive whole number, got "
                             f"{samples!r}", key="samples", source=source)
    elif samples is not None:
        raise SweepError("samples is for combine = 'random'", key="samples", source=source)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"must be a whole number ≥ 0, got {seed!r}", key="seed", source=source)
    raw_axes = data.get("axis", [])
    if not isinstance(raw_axes, list) or not raw_axes:
        raise SweepError("a sweep needs at least one [[axis]]", key="axis", source=source)
    axes = tuple(_axis(t, i, combine, source) for i, t in enumerate(raw_axes))
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise SweepError(f"the key {dup!r} has two axes", key="axis", source=source)
    for i, a in enumerate(axes):
        if kind == "drive":
            _check_drive_key(a, path.parent, f"axis.{i}", source)
        else:
            _check_key(a.key, base_doc, f"axis.{i}.key", source)
    if combine == "zip" and len({len(a.values or ()) for a in axes}) != 1:
        raise SweepError("zip needs axes of one length, got "
                         + ", ".join(f"{a.key}: {len(a.values or ())}" for a in axes),
                         key="axis", source=source)
    count = (math.prod(len(a.values or ()) for a in axes) if combine == "grid"
             else len(axes[0].values or ()) if combine == "zip" else int(samples or 0))
    if count > MAX_RUNS:
        raise SweepError(f"{count} runs exceed the limit of {MAX_RUNS}", key="axis",
                         source=source)
    metrics = data.get("metrics", list(METRICS))
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise SweepError("must be a list of metric names", key="metrics", source=source)
    for m in metrics:
        if m not in METRICS:
            raise SweepError(f"unknown metric {m!r} (shipped: {', '.join(METRICS)}; a user's "
                             "metric goes in a [[metric]] table)", key="metrics", source=source)
    user: dict[str, str] = {}
    raw_user = data.get("metric", [])
    if not isinstance(raw_user, list):
        raise SweepError("must be [[metric]] tables", key="metric", source=source)
    for i, t in enumerate(raw_user):
        if (not isinstance(t, Mapping) or set(t) != {"name", "callable"}
                or not all(isinstance(v, str) for v in t.values())):
            raise SweepError("a [[metric]] has a name and a callable ('module:function')",
                             key=f"metric.{i}", source=source)
        if t["name"] in METRICS or t["name"] in user or t["name"] in keys:
            raise SweepError(f"the name {t['name']!r} is taken", key=f"metric.{i}.name",
                             source=source)
        _user_metric(t["callable"], f"metric.{i}.callable", source)  # importable here too
        user[t["name"]] = t["callable"]
    return Sweep(name=name, base=base_doc, base_source=str(base_path), parameters=params,
                 axes=axes, combine=combine, samples=samples if combine == "random" else None,
                 seed=seed, metrics=tuple(metrics), user_metrics=user, source=source, kind=kind,
                 dt=dt, suspension=suspension, tables=tables)


def _check_drive_key(a: Axis, folder: Path, where: str, source: Any) -> None:
    """A drive base's axes: robot parameters, ``input`` (log files relative to the sweep file,
    which must exist), ``dt``, ``suspension``."""
    if a.key.split(".")[0] in _PARAMETER_SECTIONS:
        _check_key(a.key, {}, f"{where}.key", source)
        return
    if a.key not in _DRIVE_KEYS:
        raise SweepError(f"a drive base sweeps robot parameters and {', '.join(_DRIVE_KEYS)}, "
                         f"got {a.key!r}", key=f"{where}.key", source=source)
    if a.key == "input":
        for v in a.values or ():
            if not isinstance(v, str) or not (folder / v).is_file():
                raise SweepError(f"no drive input {v!r} (a file relative to the sweep file)",
                                 key=f"{where}.values", source=source)


# -- one run -----------------------------------------------------------------------------------
def scenario_document(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario document with a run's overrides: parameter keys into its ``[robot]`` table,
    the others at their path (``section.<i>`` by index)."""
    doc = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        parts = key.split(".")
        if parts[0] in _PARAMETER_SECTIONS:
            robot = doc.setdefault("robot", {})
            robot.setdefault(parts[0], {})[parts[1]] = value
            continue
        node: Any = doc
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node[part]
        node[parts[-1]] = value
    return doc


def prepare(payload: Mapping[str, Any], overrides: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """A run's motion input and parameters through the single-run API's own checks (raises their
    typed errors): ``(scenario, parameters, None)``, or for a drive base ``(motion, parameters,
    the odometry log or None)``."""
    from robotnik_pin.motion.scenario import scenario_from_dict
    from robotnik_pin.robot.parameters import default_parameters

    base = default_parameters()
    if payload["parameters"] is not None:
        base = base.with_overrides(payload["parameters"])
    if payload["kind"] == "drive":
        from robotnik_pin.motion.wheel_driven import log_motion

        tables: dict[str, dict[str, Any]] = {}
        for key, value in overrides.items():
            sec, _, name = key.partition(".")
            if sec in _PARAMETER_SECTIONS:
                tables.setdefault(sec, {})[name] = value
        p = base.with_overrides(tables) if tables else base
        src = Path(payload["base_dir"]) / overrides["input"] if "input" in overrides else Path(
            payload["base_source"])
        motion, log = log_motion(p, src, suspension=overrides.get("suspension",
                                                                   payload["suspension"]))
        return motion, p, log
    sc = scenario_from_dict(scenario_document(payload["base"], overrides),
                            source=payload["base_source"])
    p = sc.parameters(base)
    sc.motion(p)  # the scenario's checks for these parameters
    return sc, p, None


def _solve(payload: Mapping[str, Any], overrides: Mapping[str, Any]) -> Run:
    """The run solved on the single-run API."""
    from robotnik_pin.core.dynamics import forces
    from robotnik_pin.core.trajectory import run_scenario, simulate
    from robotnik_pin.robot.model import load_robot, robot_from_parameters
    from robotnik_pin.robot.parameters import default_parameters
    from robotnik_pin.util.validation import uniform_times

    what, p, log = prepare(payload, overrides)
    robot = load_robot() if p == default_parameters() else robot_from_parameters(p)
    if payload["kind"] == "drive":
        inputs = what.inputs
        dt = float(overrides.get("dt", payload["dt"]))
        duration = inputs.t_end - inputs.t_start
        times = uniform_times(inputs.t_start, duration, dt, end="floor",
                              error=lambda m: SweepError(m, key="dt"))
        traj = simulate(robot, what, times, name=f"run_{run_id(overrides)}")
        truth = (log.t, log.truth) if log is not None and log.truth is not None else None
        return Run(traj, forces(traj, robot, what.terrain), None, robot, dict(overrides), truth)
    sc, traj = run_scenario(what, robot=robot)
    return Run(traj, forces(traj, robot, sc.terrain), sc, robot, dict(overrides))


def run_one(payload: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """One run of a sweep (the task a worker executes): the scenario (or the drive input) with
    the overrides, solved on the single-run API, its forces and its metrics; a typed error as a
    row. With ``tables``, the run's table goes to ``<out>/<name>_tables/run-<id>.parquet``
    (atomically; the worker must see the folder).

    Args:
        payload: ``kind``, ``base``, ``base_source``, ``base_dir``, ``parameters``, ``dt``,
            ``suspension``, ``metrics``, ``user_metrics``, ``tables`` (plain data: it travels to
            the workers).
        overrides: The run's axis values.
    """
    row: dict[str, Any] = {"run_id": run_id(overrides), **overrides}
    names = (*payload["metrics"], *payload["user_metrics"])
    t0 = time.perf_counter()
    try:
        run = _solve(payload, overrides)
        fns = {m: METRICS[m] for m in payload["metrics"]}
        fns |= {n: _user_metric(s, f"metric {n}", None) for n, s in payload["user_metrics"].items()}
        for name, fn in fns.items():
            row[name] = float(fn(run))
        row |= {"status": "ok", "error_type": "", "error": ""}
        if payload.get("tables"):
            _write_table(Path(payload["tables"]), row["run_id"], run.trajectory)
    except RobotnikError as exc:
        row |= {name: math.nan for name in names}
        row |= {"status": "error", "error_type": type(exc).__name__, "error": str(exc)}
    except Exception as exc:  # a failed run is a row, not a crashed sweep
        row |= {name: math.nan for name in names}
        row |= {"status": "error", "error_type": f"internal {type(exc).__name__}",
                "error": str(exc)}
    row["seconds"] = time.perf_counter() - t0
    return row


def _write_table(folder: Path, rid: str, traj: Trajectory) -> None:
    """The run's table (the CSV's columns) as ``folder/run-<id>.parquet``, atomically (the
    folder cleaned once by :func:`run_sweep`, not on every write)."""
    frame = traj.to_csv_frame()
    atomic_write_with(folder / f"run-{rid}.parquet",
                      lambda tmp: frame.to_parquet(tmp, index=False, engine="pyarrow"),
                      clean=False)


def payload_of(sweep: Sweep, folder: Path | None = None) -> dict[str, Any]:
    """The plain data every run needs (:func:`run_one`); ``folder``: the dataset's (for the
    tables)."""
    return {"kind": sweep.kind, "base": dict(sweep.base), "base_source": sweep.base_source,
            "base_dir": str(Path(sweep.source).resolve().parent) if sweep.source else ".",
            "parameters": None if sweep.parameters is None else dict(sweep.parameters),
            "dt": sweep.dt, "suspension": sweep.suspension,
            "metrics": list(sweep.metrics), "user_metrics": dict(sweep.user_metrics),
            "tables": (str(folder.parent / f"{folder.name}_tables")
                       if sweep.tables and folder is not None else None)}


def _invalid_row(sweep: Sweep, overrides: Mapping[str, Any], exc: RobotnikError) -> dict:
    row: dict[str, Any] = {"run_id": run_id(overrides), **overrides}
    row |= {name: math.nan for name in sweep.metric_names}
    row |= {"status": "error", "error_type": type(exc).__name__, "error": str(exc),
            "seconds": 0.0}
    return row


# -- the dataset -------------------------------------------------------------------------------
def _write_row(folder: Path, row: Mapping[str, Any], columns: Sequence[str]) -> Path:
    """``run-<id>.parquet``, atomically (:func:`~robotnik_pin.util.io.atomic_write_with`; the
    folder cleaned once by :func:`run_sweep`, not on every write)."""
    import pandas as pd

    frame = pd.DataFrame([{c: row.get(c) for c in columns}], columns=list(columns))
    return atomic_write_with(folder / f"run-{row['run_id']}.parquet",
                             lambda tmp: frame.to_parquet(tmp, index=False, engine="pyarrow"),
                             clean=False)


def finished_runs(folder: Path) -> set[str]:
    """The ids of the runs whose files are in the dataset folder."""
    return {p.stem.removeprefix("run-") for p in folder.glob("run-*.parquet")}


def read_results(folder: str | Path) -> pd.DataFrame:
    """The dataset as one table (one row per run), in the order of the sweep's runs where its
    description is present."""
    import pandas as pd

    folder = Path(folder)
    files = sorted(folder.glob("run-*.parquet"))
    if not files:
        raise SweepError("no results yet", source=str(folder))
    table = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    desc = folder / "_sweep.json"
    if desc.is_file():
        order = {rid: i for i, rid in enumerate(json.loads(desc.read_text())["run_ids"])}
        table = table.sort_values("run_id", key=lambda s: s.map(order)).reset_index(drop=True)
    return table


@dataclass
class SweepResult:
    """What :func:`run_sweep` did: the dataset folder, the runs in the sweep, those run now,
    those found finished, the failed ones, the dashboard's address (if any), the wall time."""

    folder: Path
    total: int
    ran: int
    resumed: int
    failed: int
    dashboard: str | None
    seconds: float


def _client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    """A dask.distributed client: on the scheduler at ``scheduler``, or on an embedded
    LocalCluster of ``workers`` processes (one thread each)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # the 'sweep' extra
        raise RobotnikError("sweeps need dask.distributed: pip install 'robotnik_pin[sweep]'") \
            from exc
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="20s"), None
        except OSError as exc:
            raise SweepError(f"cannot reach the scheduler {scheduler}: {exc}",
                             key="--scheduler") from None
    import importlib.util

    n = workers if workers is not None else (os.cpu_count() or 1)
    dashboard = ":0" if importlib.util.find_spec("bokeh") is not None else None
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=dashboard, silence_logs=40)
    return Client(cluster), cluster


def run_sweep(sweep: Sweep, out: str | Path, *, workers: int | None = None,
              scheduler: str | None = None,
              progress: Callable[[int, int], None] | None = None,
              on_start: Callable[[str | None, int, int], None] | None = None) -> SweepResult:
    """Run the sweep's missing runs and write each row as it completes (docs/sweeps.md).

    Args:
        sweep: The sweep; out: the folder of datasets (the sweep's is ``out/<name>``).
        workers: Worker processes of the embedded LocalCluster (default: the cores).
        scheduler: The address of an existing Dask scheduler (``tcp://…``): no local cluster.
        progress: ``progress(done, total)`` after each run (resumed runs counted from the start).
        on_start: ``on_start(dashboard address or None, total, already done)`` once the cluster
            is up.

    Raises:
        SweepError: an axis that makes every run invalid, or no valid run at all.
    """
    t_start = time.perf_counter()
    folder = Path(out) / sweep.name
    folder.mkdir(parents=True, exist_ok=True)
    clean_stale(folder)  # what a killed sweep left (only dead processes' temporary files)
    if sweep.tables:
        clean_stale(folder.parent / f"{folder.name}_tables")
    runs = sweep.runs()
    columns = ["run_id", *(a.key for a in sweep.axes), *sweep.metric_names, "status",
               "error_type", "error", "seconds"]
    desc = {"name": sweep.name, "source": sweep.source, "base": sweep.base_source,
            "combine": sweep.combine, "axes": [a.key for a in sweep.axes],
            "metrics": list(sweep.metric_names), "run_ids": [r for r, _ in runs],
            "overrides": [o for _, o in runs]}
    text = json.dumps(desc, indent=1, sort_keys=True, default=str) + "\n"
    desc_path = folder / "_sweep.json"
    if desc_path.is_file() and json.loads(desc_path.read_text())["run_ids"] != desc["run_ids"]:
        raise SweepError(f"{folder} holds another sweep's results (its runs differ): use another "
                         "--out or name", key="name", source=sweep.source)
    atomic_write_text(desc_path, text, clean=False)
    done = finished_runs(folder)
    todo = [(rid, o) for rid, o in runs if rid not in done]
    payload = payload_of(sweep, folder)
    # validation before launch: invalid runs are rows now; an axis of only invalid values stops
    valid: list[tuple[str, dict[str, Any]]] = []
    invalid: dict[str, RobotnikError] = {}
    for rid, o in todo:
        try:
            prepare(payload, o)
            valid.append((rid, o))
        except RobotnikError as exc:
            invalid[rid] = exc
    if todo and not valid:
        culprit = _culprit(sweep, payload)
        first = next(iter(invalid.values()))
        raise SweepError(f"every run is invalid{culprit}: {first}", key="axis",
                         source=sweep.source)
    for rid, o in todo:
        if rid in invalid:
            _write_row(folder, _invalid_row(sweep, o, invalid[rid]), columns)
    total, count = len(runs), len(runs) - len(valid)
    if progress is not None:
        progress(count, total)
    dashboard = None
    failed = len(invalid)
    if valid:
        client, cluster = _client(workers, scheduler)
        try:
            dashboard = getattr(client, "dashboard_link", None) if (
                cluster is None or cluster.scheduler_info.get("services", {}).get("dashboard")
            ) else None
            if on_start is not None:
                on_start(dashboard, total, count)
            from distributed import as_completed

            shared = client.scatter(payload, broadcast=True)
            futures = [client.submit(run_one, shared, o, key=f"robotnik-run-{rid}", pure=False)
                       for rid, o in valid]
            for fut in as_completed(futures):
                row = fut.result()
                failed += row["status"] != "ok"
                _write_row(folder, row, columns)
                count += 1
                if progress is not None:
                    progress(count, total)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    elif on_start is not None:
        on_start(None, total, count)
    return SweepResult(folder, total, len(todo), len(runs) - len(todo), failed, dashboard,
                       time.perf_counter() - t_start)


def _culprit(sweep: Sweep, payload: Mapping[str, Any]) -> str:
    """', made so by the axis <key>' for the first axis none of whose values gives a valid run
    with the other axes at their first values."""
    for a in sweep.axes:
        values = a.values if a.values is not None else (a.low, a.high)
        others = {b.key: (b.values[0] if b.values else b.low) for b in sweep.axes if b is not a}
        for v in values:
            try:
                prepare(payload, {**others, a.key: v})
                break
            except RobotnikError:
                continue
        else:
            return f", made so by the axis {a.key!r}"
    return ""


# -- views -------------------------------------------------------------------------------------
def _tick(value: Any) -> str:
    """An axis value as a label: a number in ``%g``, an input file by its name, a word as is."""
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return f"{value:g}"
    return Path(str(value)).name if os.sep in str(value) else str(value)


def _error_type(run: pd.Series) -> str:
    """A failed run's error type (``"failed"`` where the row has none)."""
    kind = run.get("error_type")
    return kind if isinstance(kind, str) and kind else "failed"


def sweep_figure(table: pd.DataFrame, metric: str, axes: Sequence[str], title: str = "",
                 kind: str = "auto"):
    """A metric of a sweep's results (:func:`read_results`) against its axes.

    ``kind``: ``"lines"`` (the metric against ``axes[0]``, one line per value of ``axes[1]`` if
    given), ``"heatmap"`` (two axes: ``axes[0]`` across, ``axes[1]`` up) or ``"auto"`` (lines for
    one axis, a heat map for two). Failed runs have no metric; they are drawn as what they are: a
    grey cell labelled with the run's error type in a heat map, a cross on the axis' floor in a
    line plot, so a blank never hides a failure. Each point must be one run: a table with more
    runs per point (a third axis, repeated samples) is refused; select from it first.

    Raises:
        SweepError: ``metric`` or an axis is not a column, ``kind`` is unknown, or a point of the
            figure holds more than one run.
    """
    import matplotlib.pyplot as plt

    import robotnik_pin.views.plots  # noqa: F401  (the Agg backend)

    axes = list(axes)
    for name in [metric, *axes, "status"]:
        if name not in table.columns:
            raise SweepError(f"the results have no column {name!r} (they have "
                             f"{', '.join(map(str, table.columns))})", key=name)
    if not 1 <= len(axes) <= 2:
        raise SweepError(f"a figure is drawn against one or two axes, not {len(axes)}")
    if kind == "auto":
        kind = "lines" if len(axes) == 1 else "heatmap"
    if kind not in ("lines", "heatmap") or (kind == "heatmap" and len(axes) != 2):
        raise SweepError(f"kind {kind!r} with {len(axes)} axes: use 'lines' (one or two axes) or "
                         "'heatmap' (two)", key="kind")
    repeated = table.duplicated(subset=axes, keep=False)
    if repeated.any():
        first = table.loc[repeated, axes].iloc[0].to_dict()
        raise SweepError(f"{int(repeated.sum())} runs share their point on the axes "
                         f"{', '.join(axes)} (e.g. {first}): select one run per point first")
    failed = table[table["status"] != "ok"]
    ok = table[table["status"] == "ok"]
    if kind == "lines":
        fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
        x = axes[0]
        groups = ok.groupby(axes[1], sort=True) if len(axes) == 2 else [(None, ok)]
        for value, d in groups:
            d = d.sort_values(x)
            label = None if value is None else f"{axes[1]} = {_tick(value)}"
            ax.plot(d[x], d[metric], "o-", label=label)
        if len(failed):
            types = ", ".join(sorted({_error_type(r) for _, r in failed.iterrows()}))
            ax.plot(failed[x], np.zeros(len(failed)), "x", color="0.35", ms=8, clip_on=False,
                    transform=ax.get_xaxis_transform(), label=f"failed ({types})")
        if len(axes) == 2 or len(failed):
            ax.legend(fontsize=8)
        ax.set_xlabel(x)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
    else:
        x, y = axes[0], axes[1]
        xs = np.sort(table[x].unique())
        ys = np.sort(table[y].unique())
        grid = ok.pivot_table(index=y, columns=x, values=metric).reindex(index=ys, columns=xs)
        fig, ax = plt.subplots(figsize=(7.5, 5), constrained_layout=True)
        values = grid.to_numpy(dtype=float)
        im = ax.imshow(values, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [_tick(v) for v in xs])
        ax.set_yticks(range(len(ys)), [_tick(v) for v in ys])
        for (i, j), v in np.ndenumerate(values):
            if np.isfinite(v):
                r, g, b, _ = im.cmap(im.norm(v))  # dark text on a light cell, light on a dark
                ink = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"
                ax.text(j, i, f"{v:.3g}", ha="center", va="center", color=ink, fontsize=8)
        col = {v: j for j, v in enumerate(xs)}
        row = {v: i for i, v in enumerate(ys)}
        for _, run in failed.iterrows():
            i, j = row[run[y]], col[run[x]]
            ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="0.82",
                                       edgecolor="0.55", hatch="//", lw=0.5))
            ax.text(j, i, _error_type(run).removesuffix("Error") or "failed",
                    ha="center", va="center", color="0.15", fontsize=7)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        fig.colorbar(im, ax=ax, label=metric)
    ax.set_title(title or metric)
    return fig
