"""Scenario files, case D, and the physics of their solved trajectories."""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from robotnik_pin.core import trajectory as trajectory_module
from robotnik_pin.core.points import COORDINATES, NUM_POINTS
from robotnik_pin.core.trajectory import run_scenario, simulate
from robotnik_pin.exceptions import InputError, ScenarioError
from robotnik_pin.motion.scenario import (
    example_scenario,
    example_scenarios,
    load_scenario,
    plan_view,
    scenario_from_dict,
)
from robotnik_pin.paper.cases import CASE_D_SCENARIO, case_motion
from robotnik_pin.util.rotations import matrix_from_angles

S_CURVE = '''name = "s-curve"
dt = 0.01                     # s
[start]                       # optional: x, y in m, heading in rad
x = 0.0
y = 0.0
heading = 0.0
[[section]]
kind = "line"                 # line | arc | clothoid
length = 2.0                  # m, along the path of rod 1 (the chassis CM)
speed = 0.5                   # m/s at the start of the section
motion = "constant"           # constant | traction | braking
[[section]]
kind = "clothoid"
length = 1.0
curvature_end = 0.5           # 1/m; starts from the previous section's end curvature
motion = "traction"
acceleration = 0.1            # m/s^2, positive; braking decelerates by this amount
[[section]]
kind = "arc"
length = 1.5
curvature = 0.5               # 1/m, must equal the running curvature
'''
EXAMPLES = ("braking-stop", "case-d", "case-e", "cross-slope-10deg", "figure-eight",
            "rough-heightmap", "s-curve", "uphill-10deg")
#: The shipped scenarios on flat ground with the paper's closure (the terrain ones are tested in
#: tests/test_springs_trajectory.py).
FLAT = ("braking-stop", "case-d", "figure-eight", "s-curve")
NEWTON_TOL = 1e-13
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def solved(robot):
    """Every shipped flat-ground scenario (case D among them), solved once: name -> (scenario,
    trajectory)."""
    return {name: run_scenario(path, robot=robot) for name, path in example_scenarios().items()
            if name in FLAT}


def _base() -> dict:
    return tomllib.loads(S_CURVE)


# --------------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------------


def test_shipped_examples():
    assert tuple(example_scenarios()) == EXAMPLES
    text = resources.files("robotnik_pin").joinpath("data", "scenarios", "s-curve.toml").read_text()
    assert text == S_CURVE


def test_s_curve_resolved():
    sc = example_scenario("s-curve")
    assert sc.name == "s-curve" and sc.dt == 0.01 and sc.length == 4.5
    assert [s.kind for s in sc.sections] == ["line", "clothoid", "arc"]
    assert [s.motion for s in sc.sections] == ["constant", "traction", "constant"]
    assert sc.modes == ("a.1.2.2", "a.2.1", "a.2.2")
    v1 = math.sqrt(0.25 + 2 * 0.1 * 1.0)
    np.testing.assert_allclose([s.speed_end for s in sc.sections], [0.5, v1, v1], atol=1e-15)
    np.testing.assert_allclose([s.duration for s in sc.sections],
                               [4.0, 2.0 / (0.5 + v1), 1.5 / v1], atol=1e-14)
    assert sc.duration == pytest.approx(sum(s.duration for s in sc.sections), abs=1e-14)
    t = sc.times()
    assert t[0] == 0.0 and t[-1] <= sc.duration < t[-1] + sc.dt
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-15)
    assert sc.parameters() == sc.motion().params  # no [robot] table: the shipped parameters


def test_from_dict_equals_file():
    a = scenario_from_dict(_base())
    b = example_scenario("s-curve")
    assert a.sections == b.sections and a.name == b.name


def test_optional_keys_and_defaults():
    data = _base()
    del data["dt"], data["start"], data["name"]
    data["section"][1]["speed"] = 0.5  # equal to the running speed: accepted
    data["section"][0].pop("motion")
    sc = scenario_from_dict(data, name="mine")
    assert sc.name == "mine" and sc.dt == 0.01 and sc.sections[0].motion == "constant"
    data["start"] = {"x": 1.0, "y": -2.0, "heading": 0.5}
    sc = scenario_from_dict(data)
    np.testing.assert_allclose(sc.plan_view().joints[0], [1.0, -2.0])
    assert sc.sections[0].mode == "a.1.3.2"
    # A scenario may start on an arc, with start.curvature.
    arc = {"section": [{"kind": "arc", "length": 1.0, "curvature": 0.5, "speed": 0.4}],
           "start": {"curvature": 0.5}}
    assert scenario_from_dict(arc).sections[0].curvature_start == 0.5


def _mutate(change):
    data = _base()
    change(data)
    return data


def _set(path, value):
    def change(d):
        *head, last = path
        for k in head:
            d = d[k]
        d[last] = value
    return change


def _delete(path):
    def change(d):
        *head, last = path
        for k in head:
            d = d[k]
        del d[last]
    return change


BAD = {
    # unknown keys
    "unknown top key": (_set(["speed"], 1.0), None, "speed"),
    "unknown start key": (_set(["start", "z"], 1.0), None, "start.z"),
    "unknown section key": (_set(["section", 1, "radius"], 2.0), 1, "radius"),
    "key of another kind": (_set(["section", 0, "curvature"], 0.5), 0, "curvature"),
    "unknown robot key": (_set(["robot"], {"wheel": {"colour": 1}}), None, "robot.wheel.colour"),
    "unknown robot table": (_set(["robot"], {"engine": {"k": 1}}), None, "robot.engine"),
    # missing keys
    "no sections": (_delete(["section"]), None, "section"),
    "missing kind": (_delete(["section", 2, "kind"]), 2, "kind"),
    "missing length": (_delete(["section", 1, "length"]), 1, "length"),
    "missing first speed": (_delete(["section", 0, "speed"]), 0, "speed"),
    "missing arc curvature": (_delete(["section", 2, "curvature"]), 2, "curvature"),
    "missing curvature_end": (_delete(["section", 1, "curvature_end"]), 1, "curvature_end"),
    "missing acceleration": (_delete(["section", 1, "acceleration"]), 1, "acceleration"),
    # wrong types
    "length as string": (_set(["section", 0, "length"], "2.0"), 0, "length"),
    "kind as number": (_set(["section", 0, "kind"], 3), 0, "kind"),
    "motion as number": (_set(["section", 0, "motion"], 1), 0, "motion"),
    "speed as boolean": (_set(["section", 0, "speed"], True), 0, "speed"),
    "curvature as string": (_set(["section", 2, "curvature"], "0.5"), 2, "curvature"),
    "acceleration as array": (_set(["section", 1, "acceleration"], [0.1]), 1, "acceleration"),
    "dt as string": (_set(["dt"], "0.01"), None, "dt"),
    "name as number": (_set(["name"], 5), None, "name"),
    "start as number": (_set(["start"], 3), None, "start"),
    "heading as string": (_set(["start", "heading"], "0"), None, "start.heading"),
    "section as table": (_set(["section"], {"kind": "line", "length": 1.0}), None, "section"),
    "section as number": (_set(["section", 1], 7), 1, "section"),
    "robot value as string": (_set(["robot"], {"wheel": {"radius": "big"}}), None,
                              "robot.wheel.radius"),
    # bad values
    "unknown kind": (_set(["section", 0, "kind"], "spiral"), 0, "kind"),
    "unknown motion": (_set(["section", 1, "motion"], "coast"), 1, "motion"),
    "negative length": (_set(["section", 0, "length"], -1.0), 0, "length"),
    "nan length": (_set(["section", 0, "length"], math.nan), 0, "length"),
    "negative acceleration": (_set(["section", 1, "acceleration"], -0.1), 1, "acceleration"),
    "acceleration when constant": (_set(["section", 0, "acceleration"], 0.1), 0, "acceleration"),
    "zero dt": (_set(["dt"], 0.0), None, "dt"),
    "negative speed": (_set(["section", 0, "speed"], -0.5), 0, "speed"),
    "zero speed without traction": (_set(["section", 0, "speed"], 0.0), 0, "speed"),
    "negative radius": (_set(["robot"], {"wheel": {"radius": -0.1}}), None, "robot.wheel.radius"),
    # speed
    "braking to a stop": (lambda d: d["section"][2].update(motion="braking", acceleration=0.2),
                          2, "acceleration"),
    "speed differs from running speed": (_set(["section", 1, "speed"], 0.6), 1, "speed"),
    "later speed differs": (_set(["section", 2, "speed"], 0.5), 2, "speed"),
    # continuity
    "arc curvature mismatch": (_set(["section", 2, "curvature"], 0.4), 2, "curvature"),
    "line after an arc": (lambda d: d["section"].append({"kind": "line", "length": 1.0}), 3,
                          "curvature"),
    "clothoid start mismatch": (_set(["section", 1, "curvature_start"], 0.1), 1,
                                "curvature_start"),
    "arc without start curvature": (lambda d: d["section"].insert(
        0, {"kind": "arc", "length": 1.0, "curvature": 0.5, "speed": 0.5}), 0, "curvature"),
    # |κ| ≥ 2/a (a = 0.47 m: 2/a = 4.26 1/m)
    "clothoid too tight": (lambda d: (d["section"][1].update(curvature_end=4.3),
                                      d["section"][2].update(curvature=4.3)), 1, "curvature_end"),
    "arc too tight": (lambda d: (d.update(start={"curvature": 5.0}), d["section"].__setitem__(
        0, {"kind": "arc", "length": 1.0, "curvature": 5.0, "speed": 0.5})), 0, "curvature"),
    "track too wide for the curve": (_set(["robot"], {"chassis": {"track": 4.1}}), 1,
                                     "curvature_end"),
    # names are file stems
    "name with a NUL byte": (_set(["name"], "a\x00b"), None, "name"),
    "name of 300 characters": (_set(["name"], "n" * 300), None, "name"),
    "name escaping the folder": (_set(["name"], "../escaped"), None, "name"),
    "name with folders": (_set(["name"], "sub/dir/name"), None, "name"),
    "hidden name": (_set(["name"], ".hidden"), None, "name"),
    "name like an option": (_set(["name"], "-x"), None, "name"),
    "name with a space": (_set(["name"], "my run"), None, "name"),
    "empty name": (_set(["name"], ""), None, "name"),
    # physically meaningful ranges, and dt ≤ duration
    "dt above the duration": (_set(["dt"], 100.0), None, "dt"),
    "speed above 30 m/s": (_set(["section", 0, "speed"], 31.0), 0, "speed"),
    "speed below 1 mm/s": (_set(["section", 0, "speed"], 5e-324), 0, "speed"),
    "acceleration above 50 m/s²": (_set(["section", 1, "acceleration"], 51.0), 1, "acceleration"),
    "length of 1e12 m": (_set(["section", 0, "length"], 1e12), 0, "length"),
    "length of 1e300 m": (_set(["section", 0, "length"], 1e300), 0, "length"),
    "length beyond the float range": (_set(["section", 0, "length"], 2**1100), 0, "length"),
    "start far away": (_set(["start", "x"], 1e8), None, "start.x"),
    "start heading 1e4 rad": (_set(["start", "heading"], 1e4), None, "start.heading"),
    "traction beyond 30 m/s": (lambda d: d["section"][0].update(
        length=1e4, motion="traction", acceleration=0.1), 0, "acceleration"),
    "response time 1e-300": (_set(["robot"], {"driving": {"response_time": 1e-300}}), None,
                             "robot.driving.response_time"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scenarios_name_section_and_key(case):
    change, section, key = BAD[case]
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(_mutate(change), source="bad.toml")
    e = err.value
    assert (e.section, e.key) == (section, key), str(e)
    msg = str(e)
    assert msg.startswith("bad.toml: ") and f"'{key}'" in msg
    if section is not None:
        assert f"section {section} " in msg
    assert isinstance(e, InputError)


def test_first_offending_section_is_reported():
    data = _base()
    data["section"][2]["curvature"] = 0.4  # section 2: discontinuous
    data["section"][1]["speed"] = 0.9  # section 1: wrong running speed
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data)
    assert (err.value.section, err.value.key) == (1, "speed")


def test_file_errors(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("name = 'x'\n[[section]\nkind = 'line'\n")
    with pytest.raises(ScenarioError, match="malformed TOML") as err:
        load_scenario(bad)
    assert str(bad) in str(err.value)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    good = tmp_path / "ok.toml"
    good.write_text(S_CURVE.replace('name = "s-curve"\n', ""))
    assert load_scenario(good).name == "ok"  # the file stem
    with pytest.raises(ScenarioError, match="unknown example"):
        example_scenario("nope")


def test_invalid_run_raises_before_solving(robot, monkeypatch):
    """Parameters that make a curve too tight are refused before any configuration is solved."""
    def forbidden(*args, **kwargs):
        raise AssertionError("simulate must not be called")

    monkeypatch.setattr(trajectory_module, "simulate", forbidden)
    sc = example_scenario("s-curve")
    wide = robot.params.with_overrides({"chassis": {"track": 4.1}})
    for call in (lambda: sc.motion(wide), lambda: run_scenario(sc, params=wide)):
        with pytest.raises(ScenarioError) as err:
            call()
        assert (err.value.section, err.value.key) == (1, "curvature_end")
    with pytest.raises(ScenarioError):
        case_motion("D", wide)


def test_robot_overrides(solved):
    sc, tr = solved["braking-stop"]
    p = sc.parameters()
    assert p.pitch_gain == 0.04 and sc.motion().params.pitch_gain == 0.04
    # Steady braking on the last straight, after τ: θ₁ = −K_pitch·s̈ with the overridden gain.
    last = sc.sections[-1]
    on = (tr.t > last.t_start + p.response_time) & (tr.t <= last.t_end)
    assert on.sum() > 50
    np.testing.assert_allclose(tr.column("theta_1")[on], 0.04 * 0.0975, atol=1e-12)


# --------------------------------------------------------------------------------------------------
# Case D
# --------------------------------------------------------------------------------------------------


def test_case_d_definition(robot):
    spec = case_motion("D", robot.params)
    sc = spec.scenario
    assert spec.name == "D" and sc.name == "case-D" and sc is not None
    assert [s.kind for s in sc.sections] == ["line", "line", "clothoid", "arc", "clothoid", "arc",
                                             "clothoid", "line", "line"]
    assert [s.motion for s in sc.sections] == ["traction", "constant", "traction", "constant",
                                               "constant", "braking", "constant", "traction",
                                               "braking"]
    assert sc.modes == ("a.1.2.1", "a.1.2.2", "a.2.1", "a.2.2", "a.2.2", "a.2.3", "a.2.2",
                        "a.1.3.1", "a.1.3.3")
    assert spec.mode == "a.1.2.1, a.1.2.2, a.2.1, a.2.2, a.2.3, a.1.3.1, a.1.3.3"
    np.testing.assert_allclose([s.speed_end for s in sc.sections],
                               [0.6, 0.6, 0.8, 0.8, 0.8, 0.6, 0.6, 0.8, 0.2], atol=1e-15)
    assert sc.sections[0].speed_start == 0.0  # from rest
    curv = [s.curvature_end for s in sc.sections]
    assert max(curv) == 0.5 and min(curv) == -0.5  # curves of both signs
    assert spec.duration == pytest.approx(sc.duration) and sc.length == pytest.approx(11.9)
    assert spec.duration == pytest.approx(10 / 3 + 5 / 3 + 1 / 0.7 + 1.875 + 2.5 + 2.0 + 5 / 3
                                          + 1 / 0.7 + 4.0, abs=1e-12)
    assert spec.motion.path.length == sc.length and spec.motion.inputs.profile is sc.profile
    t = spec.times(0.01)
    assert t[-1] <= spec.duration < t[-1] + 0.01
    short = case_motion("D", robot.params, duration=5.0)
    assert short.duration == 5.0 and short.times(0.01)[-1] == pytest.approx(5.0)
    with pytest.raises(InputError, match="case D ends"):
        case_motion("D", robot.params, duration=30.0)
    with pytest.raises(InputError, match="case C only"):
        case_motion("D", robot.params, velocity=1.0)
    assert CASE_D_SCENARIO in example_scenarios()


def test_plan_view(robot):
    spec = case_motion("D", robot.params)
    pv = plan_view(spec.motion, spacing=0.05)
    assert len(pv.pieces) == 9
    assert pv.pieces[5].label == "5 arc, braking (a.2.3)"
    sc = spec.scenario
    for piece, sec in zip(pv.pieces, sc.sections, strict=True):
        assert (piece.kind, piece.motion, piece.mode) == (sec.kind, sec.motion, sec.mode)
        assert piece.t_start == pytest.approx(sec.t_start, abs=1e-12)
        assert piece.speed_end == pytest.approx(sec.speed_end, abs=1e-12)
        np.testing.assert_allclose(piece.xy[[0, -1]],
                                   sc.path.evaluate([sec.s_start, sec.s_end]).position, atol=1e-12)
        assert np.max(np.linalg.norm(np.diff(piece.xy, axis=0), axis=1)) <= 0.05 + 1e-12
    np.testing.assert_allclose(pv.joints[1:-1], [p.xy[0] for p in pv.pieces[1:]], atol=1e-12)
    xmin, xmax, _, ymax = pv.bounds()
    assert xmin == pytest.approx(0.0) and xmax > 9.0 and ymax > 3.0
    assert plan_view(sc).pieces[3].xy.shape == sc.plan_view().pieces[3].xy.shape
    # Polynomial inputs (case A): the path's sections, without times.
    a = plan_view(case_motion("A", robot.params).motion)
    assert len(a.pieces) == 1 and a.pieces[0].mode is None and a.pieces[0].label == "0 line"


# --------------------------------------------------------------------------------------------------
# Solved trajectories of every example and of case D
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FLAT)
def test_residuals_and_modes(solved, name):
    sc, tr = solved[name]
    assert np.max(tr.residual) <= 1e-10
    assert np.max(tr.velocity_residual) <= 1e-10 and np.max(tr.acceleration_residual) <= 1e-10
    for i in range(10, 18):
        np.testing.assert_allclose(tr.column(f"z_{i}"), 0.0, atol=1e-10)
    starts = np.array([s.t_start for s in sc.sections])
    near = np.min(np.abs(tr.t[:, None] - starts[None, 1:]), axis=1) < 1e-9 if starts.size > 1 else (
        np.zeros(tr.t.size, bool))
    expected = np.array([sc.sections[i].mode for i in tr.sections])
    assert np.all((tr.modes == expected) | near)
    assert set(tr.modes) == set(sc.modes)


def _excluded_times(motion):
    """Times near which the accelerations or the third derivatives of the positions jump.

    Breakpoints b (section joints in time: s̈ or κ' jump) and b + τ, where the jump leaves the roll
    and pitch window; and t0 + τ, where the steady history leaves it.
    """
    tau = motion.params.response_time
    b = np.concatenate([[motion.t0], motion.inputs.breakpoints()])
    return np.concatenate([b, b + tau])


@pytest.mark.parametrize("name", FLAT)
def test_csv_derivatives_match_finite_differences(solved, name):
    """Velocities and accelerations in the CSV against central differences of its positions.

    Central differences err by dt²/6·|x⃛(ξ)| (first) and dt²/12·|x⁗(ξ)| (second), ξ within one
    step. x⃛ and x⁗ are estimated from the solved accelerations by central differences at the three
    nodes of the stencil; the bound takes twice their maximum, plus the noise of the positions:
    round-off 64·ε·|x| and the Newton tolerance (‖Φ‖∞ ≤ 1e-13, positions to 10× that), divided by
    dt (resp. dt²/4). Samples whose stencils (±3 steps) contain a time where the acceleration or
    the third derivative jumps are left out (at most a few per joint).
    """
    sc, tr = solved[name]
    df = tr.to_csv_frame()
    t, dt = tr.t, tr.dt
    excl = _excluded_times(sc.motion())
    k = np.arange(3, t.size - 3)
    clean = k[np.min(np.abs(t[k][:, None] - excl[None, :]), axis=1) > 3.5 * dt]
    assert clean.size > 0.85 * k.size
    for i in range(1, NUM_POINTS + 1):
        for c in COORDINATES:
            x = df[f"{c}_{i}"].to_numpy()
            v = df[f"d{c}_{i}"].to_numpy()
            a = df[f"dd{c}_{i}"].to_numpy()
            jerk = np.zeros_like(a)
            snap = np.zeros_like(a)
            jerk[1:-1] = np.abs(a[2:] - a[:-2]) / (2 * dt)
            snap[1:-1] = np.abs(a[2:] - 2 * a[1:-1] + a[:-2]) / dt**2
            m3 = np.max([jerk[clean - 1], jerk[clean], jerk[clean + 1]], axis=0)
            m4 = np.max([snap[clean - 1], snap[clean], snap[clean + 1]], axis=0)
            noise = 64 * EPS * (np.abs(x[clean]) + 1.0) + 10 * NEWTON_TOL
            fd1 = (x[clean + 1] - x[clean - 1]) / (2 * dt)
            fd2 = (x[clean + 1] - 2 * x[clean] + x[clean - 1]) / dt**2
            err1 = np.abs(fd1 - v[clean])
            err2 = np.abs(fd2 - a[clean])
            tol1 = 2 * dt**2 / 6 * m3 + noise / dt
            tol2 = 2 * dt**2 / 12 * m4 + 4 * noise / dt**2
            assert np.all(err1 <= tol1), (name, f"d{c}_{i}", np.max(err1 - tol1))
            assert np.all(err2 <= tol2), (name, f"dd{c}_{i}", np.max(err2 - tol2))


@pytest.mark.parametrize("name", FLAT)
def test_continuity_across_section_boundaries(robot, solved, name):
    """Velocities are continuous at every joint; so are roll and pitch accelerations (C²).

    Solved at t_b ± ε: every velocity column may change by at most 2·(2ε)·max|acceleration|
    (+ 1e-9 for the solver tolerances); the chassis' pitch and roll accelerations by
    2·(2ε)·max|third derivative| (estimated by differences of the solved accelerations). Without
    the lag they would jump by K·Δs̈ (pitch angle), K_bal·ṡ³·Δκ' (roll rate).
    """
    sc, tr = solved[name]
    motion = sc.motion()
    eps = 1e-7
    amax = {f"d{c}_{i}": np.max(np.abs(tr.column(f"dd{c}_{i}")))
            for i in range(1, NUM_POINTS + 1) for c in COORDINATES}
    for sec in sc.sections[1:]:
        tb = sec.t_start
        pair = simulate(robot, motion, np.array([tb - eps, tb + eps]))
        for col, am in amax.items():
            jump = abs(pair.column(col)[1] - pair.column(col)[0])
            assert jump <= 2 * eps * 2 * am + 1e-9, (name, sec.index, col, jump)
        for col in ("ddtheta_1", "ddpsi_1"):
            j3 = np.max(np.abs(np.diff(tr.column(col)))) / tr.dt
            jump = abs(pair.column(col)[1] - pair.column(col)[0])
            assert jump <= 2 * eps * 2 * j3 + 1e-9, (name, sec.index, col, jump)


@pytest.mark.parametrize("name", FLAT)
def test_rod1_follows_the_path_after_removing_the_shift(robot, solved, name):
    """p₁ − h·R₁(φ₁, θ₁, ψ₁)·e_z lies on the requested path at s(t), to 1e-6 m (here ~1e-12)."""
    sc, tr = solved[name]
    p = sc.parameters()
    h = p.cm_height
    pts = tr.point(1)
    c = matrix_from_angles(pts[:, 3:], "zyx")[:, :, 2]
    G = pts[:, :3] - h * c
    s, _, _ = sc.profile.evaluate(tr.t)
    target = sc.path.evaluate(s).position
    assert np.max(np.linalg.norm(G[:, :2] - target, axis=1)) <= 1e-6
    np.testing.assert_allclose(G[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(pts[:, 3], sc.path.evaluate(s).heading, atol=1e-9)
    # The wheels drive it: s = R(θ6 + θ8)/2.
    R = p.wheel_radius
    np.testing.assert_allclose(R * (tr.column("theta_6") + tr.column("theta_8")) / 2, s,
                               atol=1e-9)
    # The shift itself: h in size, tilted by the roll and pitch.
    shift = pts[:, :3] - np.column_stack([target, np.zeros(s.size)])
    np.testing.assert_allclose(np.linalg.norm(shift, axis=1), h, atol=1e-9)
    np.testing.assert_allclose(shift[:, 2], h * np.cos(pts[:, 4]) * np.cos(pts[:, 5]), atol=1e-9)


def test_case_d_shift_roll_pitch_and_wheel_ratio(solved):
    """Case D: steady roll on the left arc, pitch under braking, differential drive on arcs."""
    sc, tr = solved["case-d"]
    p = sc.parameters()
    h, tau, a = p.cm_height, p.response_time, p.track
    s = sc.profile.evaluate(tr.t)[0]
    P = sc.path.evaluate(s)
    shift = tr.point(1)[:, :3] - np.column_stack([P.position, np.zeros(s.size)])
    lat = np.einsum("ij,ij->i", shift[:, :2], P.normal)
    lon = np.einsum("ij,ij->i", shift[:, :2], P.tangent)
    psi, theta = tr.column("psi_1"), tr.column("theta_1")
    arc = sc.sections[3]  # left arc R = 2 m at 0.8 m/s, after a traction clothoid
    on = (tr.t >= arc.t_start + tau) & (tr.t <= arc.t_end)
    np.testing.assert_allclose(psi[on], p.roll_gain * 0.8**2 * 0.5, atol=1e-12)
    np.testing.assert_allclose(theta[on], 0.0, atol=1e-12)
    np.testing.assert_allclose(lat[on], -h * np.sin(psi[on]), atol=1e-10)  # outwards (right)
    last = sc.sections[8]  # braking at 0.15 m/s² on a straight: nose down, CM forward
    on = (tr.t >= last.t_start + tau) & (tr.t <= last.t_end)
    np.testing.assert_allclose(theta[on], p.pitch_gain * 0.15, atol=1e-12)
    np.testing.assert_allclose(lon[on], h * np.sin(theta[on]), atol=1e-10)
    np.testing.assert_allclose(psi[on], 0.0, atol=1e-12)
    # Rear-wheel speeds on both arcs, also while braking (arc 5, right turn: wheel 6 inner).
    w6, w8 = tr.column("dtheta_6"), tr.column("dtheta_8")
    ratio = (1 - 0.5 * a / 2) / (1 + 0.5 * a / 2)
    for idx, inner, outer in ((3, w8, w6), (5, w6, w8)):
        sec = sc.sections[idx]
        on = (tr.t > sec.t_start) & (tr.t < sec.t_end)
        np.testing.assert_allclose(inner[on] / outer[on], ratio, atol=1e-10)
    # Starts from rest with the wheels still.
    assert tr.column("dtheta_6")[0] == pytest.approx(0.0, abs=1e-12)


def test_case_d_equals_the_shipped_scenario(robot, solved):
    sc, _ = solved["case-d"]
    spec = case_motion("D", robot.params)
    np.testing.assert_array_equal(spec.times(sc.dt), sc.times())
    for t in (0.0, 3.7, 11.2):
        np.testing.assert_array_equal(spec.motion.sample(t).position, sc.motion().sample(t).position)
    assert copy.deepcopy(sc.robot_overrides) == {}


def test_allowed_names():
    for name in ("a", "s-curve", "run_2.v1", "A" * 100, "0-start"):
        assert scenario_from_dict(_mutate(_set(["name"], name))).name == name
    with pytest.raises(ScenarioError, match="101 characters"):
        scenario_from_dict(_mutate(_set(["name"], "A" * 101)))


def test_file_stem_is_checked_as_a_name(tmp_path):
    path = tmp_path / "my run.toml"
    path.write_text(S_CURVE.replace('name = "s-curve"\n', ""))
    with pytest.raises(ScenarioError, match="' '") as err:
        load_scenario(path)
    assert err.value.key == "name"


def test_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + S_CURVE.encode())
    plain = tmp_path / "plain.toml"
    plain.write_text(S_CURVE)
    a, b = load_scenario(path), load_scenario(plain)
    assert a.name == "s-curve" and a.sections == b.sections and a.dt == b.dt


def test_dt_equal_to_the_duration_is_allowed():
    """One line of 1 m at 0.5 m/s lasts 2 s: dt = 2 s gives two samples, 0 and 2 s."""
    data = {"dt": 2.0, "section": [{"kind": "line", "length": 1.0, "speed": 0.5}]}
    np.testing.assert_allclose(scenario_from_dict(data).times(), [0.0, 2.0], atol=1e-15)
    with pytest.raises(ScenarioError, match="must not exceed the duration") as err:
        scenario_from_dict({**data, "dt": 2.0 + 1e-9})
    assert err.value.key == "dt"


def test_run_size_limit_is_checked_with_the_numbers(monkeypatch):
    """1 m at 0.5 m/s, dt = 0.01 s: 201 configurations."""
    sc = scenario_from_dict({"section": [{"kind": "line", "length": 1.0, "speed": 0.5}]},
                            source="one.toml")
    assert sc.times(max_configurations=201).size == 201
    with pytest.raises(InputError, match=r"2\.010e\+02 configurations exceed the limit of "
                                         r"2\.000e\+02") as err:
        sc.times(max_configurations=200)
    assert "one.toml: duration/dt (2 s / 0.01 s)" in str(err.value)

    def forbidden(*args, **kwargs):
        raise AssertionError("simulate must not be called")

    monkeypatch.setattr(trajectory_module, "simulate", forbidden)
    with pytest.raises(InputError, match="exceed the limit"):
        run_scenario(sc, max_configurations=200)


def test_plan_view_of_a_long_section_is_bounded():
    """A 100 km line at 1 cm spacing would be 10⁷ points; a piece holds at most 20 001."""
    from robotnik_pin.motion.scenario import MAX_PLAN_POINTS

    sc = scenario_from_dict({"dt": 10.0, "section": [{"kind": "line", "length": 1e5,
                                                      "speed": 20.0}]})
    xy = sc.plan_view().xy
    assert len(xy) == MAX_PLAN_POINTS
    np.testing.assert_allclose(xy[[0, -1]], [[0.0, 0.0], [1e5, 0.0]], atol=1e-9)


def test_speed_profile_refuses_a_speed_whose_square_underflows():
    """Found by the fuzz test: v = 5e-324 m/s gives v² = 0, once a ZeroDivisionError."""
    from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment

    assert 5e-324 * 5e-324 == 0.0
    with pytest.raises(ScenarioError, match="too small") as err:
        SpeedProfile([SpeedSegment(1.0)], 5e-324)
    assert (err.value.section, err.value.key) == (0, "speed")
