"""Scenario files: a path of lines, arcs and clothoids driven with a speed profile (docs/scenarios.md).

A scenario is a TOML file::

    name = "s-curve"
    dt = 0.01                     # s, sampling step (optional, default 0.01)
    [start]                       # optional: x, y (m), heading (rad), curvature (1/m)
    x = 0.0
    [[section]]
    kind = "line"                 # line | arc | clothoid
    length = 2.0                  # m, along the path of G
    speed = 0.5                   # m/s; required on the first section, carried over afterwards
    motion = "constant"           # constant | traction | braking (default constant)
    [[section]]
    kind = "clothoid"
    length = 1.0
    curvature_end = 0.5           # 1/m, from the running curvature
    motion = "traction"
    acceleration = 0.1            # m/s², positive; braking decelerates by this amount
    [robot]                       # optional overrides of robotnik.toml, same layout
    driving = { roll_gain = 0.05 }

:func:`load_scenario` parses and checks it completely (unknown, missing and mistyped keys,
discontinuous sections, a speed that reaches zero under braking, |κ| ≥ 2/a), raising
:class:`~robotnik_pin.exceptions.ScenarioError` that names the section (0-based, in file order) and
the key. :meth:`Scenario.run` then solves the kinematics; :func:`plan_view` gives the path seen from
above, section by section, for plots.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robotnik_pin.exceptions import InputError, ParameterError, PathError, ScenarioError
from robotnik_pin.motion.modes import SUSPENSIONS, PathMotion, mode_code
from robotnik_pin.motion.paths import CompositePath
from robotnik_pin.motion.profiles import MOTIONS, PathInputs, SpeedProfile, SpeedSegment, drive
from robotnik_pin.robot.parameters import RobotParameters, default_parameters
from robotnik_pin.terrain.contact import as_terrain
from robotnik_pin.terrain.loading import terrain_from_table
from robotnik_pin.terrain.planes import FlatTerrain, Terrain
from robotnik_pin.util.io import read_toml
from robotnik_pin.util.validation import (
    beyond_curvature_limit,
    check_number,
    curvature_message,
    uniform_times,
)

if TYPE_CHECKING:
    from robotnik_pin.robot.model import RobotModel

__all__ = [
    "DEFAULT_DT",
    "PlanPiece",
    "PlanView",
    "Scenario",
    "ScenarioSection",
    "check_name",
    "example_scenario",
    "example_scenarios",
    "load_scenario",
    "plan_view",
    "scenario_from_dict",
]

#: Default sampling step (s).
DEFAULT_DT = 0.01
#: A ``speed`` given on a later section must equal the running speed within this (m/s).
SPEED_TOL = 1e-6

#: A scenario name is a file stem: ASCII letters, digits, ``_``, ``-`` and ``.`` (not leading).
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
#: Longest scenario name (characters); the output files add at most ``_path.parquet``.
MAX_NAME_LENGTH = 100
#: Physically meaningful ranges of the scenario's numbers (a wheeled ground robot): speeds from
#: 1 mm/s (or 0, to start from rest) up to 30 m/s (108 km/h), accelerations up to 50 m/s² (about
#: 5 g), sections up to 1000 km, a start position within 10 000 km of the origin and a start
#: heading within ±1000 rad.
MAX_SPEED = 30.0
#: Smallest non-zero speed (m/s); 0 is allowed only to start from rest under traction.
MIN_SPEED = 1.0e-3
MAX_ACCELERATION = 50.0
MAX_SECTION_LENGTH = 1.0e6
MAX_START_POSITION = 1.0e7
MAX_START_HEADING = 1.0e3
#: Most points of one piece of the plan view (the path seen from above, for figures).
MAX_PLAN_POINTS = 20_001

_TOP_KEYS = ("name", "description", "dt", "start", "section", "robot", "terrain", "suspension")
_START_KEYS = ("x", "y", "heading", "curvature")
_COMMON_KEYS = ("kind", "length", "speed", "motion", "acceleration")
_KIND_KEYS = {"line": (), "arc": ("curvature",), "clothoid": ("curvature_end", "curvature_start")}
_SCENARIO_DIR = ("data", "scenarios")


# --------------------------------------------------------------------------------------------------
# Parsed scenario
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScenarioSection:
    """One ``[[section]]``, resolved: its place along the path and in time, its speeds.

    Attributes:
        index: 0-based position in the file.
        kind: ``"line"``, ``"arc"`` or ``"clothoid"``.
        motion: ``"constant"``, ``"traction"`` or ``"braking"``.
        length: Arc length of G along the section (m).
        acceleration: Signed s̈ (m/s²): + traction, − braking, 0 constant.
        s_start, s_end: Arc length of G at the section's ends (m).
        t_start, t_end: Times at which G reaches them (s).
        speed_start, speed_end: Speed ṡ there (m/s).
        curvature_start, curvature_end: Path curvature there (1/m).
        heading_start: Path heading at the start (rad, continuous).
        mode: The paper's driving-mode code, e.g. ``a.2.1``.
    """

    index: int
    kind: str
    motion: str
    length: float
    acceleration: float
    s_start: float
    s_end: float
    t_start: float
    t_end: float
    speed_start: float
    speed_end: float
    curvature_start: float
    curvature_end: float
    heading_start: float
    mode: str

    @property
    def duration(self) -> float:
        """Time spent in the section (s)."""
        return self.t_end - self.t_start


@dataclass(frozen=True)
class Scenario:
    """A parsed, checked scenario.

    Attributes:
        name: Scenario name (file's ``name``, else the file stem).
        dt: Sampling step (s).
        path: The path of G (ground point under the chassis CM).
        profile: The speed profile along it; starts at t = 0.
        sections: The resolved sections.
        robot_overrides: The ``[robot]`` table (nested like robotnik.toml), possibly empty.
        description: Free text (optional ``description`` key).
        source: File the scenario came from, if any.
        terrain: The ``[terrain]`` table's ground (docs/terrain.md), or None (flat horizontal
            ground at z = 0).
        suspension: ``"paper"``, ``"springs"`` or None (the paper's closure on flat ground, the
            springs on any other terrain; docs/suspension.md).
    """

    name: str
    dt: float
    path: CompositePath
    profile: SpeedProfile
    sections: tuple[ScenarioSection, ...]
    robot_overrides: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    description: str = ""
    source: str | None = None
    terrain: Terrain | None = None
    suspension: str | None = None

    @property
    def duration(self) -> float:
        """Time to drive the whole path (s)."""
        return self.profile.duration

    @property
    def length(self) -> float:
        """Path length (m)."""
        return self.path.length

    @property
    def modes(self) -> tuple[str, ...]:
        """Driving-mode code of each section."""
        return tuple(sec.mode for sec in self.sections)

    def parameters(self, base: RobotParameters | None = None) -> RobotParameters:
        """The robot parameters of the run: ``base`` (default: the shipped ones) + ``[robot]``.

        Raises:
            ScenarioError: an override is invalid for this base (key ``robot.<section>.<key>``).
        """
        base = base if base is not None else default_parameters()
        if not self.robot_overrides:
            return base
        return _apply_overrides(base, self.robot_overrides, self.source)

    def motion(self, params: RobotParameters | None = None) -> PathMotion:
        """The driving-mode closure of the scenario.

        Args:
            params: Base parameters (default: the shipped ones); the ``[robot]`` overrides are
                applied on top.

        Raises:
            ScenarioError: |κ| ≥ 2/a on some section for these parameters (section and key named).
        """
        p = self.parameters(params)
        _check_curvature(self.path, p, self.source)
        return drive(p, self.path, self.profile, terrain=self.terrain, suspension=self.suspension)

    def times(self, *, max_configurations: int | None = None) -> np.ndarray:
        """Sampling times 0, dt, 2·dt, … up to the last multiple of dt not after the end (s).

        Args:
            max_configurations: Size limit of the run (default
                :data:`~robotnik_pin.util.limits.DEFAULT_MAX_CONFIGURATIONS`).

        Raises:
            InputError: more configurations than the limit (named ``duration/dt``, with the
                scenario's file), checked before anything is allocated.
        """
        return _times(self.profile.t0, self.profile.end_time, self.dt,
                      max_configurations=max_configurations, source=self.source)

    def robot(self, base: RobotParameters | None = None) -> RobotModel:
        """The robot model for :meth:`parameters` (the shipped URDF when nothing is overridden)."""
        from robotnik_pin.robot.model import load_robot, robot_from_parameters

        p = self.parameters(base)
        if p == default_parameters():
            return load_robot()
        return robot_from_parameters(p)

    def plan_view(self, spacing: float = 0.01) -> PlanView:
        """The path seen from above, one piece per section (see :func:`plan_view`)."""
        return _plan_from_profile(self.path, self.profile, spacing)


def _times(t0: float, t1: float, dt: float, *, max_configurations: int | None = None,
           source: str | None = None) -> np.ndarray:
    where = f"{source}: duration/dt" if source else "duration/dt"
    return uniform_times(t0, t1 - t0, dt, end="floor",
                         error=lambda m: ScenarioError(m, key="dt", source=source),
                         max_configurations=max_configurations,
                         size_name=f"{where} ({t1 - t0:.6g} s / {dt:.6g} s)")


def check_name(name: Any, source: str | None = None) -> str:
    """Check a scenario name: a file stem, nothing more (outputs are ``<name>.csv`` …).

    Allowed: 1 to :data:`MAX_NAME_LENGTH` ASCII letters, digits, ``_``, ``-`` and ``.``, not
    starting with ``.`` or ``-`` — so no path separator, no ``..``, no control character, no
    hidden file and nothing an option parser could take for an option.

    Raises:
        ScenarioError: the name is not such a stem (key ``name``).
    """
    if not isinstance(name, str):
        raise ScenarioError(f"must be a string, got {type(name).__name__} {name!r}", key="name",
                            source=source)
    if not name:
        raise ScenarioError("must not be empty", key="name", source=source)
    if len(name) > MAX_NAME_LENGTH:
        raise ScenarioError(f"is {len(name)} characters long; at most {MAX_NAME_LENGTH} (it is "
                            "the stem of the output files)", key="name", source=source)
    if NAME_PATTERN.fullmatch(name) is None:
        bad = next((c for c in name if not re.fullmatch(r"[A-Za-z0-9_.-]", c)), name[0])
        raise ScenarioError(
            f"{name!r} is not a plain file stem (character {bad!r}): use ASCII letters, digits, "
            "'_', '-' and '.', not starting with '.' or '-'", key="name", source=source)
    return name


def _apply_overrides(base: RobotParameters, overrides: Mapping[str, Any],
                     source: str | None) -> RobotParameters:
    try:
        return base.with_overrides(overrides, source=source)
    except ParameterError as exc:
        key = f"robot.{exc.key}" if exc.key else "robot"
        raise ScenarioError(exc.detail, key=key, source=source) from None


def _check_curvature(path: CompositePath, params: RobotParameters, source: str | None) -> None:
    """Refuse |κ| ≥ 2/a (R_c ≤ a/2, :func:`~robotnik_pin.util.validation.beyond_curvature_limit`): the
    inner wheel would stop or turn backwards. The error names the section and key that set κ."""
    for i, sec in enumerate(path.sections):
        k = max(abs(sec.curvature_start), abs(sec.curvature_end))
        if not beyond_curvature_limit(k, params.half_track):
            continue
        section: int | None = i
        if sec.kind == "arc":
            key = "curvature"
        elif abs(sec.curvature_end) >= abs(sec.curvature_start):
            key = "curvature_end"
        elif i == 0:  # the start curvature is too large
            section, key = None, "start.curvature"
        else:  # unreachable: the previous section ends with this curvature and was checked
            section, key = i - 1, "curvature_end"
        raise ScenarioError(curvature_message(k, params.half_track), section=section, key=key,
                            source=source)


# --------------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------------


def _number(value: Any, key: str, section: int | None, source: str | None, *,
            positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a finite float (:func:`~robotnik_pin.util.validation.check_number`), or a
    ScenarioError naming the section, key and file."""
    return check_number(value, lambda m: ScenarioError(m, section=section, key=key, source=source),
                        positive=positive, nonnegative=nonnegative)


def _bounded(value: float, limit: float, unit: str, key: str, section: int | None,
             source: str | None) -> float:
    """``value`` if ``|value| ≤ limit``, else a ScenarioError naming the key, value and limit."""
    if abs(value) > limit:
        raise ScenarioError(f"|{key.split('.')[-1]}| = {abs(value):.6g} {unit} exceeds "
                            f"{limit:g} {unit}, the largest this package accepts "
                            "(docs/scenarios.md)", section=section, key=key, source=source)
    return value


def _string(value: Any, key: str, section: int | None, source: str | None,
            choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"must be a string, got {type(value).__name__} {value!r}",
                            section=section, key=key, source=source)
    if choices is not None and value not in choices:
        raise ScenarioError(f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}",
                            section=section, key=key, source=source)
    return value


def _unknown(table: Mapping[str, Any], allowed: tuple[str, ...], section: int | None,
             source: str | None, prefix: str = "", what: str = "") -> None:
    for key in table:
        if key not in allowed:
            raise ScenarioError(f"unknown key{what} (allowed: {', '.join(allowed)})",
                                section=section, key=f"{prefix}{key}", source=source)


def scenario_from_dict(data: Mapping[str, Any], *, name: str | None = None,
                       source: str | Path | None = None) -> Scenario:
    """Build and check a scenario from the parsed TOML (a nested mapping).

    Args:
        data: The mapping, as :func:`tomllib.load` returns it.
        name: Name used when ``data`` has none (default ``"scenario"``).
        source: Where the data came from, for error messages.

    Raises:
        ScenarioError: any invalid, unknown or missing key, with the section index and the key.
    """
    src = str(source) if source is not None else None
    if not isinstance(data, Mapping):
        raise ScenarioError("a scenario must be a table of keys", source=src)
    _unknown(data, _TOP_KEYS, None, src)
    title = check_name(data["name"] if "name" in data else (name or "scenario"), src)
    description = (_string(data["description"], "description", None, src)
                   if "description" in data else "")
    dt = _number(data.get("dt", DEFAULT_DT), "dt", None, src, positive=True)
    start = data.get("start", {})
    if not isinstance(start, Mapping):
        raise ScenarioError(f"must be a table [start], got {type(start).__name__}", key="start",
                            source=src)
    _unknown(start, _START_KEYS, None, src, prefix="start.")
    x0, y0, h0, k0 = (_number(start.get(k, 0.0), f"start.{k}", None, src) for k in _START_KEYS)
    for key, value, limit, unit in (("start.x", x0, MAX_START_POSITION, "m"),
                                    ("start.y", y0, MAX_START_POSITION, "m"),
                                    ("start.heading", h0, MAX_START_HEADING, "rad")):
        _bounded(value, limit, unit, key, None, src)
    raw_robot = data.get("robot", {})
    if not isinstance(raw_robot, Mapping):
        raise ScenarioError(f"must be a table [robot], got {type(raw_robot).__name__}",
                            key="robot", source=src)
    overrides = {k: dict(v) if isinstance(v, Mapping) else v for k, v in raw_robot.items()}
    params = _apply_overrides(default_parameters(), overrides, src)
    terrain = None
    if "terrain" in data:
        base = Path(src).parent if src is not None else None
        terrain = as_terrain(terrain_from_table(data["terrain"], base, src))
    suspension = (_string(data["suspension"], "suspension", None, src, SUSPENSIONS)
                  if "suspension" in data else None)
    if suspension == "paper" and terrain is not None and not isinstance(terrain, FlatTerrain):
        raise ScenarioError("the paper's closure (imposed height, roll and pitch) is for flat "
                            "horizontal ground; use 'springs' on this terrain", key="suspension",
                            source=src)
    surface = terrain.paper_surface if terrain is not None else "a"
    if "section" not in data:
        raise ScenarioError("missing: a scenario needs at least one [[section]]", key="section",
                            source=src)
    raw = data["section"]
    if not isinstance(raw, list) or not raw:
        raise ScenarioError("must be a non-empty array of tables, written [[section]]",
                            key="section", source=src)

    # 1. Each section's own keys: types, unknown and missing keys, motion and acceleration.
    specs: list[dict[str, Any]] = []
    segments: list[SpeedSegment] = []
    given_speeds: list[float | None] = []
    motions: list[str] = []
    for i, sec in enumerate(raw):
        if not isinstance(sec, Mapping):
            raise ScenarioError(f"must be a table, got {type(sec).__name__}", section=i,
                                key="section", source=src)
        if "kind" not in sec:
            raise ScenarioError("missing (line, arc or clothoid)", section=i, key="kind",
                                source=src)
        kind = _string(sec["kind"], "kind", i, src, tuple(_KIND_KEYS))
        _unknown(sec, _COMMON_KEYS + _KIND_KEYS[kind], i, src, what=f" for a {kind}")
        if "length" not in sec:
            raise ScenarioError("missing (m)", section=i, key="length", source=src)
        length = _bounded(_number(sec["length"], "length", i, src, positive=True),
                          MAX_SECTION_LENGTH, "m", "length", i, src)
        for key in _KIND_KEYS[kind]:
            if key in sec:
                _number(sec[key], key, i, src)
        if kind == "arc" and "curvature" not in sec:
            raise ScenarioError("missing (1/m, equal to the running curvature)", section=i,
                                key="curvature", source=src)
        if kind == "clothoid" and "curvature_end" not in sec:
            raise ScenarioError("missing (1/m, the curvature at the end)", section=i,
                                key="curvature_end", source=src)
        if "speed" in sec:
            speed = _bounded(_number(sec["speed"], "speed", i, src, nonnegative=True),
                             MAX_SPEED, "m/s", "speed", i, src)
            if 0.0 < speed < MIN_SPEED:
                raise ScenarioError(f"{speed:.6g} m/s is below {MIN_SPEED:g} m/s, the slowest "
                                    "drive this package accepts (0 starts from rest under "
                                    "traction)", section=i, key="speed", source=src)
            given_speeds.append(speed)
        elif i == 0:
            raise ScenarioError("missing: the first section needs the start speed (m/s)",
                                section=0, key="speed", source=src)
        else:
            given_speeds.append(None)
        motion = _string(sec.get("motion", "constant"), "motion", i, src, tuple(MOTIONS))
        if motion == "constant":
            if "acceleration" in sec:
                raise ScenarioError("not allowed with motion = 'constant' (use traction or "
                                    "braking)", section=i, key="acceleration", source=src)
            acc = 0.0
        else:
            if "acceleration" not in sec:
                raise ScenarioError(f"missing: motion = {motion!r} needs a positive acceleration "
                                    "(m/s²)", section=i, key="acceleration", source=src)
            acc = MOTIONS[motion] * _bounded(
                _number(sec["acceleration"], "acceleration", i, src, positive=True),
                MAX_ACCELERATION, "m/s²", "acceleration", i, src)
        specs.append({k: sec[k] for k in ("kind", "length", *_KIND_KEYS[kind]) if k in sec})
        segments.append(SpeedSegment(length, acc))
        motions.append(motion)

    # 2. Continuity of the path, the speed profile, the curvature limit: the first offending
    #    section is reported.
    errors: list[tuple[int, int, ScenarioError]] = []
    path = None
    try:
        path = CompositePath.chain(specs, (x0, y0), h0, curvature=k0)
    except PathError as exc:
        sec_i = exc.section if exc.section is not None else 0
        path_key = exc.key
        message = str(exc).split(": ", 1)[-1] if exc.section is not None else str(exc)
        if sec_i == 0 and path_key == "curvature":
            message += "; the curvature at the start is start.curvature (default 0)"
        errors.append((sec_i, 0, ScenarioError(message, section=sec_i, key=path_key, source=src)))
    v0 = given_speeds[0] if given_speeds[0] is not None else 0.0
    profile = None
    try:
        profile = SpeedProfile(segments, v0)
    except ScenarioError as exc:
        errors.append((exc.section or 0, 1, ScenarioError(exc.detail, section=exc.section,
                                                          key=exc.key, source=src)))
    speeds = _running_speeds(segments, v0)
    for i, given in enumerate(given_speeds):
        if i > 0 and given is not None and i < len(speeds) and (
                abs(given - speeds[i]) > SPEED_TOL * max(1.0, speeds[i])):
            errors.append((i, 1, ScenarioError(
                f"{given:.9g} m/s differs from the running speed {speeds[i]:.9g} m/s (the end "
                f"speed of section {i - 1}); omit 'speed' to carry it over", section=i,
                key="speed", source=src)))
    if path is not None:
        try:
            _check_curvature(path, params, src)
        except ScenarioError as exc:
            errors.append((exc.section if exc.section is not None else -1, 2, exc))
    if not errors and profile is not None:
        for i, v in enumerate(profile.speeds[1:]):
            if v > MAX_SPEED * (1.0 + 1e-12):
                errors.append((i, 1, ScenarioError(
                    f"traction reaches {v:.6g} m/s at the end of the section, above the "
                    f"{MAX_SPEED:g} m/s a robot of this kind can drive", section=i,
                    key="acceleration", source=src)))
                break
        if not errors and profile.duration < dt:
            errors.append((-1, 0, ScenarioError(
                f"{dt:.6g} s must not exceed the duration of the scenario, "
                f"{profile.duration:.6g} s", key="dt", source=src)))
    if errors or path is None or profile is None:
        raise min(errors, key=lambda e: (e[0], e[1]))[2]

    heads = np.asarray(path.evaluate(path.boundaries[:-1]).heading, dtype=float)
    sections = tuple(
        ScenarioSection(
            index=i, kind=sec.kind, motion=motions[i], length=sec.length,
            acceleration=segments[i].acceleration,
            s_start=float(path.boundaries[i]), s_end=float(path.boundaries[i + 1]),
            t_start=float(profile.times[i]), t_end=float(profile.times[i + 1]),
            speed_start=float(profile.speeds[i]), speed_end=float(profile.speeds[i + 1]),
            curvature_start=sec.curvature_start, curvature_end=sec.curvature_end,
            heading_start=float(heads[i]),
            mode=mode_code(sec.kind == "line", float(heads[i]), segments[i].acceleration,
                           surface),
        )
        for i, sec in enumerate(path.sections))
    return Scenario(name=title, dt=dt, path=path, profile=profile, sections=sections,
                    robot_overrides=overrides, description=description, source=src,
                    terrain=terrain, suspension=suspension)


def _running_speeds(segments: list[SpeedSegment], v0: float) -> list[float]:
    """Start speeds of the segments, up to the first one that cannot be completed."""
    out = [v0]
    v = v0
    for seg in segments[:-1]:
        square = v * v + 2.0 * seg.acceleration * seg.length
        if square <= 0.0:
            break
        v = math.sqrt(square)
        out.append(v)
    return out


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file (TOML, docs/scenarios.md).

    Args:
        path: The file.

    Returns:
        The scenario; its name defaults to the file stem.

    Raises:
        ScenarioError: unreadable file, malformed TOML, or any invalid, unknown or missing key
            (the message names the file, the section index and the key).
    """
    p = Path(path)
    data = read_toml(p, lambda msg: ScenarioError(msg, source=p))
    return scenario_from_dict(data, name=p.stem, source=p)


def example_scenarios() -> dict[str, Path]:
    """The example scenarios shipped with the package: name (file stem) → file."""
    folder = resources.files("robotnik_pin").joinpath(*_SCENARIO_DIR)
    return {Path(str(f)).stem: Path(str(f)) for f in sorted(folder.iterdir(), key=str)
            if str(f).endswith(".toml")}


def example_scenario(name: str) -> Scenario:
    """Load a shipped example scenario by name (e.g. ``"s-curve"``).

    Raises:
        ScenarioError: no example of that name.
    """
    files = example_scenarios()
    if name not in files:
        raise ScenarioError(f"unknown example scenario {name!r}; known: {', '.join(files)}",
                            key="name")
    return load_scenario(files[name])


# --------------------------------------------------------------------------------------------------
# The path seen from above
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanPiece:
    """A stretch of the path with one section and one motion, sampled for a plot from above.

    Attributes:
        index: Piece number (0-based); for scenarios it equals the section index.
        section: Index of the path section.
        kind: ``"line"``, ``"arc"`` or ``"clothoid"``.
        motion: ``"constant"``, ``"traction"``, ``"braking"``, or ``None`` if unknown.
        mode: Driving-mode code (e.g. ``a.2.3``), or ``None`` if unknown.
        s_start, s_end: Arc length of G at the ends (m).
        t_start, t_end: Times there (s), or ``None`` if unknown.
        speed_start, speed_end: Speeds there (m/s), or ``None`` if unknown.
        xy: (n, 2) positions of G along the piece, ends included (m, world x–y).
    """

    index: int
    section: int
    kind: str
    motion: str | None
    mode: str | None
    s_start: float
    s_end: float
    t_start: float | None
    t_end: float | None
    speed_start: float | None
    speed_end: float | None
    xy: np.ndarray

    @property
    def label(self) -> str:
        """Legend text, e.g. ``"2 clothoid, traction (a.2.1)"``."""
        extra = f", {self.motion}" if self.motion else ""
        code = f" ({self.mode})" if self.mode else ""
        return f"{self.index} {self.kind}{extra}{code}"


@dataclass(frozen=True)
class PlanView:
    """The requested path of G seen from above, split into pieces of one section and one motion.

    Attributes:
        pieces: The pieces, in driving order.
    """

    pieces: tuple[PlanPiece, ...]

    @property
    def joints(self) -> np.ndarray:
        """(n + 1, 2) positions of the pieces' ends: start, joints, end (m)."""
        return np.array([self.pieces[0].xy[0]] + [p.xy[-1] for p in self.pieces])

    @property
    def xy(self) -> np.ndarray:
        """(N, 2) the whole path, pieces concatenated (m)."""
        return np.concatenate([p.xy for p in self.pieces])

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the path, widened by ``margin`` (m)."""
        xy = self.xy
        return (float(xy[:, 0].min() - margin), float(xy[:, 0].max() + margin),
                float(xy[:, 1].min() - margin), float(xy[:, 1].max() + margin))


def _sample_piece(path: CompositePath, s0: float, s1: float, spacing: float) -> np.ndarray:
    n = int(min(MAX_PLAN_POINTS, max(2, math.ceil((s1 - s0) / spacing) + 1)))
    return np.asarray(path.evaluate(np.linspace(s0, s1, n)).position, dtype=float)


def _check_spacing(spacing: float) -> None:
    """Refuse a plan-view spacing (m) that is no positive finite number (InputError ``spacing``)."""
    check_number(spacing, lambda m: InputError(m, name="spacing"), positive=True)


def _plan_from_profile(path: CompositePath, profile: SpeedProfile, spacing: float) -> PlanView:
    _check_spacing(spacing)
    cuts = np.unique(np.concatenate([path.boundaries[path.boundaries < profile.length],
                                     profile.boundaries]))
    pieces: list[PlanPiece] = []
    for j in range(cuts.size - 1):
        s0, s1 = float(cuts[j]), float(cuts[j + 1])
        if s1 - s0 <= 1e-12:
            continue
        mid = 0.5 * (s0 + s1)
        sec = int(np.clip(np.searchsorted(path.boundaries, mid, side="right") - 1, 0,
                          len(path) - 1))
        seg = int(np.clip(np.searchsorted(profile.boundaries, mid, side="right") - 1, 0,
                          len(profile.segments) - 1))
        acc = float(profile.accelerations[seg])
        t0, t1 = (float(t) for t in profile.time_at([s0, s1]))
        _, v0, _ = profile.evaluate(t0)
        _, v1, _ = profile.evaluate(t1)
        kind = path.sections[sec].kind
        heading = float(path.evaluate(s0).heading)
        pieces.append(PlanPiece(
            index=len(pieces), section=sec, kind=kind, motion=profile.segments[seg].motion,
            mode=mode_code(kind == "line", heading, acc), s_start=s0, s_end=s1,
            t_start=t0, t_end=t1, speed_start=float(v0), speed_end=float(v1),
            xy=_sample_piece(path, s0, s1, spacing)))
    return PlanView(tuple(pieces))


def plan_view(motion: PathMotion | Scenario, spacing: float = 0.01) -> PlanView:
    """The path of G seen from above, one piece per section and motion, for a plot.

    Args:
        motion: A scenario, or a motion (e.g. ``case_motion("D", params).motion``). For a motion
            driven by :class:`~robotnik_pin.motion.profiles.PathInputs` the pieces cover the driven part
            and carry times, speeds and mode codes; for other inputs (the polynomial inputs of
            cases A–C) they are the path's sections, with ``None`` for what only the inputs know.
        spacing: Largest distance between samples along the path (m).

    Returns:
        The plan view; plot ``piece.xy`` per piece, coloured by piece, labelled ``piece.label``.
    """
    if isinstance(motion, Scenario):
        return motion.plan_view(spacing)
    if isinstance(motion.inputs, PathInputs):
        return _plan_from_profile(motion.path, motion.inputs.profile, spacing)
    _check_spacing(spacing)
    path = motion.path
    pieces = tuple(
        PlanPiece(index=i, section=i, kind=sec.kind, motion=None, mode=None,
                  s_start=float(path.boundaries[i]), s_end=float(path.boundaries[i + 1]),
                  t_start=None, t_end=None, speed_start=None, speed_end=None,
                  xy=_sample_piece(path, float(path.boundaries[i]),
                                   float(path.boundaries[i + 1]), spacing))
        for i, sec in enumerate(path.sections))
    return PlanView(pieces)
