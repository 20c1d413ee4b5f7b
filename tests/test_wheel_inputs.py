"""Wheel inputs of the wheel-driven mode: functions, splines of samples, CSV wheel logs.

Truth used here, written in the tests: closed forms (sin, cubics, quartics and their derivatives
and integrals), the O(h⁴)/O(h³)/O(h²) convergence of a cubic spline (ratio test on two spacings),
polynomial pieces evaluated with numpy's own polynomial routines for the knot limits, and the
numbers written into each CSV file by hand (line numbers counted in the text).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.interpolate import PPoly

import robotnik_pin as rp
from robotnik_pin.exceptions import InputError, OutputError, RobotnikError, WheelInputError
from robotnik_pin.motion.modes import WheelInputs
from robotnik_pin.motion.wheel_inputs import (
    MAX_WHEEL_RATE,
    FunctionInputs,
    SplineInputs,
    load_wheel_log,
    write_wheel_log,
)

SETTINGS = settings(derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# ----------------------------------------------------------------------------- closed forms

def _smooth(t: np.ndarray) -> np.ndarray:
    """(n, 3, 2): θ6 = sin(1.3 t), θ8 = 0.05 t⁴ − 0.3 t³ + t, and their first two derivatives."""
    w = 1.3
    return np.stack([
        np.stack([np.sin(w * t), 0.05 * t**4 - 0.3 * t**3 + t], axis=-1),
        np.stack([w * np.cos(w * t), 0.2 * t**3 - 0.9 * t**2 + 1.0], axis=-1),
        np.stack([-w * w * np.sin(w * t), 0.6 * t**2 - 1.8 * t], axis=-1),
    ], axis=1)


def _spline_errors(n: int) -> np.ndarray:
    """Max errors of value, rate and acceleration of the spline of n samples on [0, 4]."""
    t = np.linspace(0.0, 4.0, n)
    spline = SplineInputs.from_angles(t, _smooth(t)[:, 0])
    fine = np.linspace(0.0, 4.0, 4001)
    got = spline.derivatives_at(fine)[:, :3]
    return np.max(np.abs(got - _smooth(fine)), axis=(0, 2))


def test_spline_of_smooth_samples_converges_at_fourth_third_second_order():
    coarse = _spline_errors(41)   # h = 0.1 s
    fine = _spline_errors(81)     # h = 0.05 s
    ratio = coarse / fine
    # O(h⁴) value, O(h³) rate, O(h²) acceleration: halving h divides the errors by 16, 8, 4.
    assert 13.0 < ratio[0] < 19.0, ratio
    assert 6.5 < ratio[1] < 9.5, ratio
    assert 3.4 < ratio[2] < 4.6, ratio
    # And the errors themselves are small at h = 0.05 s.
    assert fine[0] < 1e-6 and fine[1] < 1e-4 and fine[2] < 1e-2, fine


def test_spline_reproduces_a_cubic_exactly_on_uneven_knots():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.4, 12))
    c6 = np.array([0.3, -1.2, 0.7, 0.25])     # ascending powers
    c8 = np.array([-2.0, 0.5, -0.1, -0.04])

    def exact(tt: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.stack([
            c[0] + c[1] * tt + c[2] * tt**2 + c[3] * tt**3,
            c[1] + 2 * c[2] * tt + 3 * c[3] * tt**2,
            2 * c[2] + 6 * c[3] * tt,
            6 * c[3] + 0 * tt,
            0 * tt,
        ], axis=1)

    spline = SplineInputs.from_angles(t, np.stack([exact(t, c6)[:, 0], exact(t, c8)[:, 0]], -1))
    x = np.linspace(t[0], t[-1], 997)
    got = spline.derivatives_at(x)
    want = np.stack([exact(x, c6), exact(x, c8)], axis=-1)
    assert np.max(np.abs(got - want)) < 1e-12 * np.max(np.abs(want))
    # The scalar call agrees with the vectorised one.
    assert np.array_equal(spline.derivatives(float(x[500])), got[500])


def test_from_rates_of_a_constant_rate_is_the_exact_linear_angle():
    t = np.linspace(2.0, 12.0, 11)
    omega = np.tile([1.7, -0.4], (t.size, 1))
    spline = SplineInputs.from_rates(t, omega, theta0=(0.5, -3.0))
    x = np.linspace(2.0, 12.0, 501)
    d = spline.derivatives_at(x)
    want = np.stack([0.5 + 1.7 * (x - 2.0), -3.0 - 0.4 * (x - 2.0)], axis=-1)
    assert np.max(np.abs(d[:, 0] - want)) < 1e-12 * 20.0
    assert np.max(np.abs(d[:, 1] - [1.7, -0.4])) < 1e-12
    assert np.max(np.abs(d[:, 2:])) < 1e-12


def test_from_rates_of_a_cubic_rate_is_its_exact_integral():
    t = np.array([0.0, 0.3, 0.5, 1.2, 1.6, 2.5, 3.0])
    a, b, c, e = 2.0, -1.5, 0.8, -0.2            # ω8 = a + b t + c t² + e t³
    omega = np.stack([1.0 + 0.5 * t, a + b * t + c * t**2 + e * t**3], axis=-1)
    spline = SplineInputs.from_rates(t, omega, theta0=(0.25, 1.0))
    x = np.linspace(0.0, 3.0, 301)
    d = spline.derivatives_at(x)
    theta8 = 1.0 + a * x + b * x**2 / 2 + c * x**3 / 3 + e * x**4 / 4
    theta6 = 0.25 + x + 0.25 * x**2
    assert np.max(np.abs(d[:, 0, 0] - theta6)) < 1e-12 * 5
    assert np.max(np.abs(d[:, 0, 1] - theta8)) < 1e-12 * 5
    assert np.max(np.abs(d[:, 1, 1] - (a + b * x + c * x**2 + e * x**3))) < 1e-12 * 5
    assert np.max(np.abs(d[:, 2, 1] - (b + 2 * c * x + 3 * e * x**2))) < 1e-12 * 5
    assert np.max(np.abs(d[:, 3, 1] - (2 * c + 6 * e * x))) < 1e-11
    assert np.max(np.abs(d[:, 4, 1] - 6 * e)) < 1e-11


def _knot_limits(spline: SplineInputs, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Left and right limits of the ``order``-th derivative at the interior knots, (m, 2) each.

    Computed from the polynomial pieces with numpy (``np.polyder``/``np.polyval`` in the local
    variable t − x_i), not with the spline's own evaluation.
    """
    pp = spline.ppoly
    x, coef = pp.x, pp.c                        # coef: (degree + 1, intervals, 2), highest first
    left, right = [], []
    for i in range(1, x.size - 1):
        h = x[i] - x[i - 1]
        left.append([np.polyval(np.polyder(coef[:, i - 1, w], order), h) for w in range(2)])
        right.append([np.polyval(np.polyder(coef[:, i, w], order), 0.0) for w in range(2)])
    return np.array(left), np.array(right)


@pytest.mark.parametrize("kind", ["angles", "rates"])
def test_splines_are_c2_at_the_knots_and_the_jerk_may_jump(kind):
    rng = np.random.default_rng(11)
    t = np.cumsum(rng.uniform(0.1, 0.5, 15))
    values = _smooth(t)[:, 0] + 0.02 * rng.standard_normal((t.size, 2))  # noisy: jumps show
    spline = (SplineInputs.from_angles(t, values) if kind == "angles"
              else SplineInputs.from_rates(t, values))
    for order in (0, 1, 2):
        left, right = _knot_limits(spline, order)
        scale = max(1.0, float(np.max(np.abs(right))))
        assert np.max(np.abs(left - right)) < 1e-12 * scale, order
    left, right = _knot_limits(spline, 3)
    jump = np.max(np.abs(left - right))
    if kind == "angles":
        assert jump > 1e-3  # θ⃛ of a cubic spline jumps at the (interior, free) knots
    else:
        assert jump < 1e-12 * max(1.0, float(np.max(np.abs(right))))  # ω̈ is continuous
    assert np.array_equal(spline.breakpoints(), t)
    assert spline.t_start == t[0] and spline.t_end == t[-1]


def _kinked(t: np.ndarray) -> np.ndarray:
    """(n, 3, 2): θ6 = t² up to t = 1, then 1 + 2(t − 1) − 1.5(t − 1)² (θ̈ jumps from 2 to −3);
    θ8 = 0.5 t³ (smooth)."""
    after = t > 1.0
    u = t - 1.0
    th6 = np.where(after, 1.0 + 2.0 * u - 1.5 * u**2, t**2)
    w6 = np.where(after, 2.0 - 3.0 * u, 2.0 * t)
    a6 = np.where(after, -3.0, 2.0)
    return np.stack([np.stack([th6, 0.5 * t**3], -1), np.stack([w6, 1.5 * t**2], -1),
                     np.stack([a6, 3.0 * t], -1)], axis=1)


def test_breaks_split_the_spline_where_the_acceleration_jumps():
    t = np.linspace(0.0, 2.0, 21)                      # t[10] == 1.0, the jump
    x = np.concatenate([np.linspace(0.0, 1.0, 200, endpoint=False), np.linspace(1.0, 2.0, 201)[1:]])
    want = _kinked(x)
    # Angles: each segment's data is a polynomial of degree ≤ 3, reproduced exactly.
    split = SplineInputs.from_angles(t, _kinked(t)[:, 0], breaks=[1.0])
    got = split.derivatives_at(x)[:, :3]
    assert np.max(np.abs(got - want)) < 1e-12 * 10
    assert np.array_equal(split.breakpoints(), t)
    # The left and right θ̈ at the break are the two closed-form values, 2 and −3.
    left, right = _knot_limits(split, 2)
    assert abs(left[9, 0] - 2.0) < 1e-11 and abs(right[9, 0] + 3.0) < 1e-11
    # Without the break the C² spline smooths the jump: its θ̈ is off by ~1 near t = 1.
    smooth = SplineInputs.from_angles(t, _kinked(t)[:, 0])
    assert np.max(np.abs(smooth.derivatives_at(x)[:, 2, 0] - want[:, 2, 0])) > 0.3
    # Rates: ω6 piecewise linear, integrated from θ0; θ and θ̇ continuous at the break.
    rates = SplineInputs.from_rates(t, _kinked(t)[:, 1], theta0=(0.0, 0.0), breaks=[1.0])
    assert np.max(np.abs(rates.derivatives_at(x)[:, :3] - want)) < 1e-12 * 10
    for order in (0, 1):
        left, right = _knot_limits(rates, order)
        assert np.max(np.abs(left - right)) < 1e-12 * 10, order


@pytest.mark.parametrize(("breaks", "match"), [
    ([1.05], r"breaks: 1\.05 s is not one of the sample times"),
    ([0.0], "first or the last sample"),
    ([0.2], r"from t = 0\.0 to 0\.2 s has 3 samples"),
    ([1.0, 1.2], r"from t = 1\.0 to 1\.2\d* s has 3 samples"),
    (["soon"], "breaks: must be a sequence of times"),
    ([math.nan], "not one of the sample times"),
])
def test_bad_breaks_are_refused(breaks, match):
    t = np.linspace(0.0, 2.0, 21)
    with pytest.raises(InputError, match=match):
        SplineInputs.from_angles(t, _kinked(t)[:, 0], breaks=breaks)


def test_wheel_log_with_breaks(tmp_path):
    t = np.linspace(0.0, 2.0, 21)
    path = write_wheel_log(tmp_path / "kink.csv", t, _kinked(t)[:, 0])
    log = load_wheel_log(path, breaks=[1.0])
    x = np.linspace(1.0, 2.0, 50)[1:]
    assert np.max(np.abs(log.derivatives_at(x)[:, 2, 0] + 3.0)) < 1e-11
    with pytest.raises(InputError, match="breaks"):
        load_wheel_log(path, breaks=[3.0])


def test_spline_refuses_times_outside_its_range_but_allows_the_slack():
    t = np.linspace(1.0, 2.0, 5)
    spline = SplineInputs.from_angles(t, np.stack([t, -t], axis=-1))
    assert np.allclose(spline.derivatives(2.0 + 1e-10)[0], [2.0, -2.0], rtol=0, atol=1e-9)
    assert isinstance(spline, WheelInputs)
    with pytest.raises(InputError, match=r"t = 2\.001 s is outside .*\[1\.0, 2\.0\]"):
        spline.derivatives(2.001)
    with pytest.raises(InputError, match=r"t = 0\.5 s is outside"):
        spline.derivatives_at(np.array([1.5, 0.5]))
    with pytest.raises(InputError, match="finite"):
        spline.derivatives(math.nan)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: SplineInputs(np.zeros((4, 3)), "angles"), "ppoly: must be a scipy PPoly"),
    (lambda: SplineInputs(PPoly(np.full((4, 1, 2), np.nan), [0.0, 1.0]), "angles"),
     "ppoly: non-finite"),
    (lambda: SplineInputs(PPoly(np.zeros((4, 1, 2)), [0.0, 1.0]), "speeds"),
     "kind: must be 'angles' or 'rates'"),
    (lambda: SplineInputs.from_angles([0, 1, 2], [[0, 0]] * 3), "at least 4"),
    (lambda: SplineInputs.from_angles([0, 1, 2, 3], [[0, 0]] * 3), r"shape \(4, 2\)"),
    (lambda: SplineInputs.from_angles([0, 1, 1, 3], [[0, 0]] * 4),
     r"t: must be strictly increasing: sample 2 \(t = 1\.0 s\) follows t = 1\.0 s"),
    (lambda: SplineInputs.from_angles([0, 1, 2, 3], [[0, 0], [0, math.nan], [0, 0], [0, 0]]),
     "theta: non-finite value at sample 1"),
    (lambda: SplineInputs.from_angles([0, 1, 2, 3], [[0, 0], [0, 0], [0, 0], [0, 150]]),
     "theta: the interpolated rate of wheel 8 .*between samples 2 and 3"),
    (lambda: SplineInputs.from_rates([0, 1, 2, 3], [[0, 0], [0, 0], [0, 101], [0, 0]]),
     "omega: sample 2 .*beyond MAX_WHEEL_RATE"),
    (lambda: SplineInputs.from_rates([0, 1, 2, 3, 4, 5], [[0, 0], [0, 0], [100, 0], [100, 0],
                                                           [0, 0], [0, 0]]),
     "omega: the interpolated rate of wheel 6 reaches 117.5 rad/s .*samples 2 and 3"),
    (lambda: SplineInputs.from_rates([0, 1, 2, 3], [[0, 0]] * 4, theta0=(0, math.inf)),
     "theta0"),
])
def test_spline_constructors_refuse_bad_samples(call, match):
    with pytest.raises(InputError, match=match):
        call()


# ----------------------------------------------------------------------------- functions

def _sincos(t):
    return np.stack([np.sin(t), np.cos(2.0 * t)], axis=-1)


def _sincos_d(k: int):
    """k-th derivative of (sin t, cos 2t), vectorised."""
    def fn(t):
        s = [np.sin, np.cos, lambda x: -np.sin(x), lambda x: -np.cos(x)][k % 4](t)
        c = (2.0**k) * [np.cos, lambda x: -np.sin(x), lambda x: -np.cos(x), np.sin][k % 4](2.0 * t)
        return np.stack([s, c], axis=-1)
    return fn


def _closed(times: np.ndarray) -> np.ndarray:
    return np.stack([_sincos_d(k)(times) for k in range(5)], axis=1)


def test_function_inputs_rows_0_to_2_exact_and_3_4_by_central_differences():
    inputs = FunctionInputs(_sincos_d(0), _sincos_d(1), _sincos_d(2))
    times = np.linspace(-3.0, 7.0, 41)
    got = inputs.derivatives_at(times)
    want = _closed(times)
    assert np.array_equal(got[:, :3], want[:, :3])
    # Jerk: step ε^(1/3)·max(1, |t|): error ≲ 1e-9 here (|θ⁽⁵⁾| ≤ 32, |θ̈| ≤ 4).
    assert np.max(np.abs(got[:, 3] - want[:, 3])) < 1e-8
    # Snap: second difference, step ε^(1/4)·max(1, |t|): error ≲ 1e-6 here.
    assert np.max(np.abs(got[:, 4] - want[:, 4])) < 1e-6
    one = inputs.derivatives(float(times[7]))
    assert np.max(np.abs(one - got[7])) < 1e-12 * 16


def test_function_inputs_with_jerks_and_snaps_exact_and_snap_from_jerks():
    exact = FunctionInputs(*(_sincos_d(k) for k in range(5)))
    times = np.linspace(0.0, 2.0, 9)
    assert np.array_equal(exact.derivatives_at(times), _closed(times))
    from_jerks = FunctionInputs(*(_sincos_d(k) for k in range(4)))
    assert np.max(np.abs(from_jerks.derivatives_at(times)[:, 4] - _closed(times)[:, 4])) < 1e-7


def test_function_inputs_scalar_only_callables_are_looped():
    # math functions refuse arrays: the array call raises, the times are taken one by one.
    inputs = FunctionInputs(lambda t: [math.sin(t), 0.5 * t * t],
                            lambda t: [math.cos(t), t],
                            lambda t: [-math.sin(t), 1.0],
                            breakpoints=[2.0, 1.0, 2.0])
    times = np.array([0.1, 0.7, 1.3, 2.9])
    got = inputs.derivatives_at(times)
    assert np.allclose(got[:, 0, 0], np.sin(times), rtol=0, atol=1e-15)
    assert np.allclose(got[:, 0, 1], 0.5 * times**2, rtol=0, atol=1e-15)
    assert np.allclose(got[:, 3, 0], -np.cos(times), rtol=0, atol=1e-8)
    assert np.allclose(got[:, 3:, 1], 0.0, rtol=0, atol=1e-9)
    assert np.array_equal(inputs.breakpoints(), [1.0, 2.0])


def test_function_inputs_transposed_array_results_are_not_trusted():
    # np.array([θ6(t), θ8(t)]) of an array of times is (2, n), not (n, 2): for n = 2 the shape
    # matches, so the vectorised result is checked against single calls (n ≥ 3) or not used.
    inputs = FunctionInputs(lambda t: np.array([t, 3.0 * t]), lambda t: np.array([1.0 + 0 * t, 3.0 + 0 * t]),
                            lambda t: np.array([0 * t, 0 * t]))
    for times in (np.array([0.5, 1.5]), np.array([0.5, 1.5, 2.5]), np.array([0.5] * 2)):
        got = inputs.derivatives_at(times)
        assert np.array_equal(got[:, 0], np.stack([times, 3.0 * times], axis=-1))


@pytest.mark.parametrize(("bad", "name", "match"), [
    ("angles", "angles", r"angles: at t = 1\.5 s: non-finite value"),
    ("rates", "rates", r"rates: at t = 1\.5 s: non-finite value"),
    ("accelerations", "accelerations", r"accelerations: at t = 1\.5 s: non-finite"),
    ("shape", "angles", r"angles: at t = 0\.5 s: must return two values .*shape \(3,\)"),
    ("text", "rates", r"rates: at t = 0\.5 s: must return two numbers"),
])
def test_function_inputs_non_finite_or_malformed_values_name_the_input_and_time(bad, name, match):
    def nan_after(fn):
        return lambda t: np.where(np.asarray(t)[..., None] >= 1.5, np.nan, fn(t))
    fns = [_sincos_d(0), _sincos_d(1), _sincos_d(2)]
    if bad in ("angles", "rates", "accelerations"):
        k = ["angles", "rates", "accelerations"].index(bad)
        fns[k] = nan_after(fns[k])
    elif bad == "shape":
        fns[0] = lambda t: [0.0, 1.0, 2.0]
    else:
        fns[1] = lambda t: ["fast", "slow"]
    inputs = FunctionInputs(*fns)
    for call in (lambda: inputs.derivatives_at(np.array([0.5, 1.0, 1.5, 2.0])),
                 lambda: inputs.derivatives(1.5 if bad not in ("shape", "text") else 0.5)):
        with pytest.raises(InputError, match=match) as info:
            call()
        assert info.value.name == name


def test_function_inputs_refuse_non_callables_and_bad_times():
    with pytest.raises(InputError, match="rates: must be a callable"):
        FunctionInputs(_sincos_d(0), 3.0, _sincos_d(2))
    with pytest.raises(InputError, match="breakpoints"):
        FunctionInputs(_sincos_d(0), _sincos_d(1), _sincos_d(2), breakpoints=[math.nan])
    inputs = FunctionInputs(_sincos_d(0), _sincos_d(1), _sincos_d(2))
    with pytest.raises(InputError, match="t: must be finite"):
        inputs.derivatives(math.inf)


# ----------------------------------------------------------------------------- CSV wheel logs

GOOD_ROWS = "0,0,0\n0.5,0.5,0.4\n1,1,0.8\n1.5,1.5,1.2\n2,2,1.6\n"
RATE_ROWS = "0,1,1\n0.5,1,1.2\n1,1,1.4\n1.5,1,1.6\n2,1,1.8\n"

# (id, file text, column, line): the line as an editor shows it (header on line 1 unless
# comments or blank lines come first).
BAD_FILES = [
    ("empty", "", None, None),
    ("only comments", "# a log\n\n   # nothing else\n", None, None),
    ("not utf8", b"t,theta_6,theta_8\n0,0,0\n1,\xff,0\n", None, 3),
    ("binary", b"t,theta_6,theta_8\n0,0\x00,0\n", None, 2),
    ("semicolons", "# exported\nt;theta_6;theta_8\n0;0;0\n", None, 2),
    ("ragged", "t,theta_6,theta_8\n0,0,0\n0.5,1,2,3\n1,1,1\n2,2,2\n", None, 3),
    ("open quote", "t,theta_6,theta_8\n0,0,0\n\"1,1,1\n2,2,2\n3,3,3\n", None, 3),
    ("quoted newline", "t,theta_6,theta_8\n0,0,0\n1,\"1\n2\",2\n3,3,3\n4,4,4\n", None, 3),
    ("missing angle", "t,theta_6\n" + "0,0\n1,1\n2,2\n3,3\n", "theta_8", 1),
    ("missing t", "# log\nomega_6,omega_8\n1,1\n1,1\n1,1\n1,1\n", "t", 2),
    ("only t", "t\n0\n1\n2\n3\n", "theta_6", 1),
    ("unknown", "t,theta_6,theta_8,speed\n" + "0,0,0,1\n1,1,1,1\n2,2,2,1\n3,3,3,1\n", "speed", 1),
    ("case", "T,theta_6,theta_8\n" + GOOD_ROWS, "T", 1),
    ("duplicate", "t,theta_6,theta_6\n" + GOOD_ROWS, "theta_6", 1),
    ("ambiguous", "t,theta_6,theta_8,omega_6\n" + "0,0,0,1\n1,1,1,1\n2,2,2,1\n3,3,3,1\n",
     "omega_6", 1),
    ("non-numeric", "t,theta_6,theta_8\n0,0,0\n0.5,0.5,0.4\n1,fast,0.8\n1.5,1.5,1.2\n",
     "theta_6", 4),
    ("empty cell", "t,theta_6,theta_8\n0,0,0\n0.5,0.5,\n1,1,0.8\n1.5,1.5,1.2\n", "theta_8", 3),
    ("short row", "t,theta_6,theta_8\n0,0,0\n0.5,0.5\n1,1,0.8\n1.5,1.5,1.2\n", "theta_8", 3),
    ("trailing comment", "t,theta_6,theta_8\n0,0,0\n0.5,0.5,0.4 # ok\n1,1,0.8\n1.5,1.5,1.2\n",
     "theta_8", 3),
    ("nan", "# a\n# b\nt,theta_6,theta_8\n0,0,0\n\n0.5,NaN,0.4\n1,1,0.8\n1.5,1.5,1.2\n",
     "theta_6", 6),
    ("inf", "t,omega_6,omega_8\n0,1,1\n0.5,1,inf\n1,1,1\n1.5,1,1\n", "omega_8", 3),
    ("overflow", "t,theta_6,theta_8\n0,0,0\n0.5,0.5,0.4\n1e400,1,0.8\n1.5,1.5,1.2\n", "t", 4),
    ("t equal", "t,theta_6,theta_8\n0,0,0\n0.5,0.5,0.4\n0.5,1,0.8\n1.5,1.5,1.2\n", "t", 4),
    ("t decreasing", "t,theta_6,theta_8\n0,0,0\n0.5,0.5,0.4\n1,1,0.8\n# pause\n0.9,1.5,1.2\n"
     "2,2,2\n", "t", 6),
    ("three samples", "t,theta_6,theta_8\n0,0,0\n1,1,1\n2,2,2\n", None, 4),
    ("header only", "t,theta_6,theta_8\n", None, 1),
    ("rate sample", "t,omega_6,omega_8\n0,1,1\n0.5,1,1\n1,-100.5,1\n1.5,1,1\n2,1,1\n",
     "omega_6", 4),
    ("rate spline", "t, omega_6 , omega_8\n0,0,0\n1,0,0\n2,100,0\n3,100,0\n4,0,0\n5,0,0\n",
     "omega_6", 4),
    ("angle spline", "t,theta_6,theta_8\n0,0,0\n0.1,0,0\n0.2,0,0\n0.3,0,60\n", "theta_8", 2),
]


@pytest.mark.parametrize(("text", "column", "line"), [b[1:] for b in BAD_FILES],
                         ids=[b[0] for b in BAD_FILES])
def test_bad_wheel_logs_raise_typed_errors_naming_file_column_and_line(tmp_path, text, column,
                                                                        line):
    path = tmp_path / "log.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(WheelInputError) as info:
        load_wheel_log(path)
    err = info.value
    message = str(err)
    assert message.startswith(str(path)), message
    assert err.path == path and err.column == column and err.row == line, message
    if line is not None:
        assert f"line {line}" in message, message
    if column is not None:
        assert f"column '{column}'" in message, message
    assert sorted(os.listdir(tmp_path)) == ["log.csv"]  # nothing left behind


@pytest.mark.parametrize(("kind", "words"), [
    ("missing angle", ["missing", "theta_8", "t, theta_6, theta_8", "t, omega_6, omega_8"]),
    ("only t", ["theta_6, theta_8 or omega_6, omega_8"]),
    ("unknown", ["unknown", "'speed'"]),
    ("ambiguous", ["ambiguous", "theta_6, theta_8", "omega_6"]),
    ("t decreasing", ["t = 0.9 s", "t = 1.0 s on line 4"]),
    ("rate spline", ["117.5 rad/s", "between line 4 and line 5", "MAX_WHEEL_RATE = 100"]),
    ("three samples", ["3 sample", "at least 4"]),
    ("non-numeric", ["'fast'"]),
    ("ragged", ["4 cells where the header has 3"]),
])
def test_wheel_log_messages_say_what_is_wrong(tmp_path, kind, words):
    text = dict((b[0], b[1]) for b in BAD_FILES)[kind]
    path = tmp_path / "log.csv"
    path.write_text(str(text))
    with pytest.raises(WheelInputError) as info:
        load_wheel_log(path)
    for word in words:
        assert word in str(info.value), str(info.value)


def test_missing_unreadable_and_directory_wheel_logs(tmp_path):
    with pytest.raises(WheelInputError, match="file not found") as info:
        load_wheel_log(tmp_path / "absent.csv")
    assert info.value.path == tmp_path / "absent.csv" and info.value.row is None
    with pytest.raises(WheelInputError, match="is a directory"):
        load_wheel_log(tmp_path)
    with pytest.raises(WheelInputError, match="not a file path: 3"):
        load_wheel_log(3)
    if os.geteuid() != 0:  # root reads anything
        locked = tmp_path / "locked.csv"
        locked.write_text("t,theta_6,theta_8\n" + GOOD_ROWS)
        locked.chmod(0)
        with pytest.raises(WheelInputError, match="cannot read"):
            load_wheel_log(locked)
    assert isinstance(WheelInputError("x"), InputError)


def test_good_wheel_logs_load_with_bom_comments_spaces_and_any_column_order(tmp_path):
    path = tmp_path / "angles.csv"
    path.write_bytes(("\ufeff# encoder log\n\n theta_8 , t,theta_6 \n"
                      + "".join(f"{b},{a},{c}\n" for a, c, b in
                                (r.split(",") for r in GOOD_ROWS.split()))
                      + "# end\n").encode("utf-8"))
    log = load_wheel_log(path)
    assert log.kind == "angles" and log.t_start == 0.0 and log.t_end == 2.0
    # θ6 = t, θ8 = 0.8 t: linear data, reproduced exactly.
    x = np.linspace(0.0, 2.0, 21)
    d = log.derivatives_at(x)
    assert np.max(np.abs(d[:, 0] - np.stack([x, 0.8 * x], -1))) < 1e-14
    assert np.max(np.abs(d[:, 1] - [1.0, 0.8])) < 1e-14
    rates = tmp_path / "rates.csv"
    rates.write_text("t,omega_6,omega_8\r\n" + RATE_ROWS.replace("\n", "\r\n"))
    log = load_wheel_log(str(rates))
    # ω6 = 1, ω8 = 1 + 0.4 t, from θ = 0 at t = 0: θ6 = t, θ8 = t + 0.2 t².
    d = log.derivatives_at(x)
    assert log.kind == "rates"
    assert np.max(np.abs(d[:, 0] - np.stack([x, x + 0.2 * x**2], -1))) < 1e-14


def test_write_then_load_is_exact_at_the_samples(tmp_path):
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(1e-3, 0.02, 200)) + 1.0 / 3.0
    theta = np.cumsum(rng.normal(0.0, 0.01, (200, 2)), axis=0) * math.pi
    path = write_wheel_log(tmp_path / "sub" / "log.csv", t, theta)
    assert sorted(os.listdir(tmp_path / "sub")) == ["log.csv"]
    lines = path.read_text().splitlines()
    assert lines[0] == "t,theta_6,theta_8"
    # The text holds the very floats (read back by Python's own float(), not by the loader).
    back = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert np.array_equal(back[:, 0], t) and np.array_equal(back[:, 1:], theta)
    log = load_wheel_log(path)
    assert np.array_equal(log.breakpoints(), t)
    values = log.derivatives_at(t)[:, 0]
    assert np.array_equal(values[:-1], theta[:-1])  # a knot is the start of its piece
    assert np.max(np.abs(values[-1] - theta[-1])) < 1e-14


def test_write_wheel_log_refuses_bad_data_and_leaves_the_old_file(tmp_path):
    path = tmp_path / "log.csv"
    t = np.linspace(0.0, 1.0, 5)
    write_wheel_log(path, t, np.stack([t, t], -1))
    before = path.read_bytes()
    with pytest.raises(InputError, match="strictly increasing"):
        write_wheel_log(path, t[::-1], np.stack([t, t], -1))
    with pytest.raises(OutputError):
        write_wheel_log(tmp_path, t, np.stack([t, t], -1))  # a folder cannot be replaced
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["log.csv"]


def test_wheel_input_names_are_exported():
    for name in ("FunctionInputs", "SplineInputs", "load_wheel_log", "write_wheel_log",
                 "MAX_WHEEL_RATE", "WheelInputError"):
        assert name in rp.__all__ and hasattr(rp, name), name
    assert rp.MAX_WHEEL_RATE == 100.0


# ----------------------------------------------------------------------------- fuzz

_TOKENS = st.sampled_from(["t", "theta_6", "theta_8", "omega_6", "omega_8", "x", "T", " ", ",",
                           ",", ",", "\n", "\n", "\r\n", "\r", "#", "\"", "0", "1", "-2.5",
                           "1e308", "1e400", "nan", "inf", "-0", "5e-324", "0.1", "99.9", "101",
                           "\ufeff", "\x00", ";", "\t", "é"])
_NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                     st.floats(min_value=-120, max_value=120), st.integers(-3, 3))


@st.composite
def _wheel_logs(draw) -> str:
    """Mostly well-formed logs with a few cells, names or lines spoiled, or token soup."""
    if draw(st.integers(0, 3)) == 0:
        return "".join(draw(st.lists(_TOKENS, max_size=60)))
    header = draw(st.sampled_from([["t", "theta_6", "theta_8"]] * 3 + [["t", "omega_6", "omega_8"]] * 2
                                  + [["theta_8", "t", "theta_6"], ["t", "theta_6"],
                                     ["t", "theta_6", "theta_8", "omega_6"]]))
    n = draw(st.sampled_from([0, 2, 3] + [4, 5, 6, 9] * 3))
    if draw(st.integers(0, 4)) == 0:  # any order, repeats possible
        times = sorted(draw(st.lists(st.floats(-10, 10), min_size=n, max_size=n)))
    else:
        scale = draw(st.sampled_from([1e-3, 0.1, 1.0, 1e200]))
        steps = draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n))
        times = [float(v) for v in scale * np.cumsum(steps)]
    slopes = {name: draw(st.floats(-20, 20)) for name in header}
    rows = []
    for k in range(n):
        cells = [repr(times[k]) if name == "t"
                 else repr(slopes[name] * times[k] + draw(st.floats(-1e-4, 1e-4)))
                 for name in header]
        if draw(st.integers(0, 6)) == 0:
            cells[draw(st.integers(0, len(cells) - 1))] = str(draw(st.one_of(_NUMBERS, _TOKENS)))
        rows.append(",".join(cells))
    lines = [",".join(header), *rows]
    if draw(st.integers(0, 3)) == 0 and lines:
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(
            ["# note", "", "  ", "1,2", "1,2,3,4", "\"", "#,#,#"])))
    return "\n".join(lines) + draw(st.sampled_from(["", "\n", "\r\n"]))


def _check_fuzz(path: Path) -> bool:
    try:
        log = load_wheel_log(path)
    except WheelInputError as exc:
        assert exc.path == path
        return False
    assert isinstance(log, SplineInputs)
    knots = log.breakpoints()
    d = log.derivatives_at(np.concatenate([knots, (knots[:-1] + knots[1:]) / 2]))
    assert np.all(np.isfinite(d))
    assert np.all(np.abs(d[:, 1]) <= MAX_WHEEL_RATE)
    return True


@settings(SETTINGS, max_examples=400)
@given(_wheel_logs())
def _fuzz_text(folder: Path, loaded: list[bool], text: str) -> None:
    path = folder / "fuzz.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    loaded.append(_check_fuzz(path))


def test_fuzzed_wheel_logs_load_or_raise_wheel_input_errors(tmp_path):
    loaded: list[bool] = []
    _fuzz_text(tmp_path, loaded)
    assert len(loaded) == 400
    print(f"{sum(loaded)} of {len(loaded)} fuzzed logs loaded")
    assert 40 <= sum(loaded) <= 360  # both outcomes are reached


@settings(SETTINGS, max_examples=150)
@given(st.binary(max_size=200))
def test_arbitrary_bytes_load_or_raise_wheel_input_errors(tmp_path, data):
    path = tmp_path / "bytes.csv"
    path.write_bytes(data)
    try:
        _check_fuzz(path)
    except RobotnikError as exc:  # pragma: no cover - only WheelInputError is expected
        raise AssertionError(f"{type(exc).__name__} instead of WheelInputError: {exc}") from exc
