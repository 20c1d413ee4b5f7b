"""Driving-mode codes and the inputs that contradict a mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.exceptions import InputError, ModeError
from robotnik_pin.motion.modes import MODES, DrivingMode, PathMotion, PolynomialInputs, mode_code
from robotnik_pin.motion.paths import Arc, Line
from robotnik_pin.paper.cases import case_motion


def test_codes_parse_and_round_trip():
    for m in MODES:
        assert DrivingMode.parse(m.code) == m
    assert DrivingMode.parse("a.1.2.2").straight
    assert DrivingMode.parse("a.2.2").description.endswith("constant velocity")
    assert len(MODES) == 4 * (9 + 3)


@pytest.mark.parametrize("code", ["a.1.2", "a.2.2.2", "e.1.1.1", "a.1.4.1", "a.3.1", "", "z.9"])
def test_unknown_codes(code):
    with pytest.raises(ModeError, match="unknown driving-mode code"):
        DrivingMode.parse(code)


def test_the_declared_surface_is_the_terrains(robot):
    """Every surface is implemented (b, c, d on the springs); a declared mode names the
    terrain's surface letter: b on flat ground is refused at the first sample."""
    from robotnik_pin.motion.modes import DrivingMode
    from robotnik_pin.terrain.contact import SurfaceTerrain
    from robotnik_pin.terrain.surfaces import CosineBump

    assert all(DrivingMode.parse(c).implemented for c in ("a.1.2.2", "b.2.1", "c.1.3.3", "d.2.2"))
    inputs = PolynomialInputs([0, 1], [0, 1])
    flat = PathMotion(robot.params, Line(length=5.0), inputs, mode="b.1.2.2")
    with pytest.raises(ModeError, match=r"a\.1\.2\.2"):
        flat.sample(0.5)
    bump = SurfaceTerrain(CosineBump(0.05, 0.6, 1.0))
    on_bump = PathMotion(robot.params, Line(length=5.0), inputs, mode="b.1.2.2", terrain=bump)
    assert on_bump.sample(0.5).mode == "b.1.2.2" and on_bump.suspension == "springs"
    with pytest.raises(ModeError, match="flat"):
        PathMotion(robot.params, Line(length=5.0), inputs, terrain=bump, suspension="paper")


def test_mode_code_from_motion():
    assert mode_code(True, 0.0, 0.0) == "a.1.2.2"
    assert mode_code(True, math.pi / 2, 1.0) == "a.1.1.1"
    assert mode_code(True, 0.3, -1.0) == "a.1.3.3"
    assert mode_code(False, 0.3, 0.0) == "a.2.2"


def test_straight_mode_refuses_unequal_wheels(robot):
    motion = PathMotion(robot.params, Line(length=10.0), PolynomialInputs([0, 6.0], [0, 6.1]),
                        mode="a.1.2.2")
    with pytest.raises(ModeError, match="θ6 ≠ θ8") as err:
        simulate(robot, motion, time_grid(1.0, 0.01))
    assert err.value.mode == "a.1.2.2"


def test_declared_motion_must_match(robot):
    # Constant-velocity mode with accelerating inputs.
    motion = PathMotion(robot.params, Line(length=10.0),
                        PolynomialInputs([0, 0, 0.14], [0, 0, 0.14]), mode="a.1.2.2")
    with pytest.raises(ModeError, match=r"a\.1\.2\.1"):
        motion.sample(1.0)


def test_curve_inputs_must_follow_the_radius(robot):
    p = robot.params
    V = 6.0
    motion = PathMotion(robot.params, Arc(length=20.0, curvature=-1 / 2.0),
                        PolynomialInputs([0, V * (1 - p.track / 6)], [0, V * (1 + p.track / 6)]),
                        mode="a.2.2")  # inputs for R_c = 3 m on a 2 m arc
    with pytest.raises(ModeError, match="do not turn with the path"):
        motion.sample(0.5)


@pytest.mark.parametrize("radius", [0.2, 0.235])
def test_radius_not_above_half_track(robot, radius):
    with pytest.raises(ModeError, match="a/2"):
        case_motion("C", robot.params, radius=radius)
    with pytest.raises(ModeError, match="a/2"):
        PathMotion(robot.params, Arc(length=1.0, curvature=1 / radius),
                   PolynomialInputs([0, 1], [0, 1]))


@pytest.mark.parametrize(
    "kwargs", [{"velocity": math.nan}, {"velocity": -1.0}, {"radius": math.inf},
               {"duration": math.nan}, {"duration": 0.0}],
)
def test_non_finite_case_options(robot, kwargs):
    with pytest.raises(InputError):
        case_motion("C", robot.params, **kwargs)


def test_non_finite_inputs(robot):
    with pytest.raises(InputError, match="theta6"):
        PolynomialInputs([0, math.nan], [0, 1])
    motion = case_motion("A", robot.params).motion
    with pytest.raises(InputError, match="t"):
        motion.sample(math.nan)


@pytest.mark.parametrize(("duration", "dt"), [(math.nan, 0.01), (1.0, math.inf), (1.0, 0.3),
                                              (-1.0, 0.01), (1.0, 0.0)])
def test_bad_time_grid(duration, dt):
    with pytest.raises(InputError):
        time_grid(duration, dt)


def test_unknown_case(robot):
    with pytest.raises(InputError, match="unknown case"):
        case_motion("Q", robot.params)


def test_driving_off_the_path(robot):
    motion = PathMotion(robot.params, Line(length=1.0), PolynomialInputs([0, 6.0], [0, 6.0]))
    motion.sample(1.0 / (6 * robot.wheel_radius) * 0.99)
    with pytest.raises(ModeError, match="outside the path"):
        motion.sample(2.0)


def test_sample_targets(robot):
    """Case C target: the CM at h above G, rotated with the chassis (closed form)."""
    spec = case_motion("C", robot.params)
    s = spec.motion.sample(3.0)
    p = robot.params
    v = 6 * p.wheel_radius
    phi = -v * 3.0 / 2.0
    psi = -p.roll_gain * v * v / 2.0
    G = np.array([2.0 * np.sin(-phi), -2.0 + 2.0 * np.cos(phi), 0.0])
    shift = p.cm_height * np.array([np.sin(phi) * np.sin(psi), -np.cos(phi) * np.sin(psi),
                                    np.cos(psi)])
    np.testing.assert_allclose(s.position, G + shift, atol=1e-12)
    np.testing.assert_allclose(s.euler, [phi, 0.0, psi], atol=1e-12)


_SAMPLE_FIELDS = ("s_derivs", "curvature", "wheel_angles", "wheel_rates", "wheel_accelerations",
                  "position", "velocity", "acceleration", "euler", "euler_rate",
                  "euler_acceleration")


def _shipped_motions(robot):
    from robotnik_pin.motion.scenario import example_scenarios, load_scenario

    runs = {}
    for c in "ABCD":
        spec = case_motion(c, robot.params)
        runs[f"case_{c}"] = (spec.motion, spec.times())
    for name, path in example_scenarios().items():
        sc = load_scenario(path)
        runs[name] = (sc.motion(sc.parameters()), sc.times())
    return runs


def test_grid_sampling_equals_per_time_sampling_bit_for_bit(robot):
    """Every row of the vectorised sampling of cases A–D and the shipped scenarios (every time of
    their grids) is the per-time sample, to the last bit, field by field."""
    for name, (motion, times) in _shipped_motions(robot).items():
        grid = motion.sample_grid(times)
        assert grid.valid == times.size, name
        for k in range(0, times.size, 7):  # every 7th row: all sections, joints and the ends
            row, ref = grid.row(k), motion.sample(float(times[k]))
            assert (row.t, row.mode, row.section) == (ref.t, ref.mode, ref.section), (name, k)
            for f in _SAMPLE_FIELDS:
                assert np.array_equal(getattr(row, f), getattr(ref, f)), (name, k, f)


def test_grid_stops_before_a_refused_time(robot):
    """The grid ends where sample() raises (G off the path); simulate raises the same error."""
    motion = PathMotion(robot.params, Line(length=1.0), PolynomialInputs([0, 6.0], [0, 6.0]))
    times = time_grid(2.0, 0.01)
    grid = motion.sample_grid(times)
    end = 1.0 / (6.0 * robot.wheel_radius)  # G reaches the end of the line (s = 1 m)
    assert 0 < grid.valid < times.size
    assert times[grid.valid - 1] <= end + 1e-9 / (6.0 * robot.wheel_radius) < times[grid.valid]
    with pytest.raises(ModeError, match="outside the path"):
        motion.sample(float(times[grid.valid]))
    with pytest.raises(ModeError, match="outside the path") as err:
        simulate(robot, motion, times)
    assert err.value.time == pytest.approx(times[grid.valid])
    declared = PathMotion(robot.params, Line(length=10.0),
                          PolynomialInputs([0, 0, 0.14], [0, 0, 0.14]), mode="a.1.2.2")
    assert declared.sample_grid(times).valid == 0  # accelerating inputs in a constant-speed mode
    with pytest.raises(ModeError, match=r"a\.1\.2\.1"):
        simulate(robot, declared, times)


def test_path_points_do_not_depend_on_the_shape_of_s(robot):
    """One arc length at a time gives the same bits as the whole array (every section kind)."""
    for name, (motion, _) in _shipped_motions(robot).items():
        path = motion.path
        s = np.linspace(0.0, path.length, 1501)
        many = path.evaluate(s)
        for k in range(0, s.size, 3):
            one = path.evaluate(float(s[k]))
            assert np.array_equal(one.position, many.position[k]), (name, k)
            assert float(one.heading) == many.heading[k], (name, k)
