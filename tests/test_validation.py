"""Tests of the validation rules written once (robotnik_pin.util.validation).

Expectations are written out by hand: the float each accepted value becomes, the message and the
context of each refused one, the curvature limit 2/a at a = 0.47 m with its 1e-12 slack, and the
times of small grids under both end rules. The last tests check that the callers (parameters,
scenarios, paths, cases, the time grids, the CLI) apply these same rules.
"""

from __future__ import annotations

import contextlib
from fractions import Fraction

import numpy as np
import pytest

from robotnik_pin.core.trajectory import time_grid
from robotnik_pin.exceptions import (
    InputError,
    ModeError,
    ParameterError,
    PathError,
    ScenarioError,
)
from robotnik_pin.motion.modes import PathMotion, PolynomialInputs
from robotnik_pin.motion.paths import Arc
from robotnik_pin.motion.scenario import scenario_from_dict
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.robot.parameters import Range, default_parameters
from robotnik_pin.util.validation import (
    NUMBER_TYPES,
    REAL_TYPES,
    SCALAR_TYPES,
    beyond_curvature_limit,
    check_number,
    curvature_message,
    uniform_times,
)

HALF_TRACK = 0.235  # m: a/2 of the shipped robot (a = 0.47 m), 2/a = 4.25531914893617 1/m


def _scenario_error(section=3, key="length", source="s.toml"):
    return lambda m: ScenarioError(m, section=section, key=key, source=source)


# --------------------------------------------------------------------------------------------------
# check_number
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value, expected", [(3, 3.0), (-2.5, -2.5), (0, 0.0), (1e308, 1e308),
                                             (2**53 + 1, 9007199254740992.0)])
def test_accepted_numbers_become_floats(value, expected):
    out = check_number(value, InputError)
    assert type(out) is float and out == expected


@pytest.mark.parametrize("value, message", [
    (True, "must be a number, got bool True"),
    ("1.0", "must be a number, got str '1.0'"),
    (None, "must be a number, got NoneType None"),
    ([1.0], "must be a number, got list [1.0]"),
    (float("nan"), "must be finite, got nan"),
    (float("-inf"), "must be finite, got -inf"),
    (10**400, "an integer of 401 digits is beyond any meaningful value"),
])
def test_refused_numbers(value, message):
    with pytest.raises(ScenarioError) as err:
        check_number(value, _scenario_error())
    assert err.value.detail == message
    assert (err.value.section, err.value.key, err.value.source) == (3, "length", "s.toml")
    assert str(err.value) == f"s.toml: section 3 'length': {message}"


@pytest.mark.parametrize("value, message", [
    (0, "must be a positive finite number, got 0.0"),
    (-1e-300, "must be a positive finite number, got -1e-300"),
    (float("inf"), "must be a positive finite number, got inf"),
    (float("nan"), "must be a positive finite number, got nan"),
])
def test_positive(value, message):
    assert check_number(5e-324, InputError, positive=True) == 5e-324
    with pytest.raises(InputError) as err:
        check_number(value, lambda m: InputError(m, name="dt"), positive=True)
    assert err.value.name == "dt" and str(err.value) == f"dt: {message}"


def test_nonnegative_and_nonzero():
    assert check_number(0, InputError, nonnegative=True) == 0.0
    with pytest.raises(InputError, match=r"^x: must not be negative, got -0\.5$"):
        check_number(-0.5, lambda m: InputError(m, name="x"), nonnegative=True)
    assert check_number(-0.5, InputError, nonzero=True) == -0.5
    with pytest.raises(PathError) as err:
        check_number(0.0, lambda m: PathError(m, section=1, key="k"), nonzero=True)
    assert str(err.value) == "section 1 'k': must be nonzero"


def test_within_a_range():
    radius = Range(0.02, 1.0, "m")
    assert check_number(0.02, InputError, within=radius) == 0.02  # closed bounds
    assert check_number(1, InputError, within=radius) == 1.0
    error = lambda m: ParameterError(m, key="wheel.radius", source="r.toml")  # noqa: E731
    for value, message in ((1.5, "1.5 is outside the range [0.02, 1] m"),
                           (-0.11, "-0.11 is outside the range [0.02, 1] m"),
                           (10**400, "an integer of 401 digits is outside the range [0.02, 1] m")):
        with pytest.raises(ParameterError) as err:
            check_number(value, error, within=radius)
        assert err.value.detail == message
        assert (err.value.key, err.value.source) == ("wheel.radius", "r.toml")
    angle = Range(0.0, 1.5, "rad", True, True)  # open bounds
    for value in (0.0, 1.5):
        with pytest.raises(ParameterError, match="outside the range"):
            check_number(value, error, within=angle)
    assert check_number(1e-12, error, within=angle) == 1e-12


def test_accepted_types():
    """Python int and float by default; numpy scalars for the scalar set; any Real for the last."""
    for types in (NUMBER_TYPES, SCALAR_TYPES, REAL_TYPES):
        assert check_number(np.float64(0.25), InputError, types=types) == 0.25  # a float subclass
    with pytest.raises(InputError, match="got float32"):
        check_number(np.float32(0.25), InputError)
    assert check_number(np.float32(0.25), InputError, types=SCALAR_TYPES) == 0.25
    assert check_number(np.int64(-3), InputError, types=SCALAR_TYPES) == -3.0
    with pytest.raises(InputError, match="got Fraction"):
        check_number(Fraction(1, 4), InputError, types=SCALAR_TYPES)
    assert check_number(Fraction(1, 4), InputError, types=REAL_TYPES) == 0.25
    for types in (NUMBER_TYPES, SCALAR_TYPES, REAL_TYPES):
        with pytest.raises(InputError, match="got bool"):
            check_number(np.True_ if types is not NUMBER_TYPES else True, InputError, types=types)


# --------------------------------------------------------------------------------------------------
# Curvature limit
# --------------------------------------------------------------------------------------------------


def test_curvature_limit():
    limit = 1.0 / HALF_TRACK  # 2/a
    assert beyond_curvature_limit(limit, HALF_TRACK) and beyond_curvature_limit(-limit, HALF_TRACK)
    assert beyond_curvature_limit(5.0, HALF_TRACK) and beyond_curvature_limit(-5.0, HALF_TRACK)
    assert not beyond_curvature_limit(4.25, HALF_TRACK)  # R_c = 0.2353 m > a/2
    assert not beyond_curvature_limit(0.0, HALF_TRACK)
    # the slack: |κ|·a/2 ≥ 1 − 1e-12 is refused, 1 − 1e-10 is not
    assert beyond_curvature_limit((1.0 - 1e-13) * limit, HALF_TRACK)
    assert not beyond_curvature_limit((1.0 - 1e-10) * limit, HALF_TRACK)


def test_curvature_message():
    assert curvature_message(-5.0, HALF_TRACK) == (
        "|κ| = 5 1/m is not below 2/a = 4.25532 1/m (curve radius R_c = 0.2 m ≤ a/2 = 0.235 m): "
        "the inner wheel would stop or turn backwards")


def test_callers_share_the_curvature_limit():
    """Case C's radius, a path-driven motion and a scenario are refused at the same R_c."""
    p = default_parameters()
    assert p.half_track == HALF_TRACK
    inputs = PolynomialInputs([0.0, 1.0], [0.0, 1.0])
    scenario = {"name": "tight", "start": {"curvature": 0.0}, "section": [
        {"kind": "line", "length": 1.0, "speed": 0.5},
        {"kind": "clothoid", "length": 1.0, "curvature_end": 0.0}]}
    for factor, refused in ((1.0, True), (1.0 + 1e-13, True), (1.0 + 1e-9, False)):
        rc = HALF_TRACK * factor
        expect = (pytest.raises(ModeError, match=r"a/2 = 0\.235 m") if refused
                  else contextlib.nullcontext())
        with expect:
            case_motion("C", p, radius=rc, duration=0.1)
        with expect:
            PathMotion(p, Arc(length=0.1, curvature=-1.0 / rc), inputs)
        scenario["section"][1]["curvature_end"] = 1.0 / rc
        with (pytest.raises(ScenarioError, match=r"a/2 = 0\.235 m") if refused else contextlib.nullcontext()):
            scenario_from_dict(scenario).motion(p)


# --------------------------------------------------------------------------------------------------
# Time grids
# --------------------------------------------------------------------------------------------------


def test_inclusive_grid():
    out = uniform_times(0.0, 1.0, 0.25, end="inclusive", error=InputError)
    np.testing.assert_array_equal(out, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(uniform_times(2.0, 1.0, 0.5, end="inclusive", error=InputError),
                                  [2.0, 2.5, 3.0])
    # within 1e-9·max(1, duration) of a multiple: accepted, and the grid ends on the multiple
    out = uniform_times(0.0, 1.0 + 5e-10, 0.25, end="inclusive", error=InputError)
    assert out.size == 5 and out[-1] == 1.0
    for duration, dt in ((1.0, 0.3), (0.1, 0.3), (1.0 + 5e-9, 0.25)):
        with pytest.raises(InputError) as err:
            uniform_times(0.0, duration, dt, end="inclusive",
                          error=lambda m: InputError(m, name="dt"))
        assert str(err.value) == (f"dt: duration {duration} s must be a positive multiple of "
                                  f"dt = {dt} s")


def test_floor_grid():
    out = uniform_times(0.0, 1.0, 0.3, end="floor", error=InputError)
    np.testing.assert_allclose(out, [0.0, 0.3, 0.6, 0.9], rtol=0, atol=1e-15)
    assert out[3] == 3 * 0.3  # t0 + k·dt, one rounding per time
    # 0.6 / 0.2 = 2.9999999999999996: the 1e-9 slack keeps the step that lands on the end
    np.testing.assert_allclose(uniform_times(0.0, 0.6, 0.2, end="floor", error=InputError),
                               [0.0, 0.2, 0.4, 0.6], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(uniform_times(1.0, 0.4, 0.5, end="floor", error=InputError),
                                  [1.0])


def test_grid_size_limit_and_rule():
    limit = r"5\.000e\+00 configurations exceed the limit of 4\.000e\+00"
    with pytest.raises(InputError, match=limit) as err:
        uniform_times(0.0, 1.0, 0.25, end="floor", error=InputError, max_configurations=4,
                      size_name="here: duration/dt")
    assert "here: duration/dt" in str(err.value)
    assert uniform_times(0.0, 1.0, 0.25, end="floor", error=InputError,
                         max_configurations=5).size == 5
    with pytest.raises(InputError) as err:
        uniform_times(0.0, 1.0, 0.25, end="ceil", error=InputError)  # type: ignore[arg-type]
    assert err.value.name == "end"


def test_callers_keep_their_end_rules():
    """trajectory.time_grid is inclusive, a case's grid floors; both validate dt the same way."""
    np.testing.assert_array_equal(time_grid(1.0, 0.25), [0.0, 0.25, 0.5, 0.75, 1.0])
    with pytest.raises(InputError, match="multiple of dt") as err:
        time_grid(1.0, 0.3)
    assert err.value.name == "dt"
    spec = case_motion("A", default_parameters(), duration=1.0)
    np.testing.assert_allclose(spec.times(0.3), [0.0, 0.3, 0.6, 0.9], rtol=0, atol=1e-15)
    for bad in (0.0, -0.1, float("nan"), float("inf")):
        for call in (lambda dt: time_grid(1.0, dt), spec.times):
            with pytest.raises(InputError, match="must be a positive finite number") as err:
                call(bad)
            assert err.value.name == "dt"
    with pytest.raises(InputError) as err:
        time_grid(float("nan"), 0.1)
    assert err.value.name == "duration"
