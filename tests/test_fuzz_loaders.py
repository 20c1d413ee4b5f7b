"""Property tests of the two loaders of user files: robot parameters and scenarios.

Generated TOML files — mostly the shipped ones with a few values replaced by hostile ones (NaN, ±inf,
huge, tiny, negative, zero, integers beyond the float range, strings, booleans, arrays, tables),
unknown and missing keys, odd names, a byte-order mark, broken syntax — must either load or raise a
:class:`~robotnik_pin.exceptions.RobotnikError`; nothing else may escape. Every scenario that loads
must also solve its first 0.5 s to the Newton tolerance, or fail with a typed
:class:`~robotnik_pin.exceptions.RobotnikError` (never NaN, never another exception).

The runs are derandomized (the same examples on every machine, no example database), a few hundred
examples within about 30 s.
"""

from __future__ import annotations

import copy
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robotnik_pin.core.trajectory import simulate
from robotnik_pin.exceptions import RobotnikError
from robotnik_pin.motion.scenario import example_scenarios, load_scenario
from robotnik_pin.robot.model import robot_from_parameters
from robotnik_pin.robot.parameters import default_parameters, load_parameters, parameter_ranges

SETTINGS = settings(derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
#: The residual every accepted configuration is solved to (the solver's tolerance, 1e-13, with
#: room for the relative tolerances of long drives).
RESIDUAL = 1e-10

_FOLDER = [Path(tempfile.gettempdir())]  # replaced by the test's own folder (fixture below)


@pytest.fixture(autouse=True, scope="module")
def _folder(tmp_path_factory):
    _FOLDER[0] = tmp_path_factory.mktemp("fuzz")

# Hostile values: each is a plausible typo or attack on one number of a file.
FLOATS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300,
                     5e-324, 1.7976931348623157e308, 1e-110, 3.8e299, 1e12]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-10.0, max_value=10.0),
)
VALUES = st.one_of(
    FLOATS, FLOATS, FLOATS,
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, 1, -1, 2**63 - 1, -(2**63)]),
    st.booleans(),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=False), max_size=2),
    st.dictionaries(st.sampled_from(["radius", "x", "k"]), st.floats(allow_nan=False),
                    max_size=1),
)
ODD_STRINGS = st.one_of(
    st.sampled_from(["", "a\x00b", "n" * 300, "../escaped", "sub/dir/name", ".hidden", "-x",
                     "con", "ok-name", "ünïcode", "a b", "\n", "x" * 100]),
    st.text(max_size=20),
)


def _write(name: str, text: str | bytes) -> Path:
    path = _FOLDER[0] / name
    path.write_bytes(text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text)
    return path


def _dump(data: dict[str, Any]) -> str:
    """TOML text of ``data``; a mapping tomli-w cannot write becomes a broken file."""
    try:
        return tomli_w.dumps(data)
    except (TypeError, ValueError):
        return "= broken ="


@st.composite
def _text_edits(draw, text: str) -> str:
    """A BOM in front, garbage after, or nothing."""
    edit = draw(st.sampled_from(["none"] * 5 + ["bom", "bom", "garbage", "truncate"]))
    if edit == "bom":
        return "\ufeff" + text
    if edit == "garbage":
        return text + draw(st.text(max_size=30))
    if edit == "truncate":
        return text[: draw(st.integers(min_value=0, max_value=len(text)))]
    return text


@st.composite
def parameter_files(draw) -> str:
    data: dict[str, Any] = copy.deepcopy(default_parameters().to_dict())
    keys = sorted(parameter_ranges())
    for key in draw(st.lists(st.sampled_from(keys), max_size=4, unique=True)):
        sec, name = key.split(".")
        action = draw(st.sampled_from(["hostile", "hostile", "in range", "delete"]))
        if action == "delete":
            del data[sec][name]
        elif action == "in range":
            rng = parameter_ranges()[key]
            data[sec][name] = draw(st.floats(min_value=rng.low, max_value=rng.high))
        else:
            data[sec][name] = draw(VALUES)
    if draw(st.booleans()) and draw(st.booleans()):
        where = draw(st.sampled_from(["wheel", "chassis", "engine"]))
        data.setdefault(where, {})[draw(st.text(min_size=1, max_size=6))] = draw(VALUES)
    return draw(_text_edits(_dump(data)))


@settings(SETTINGS, max_examples=300)
@given(parameter_files())
def test_parameter_loader_raises_only_robotnik_errors(text):
    path = _write("robot.toml", text)
    try:
        p = load_parameters(path)
    except RobotnikError:
        return
    # Accepted: every value is a finite float inside its documented range, and the robot builds
    # (URDF text, Pinocchio model: no overflow in the inertias, no error of another type).
    for key, rng in parameter_ranges().items():
        sec, name = key.split(".")
        value = p.to_dict()[sec][name]
        assert isinstance(value, float) and math.isfinite(value) and value in rng, key
    robot_from_parameters(p)


@settings(SETTINGS, max_examples=100)
@given(st.binary(max_size=200))
def test_parameter_loader_on_arbitrary_bytes(data):
    try:
        load_parameters(_write("bytes.toml", data))
    except RobotnikError:
        pass


_BASE = {name: __import__("tomllib").loads(path.read_text())
         for name, path in example_scenarios().items()}
_SECTION_KEYS = ["kind", "length", "speed", "motion", "acceleration", "curvature",
                 "curvature_end", "curvature_start"]
#: Plausible values of the section keys (hostile ones come from VALUES).
_PLAUSIBLE = {"length": (0.01, 5.0), "speed": (0.0, 3.0), "acceleration": (0.01, 2.0),
              "curvature": (-2.0, 2.0), "curvature_end": (-2.0, 2.0),
              "curvature_start": (-2.0, 2.0), "dt": (0.001, 0.5)}


def _value(draw, key: str) -> Any:
    """A hostile value, or a plausible one for ``key`` (to reach the solver often)."""
    if key in _PLAUSIBLE and draw(st.booleans()):
        lo, hi = _PLAUSIBLE[key]
        return draw(st.floats(min_value=lo, max_value=hi))
    if key in parameter_ranges() and draw(st.booleans()):
        rng = parameter_ranges()[key]
        return draw(st.floats(min_value=rng.low, max_value=rng.high))
    return draw(VALUES)


@st.composite
def scenario_files(draw) -> str:
    data: dict[str, Any] = copy.deepcopy(_BASE[draw(st.sampled_from(sorted(_BASE)))])
    sections = data["section"]
    # Keep the runs short: the first sections are enough to reach every loader path.
    del sections[draw(st.integers(min_value=1, max_value=3)):]
    for _ in range(draw(st.integers(min_value=0, max_value=3))):
        target = draw(st.sampled_from(["section", "section", "top", "start", "robot", "robot"]))
        if target == "section":
            sec = sections[draw(st.integers(min_value=0, max_value=len(sections) - 1))]
            key = draw(st.sampled_from([*_SECTION_KEYS, "colour"]))
            if draw(st.integers(min_value=0, max_value=4)) == 0:
                sec.pop(key, None)
            elif key in ("kind", "motion"):
                sec[key] = draw(st.one_of(st.sampled_from(["line", "arc", "clothoid",
                                                           "constant", "traction", "braking"]),
                                          VALUES))
            else:
                sec[key] = _value(draw, key)
        elif target == "top":
            key = draw(st.sampled_from(["name", "name", "dt", "dt", "description", "speed"]))
            data[key] = draw(ODD_STRINGS) if key in ("name", "description") else _value(draw, key)
        elif target == "start":
            data.setdefault("start", {})[draw(st.sampled_from(
                ["x", "y", "heading", "curvature", "z"]))] = draw(VALUES)
        else:
            key = draw(st.sampled_from(sorted(parameter_ranges())))
            sec_name, name = key.split(".")
            data.setdefault("robot", {}).setdefault(sec_name, {})[name] = _value(draw, key)
    return draw(_text_edits(_dump(data)))


def _solve_start(sc) -> None:
    """Solve the first 0.5 s (11 configurations) of an accepted scenario."""
    params = sc.parameters()
    motion = sc.motion(params)
    robot = sc.robot()
    t0 = sc.profile.t0
    times = t0 + np.linspace(0.0, min(0.5, sc.duration), 11)
    traj = simulate(robot, motion, times)
    assert np.all(np.isfinite(traj.table)) and np.all(np.isfinite(traj.q))
    assert float(np.max(traj.residual)) <= RESIDUAL


@settings(SETTINGS, max_examples=400)
@given(scenario_files())
def _fuzz_scenarios(solved: list[str], text: str) -> None:
    path = _write("scenario.toml", text)
    try:
        sc = load_scenario(path)
        sc.times()  # the run size limit
    except RobotnikError:
        return
    try:
        _solve_start(sc)
    except RobotnikError:
        return
    solved.append(sc.name)


def test_scenario_loader_raises_only_robotnik_errors_and_accepted_ones_solve():
    solved: list[str] = []
    _fuzz_scenarios(solved)
    # The generated files are not all refused: many reach the solver and are solved.
    assert len(solved) >= 50
