"""The paper's worked examples, cases A, B, C and D, on flat horizontal ground.

- A: straight line at constant velocity, θ6 = θ8 = K·t with K = 6 rad/s (mode a.1.2.2).
- B: straight line with constant acceleration, θ6 = θ8 = K·t² with K = 0.14 rad/s² (mode a.1.2.1).
- C: circular curve at constant velocity (mode a.2.2). The paper writes
  θ6 = (V − V·a/(2R_c))·t, θ8 = (V + V·a/(2R_c))·t with V a *wheel angular speed*; here the speed
  is the chassis' linear speed v (m/s), V = v/R, so θ̇6 = (v/R)(1 − a/(2R_c)). Wheel 6 (rear-right)
  is the inner wheel: the robot turns right (clockwise), yaw negative, as in eqs. (13)–(18).
  Defaults: R_c = 2 m and the mean wheel speed of case A, v = 6·R.
- D: generic driving (Fig. 15): the shipped scenario ``data/scenarios/case-d.toml`` — straight lines
  and curves of both signs (R = 2 m) joined by clothoids, with traction, constant-velocity and braking
  sections, from rest to 0.8 m/s and down to 0.2 m/s, 11.9 m in 19.9 s (docs/cases.md). The wheel
  inputs follow from the path and the speed profile (:class:`~robotnik_pin.motion.profiles.PathInputs`); the
  driving mode changes per section.

Cases A–C run 10 s at dt = 0.01 s by default; case D runs until the end of its path (its
``duration`` argument may only shorten it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robotnik_pin.exceptions import InputError, ModeError
from robotnik_pin.motion.modes import PathMotion, PolynomialInputs
from robotnik_pin.motion.paths import Arc, Line
from robotnik_pin.motion.scenario import Scenario, example_scenario
from robotnik_pin.robot.parameters import RobotParameters
from robotnik_pin.util.validation import (
    beyond_curvature_limit,
    check_number,
    curvature_message,
    uniform_times,
)

__all__ = ["CASES", "CASE_D_SCENARIO", "CaseSpec", "case_motion"]

CASES = ("A", "B", "C", "D")
#: Name of the shipped scenario that defines case D (``data/scenarios/case-d.toml``).
CASE_D_SCENARIO = "case-d"
K_A = 6.0  # rad/s
K_B = 0.14  # rad/s²
DEFAULT_RADIUS = 2.0  # m
DEFAULT_DURATION = 10.0  # s
DEFAULT_DT = 0.01  # s
#: Case C's chassis speed v: a ground robot of this kind drives at most 30 m/s (108 km/h), and at
#: least 1 mm/s.
VELOCITY_RANGE = (1.0e-3, 30.0)  # m/s
#: Case C's curve radius R_c: above a/2 (the inner wheel must roll forwards), at most 10 km.
MAX_RADIUS = 1.0e4  # m
#: Longest simulated time of cases A–C (s): 11.6 days; the run size limit usually bites first.
MAX_DURATION = 1.0e6


@dataclass(frozen=True)
class CaseSpec:
    """A paper case ready to simulate.

    Attributes:
        name: ``"A"``, ``"B"``, ``"C"`` or ``"D"``.
        motion: The driving-mode closure.
        mode: The declared mode code (A–C); for case D the codes of its sections, in order of
            first appearance, joined by ``", "``.
        title: Human-readable title.
        duration: Simulated time (s).
        scenario: The scenario behind case D (sections, speeds, plan view), else ``None``.
    """

    name: str
    motion: PathMotion
    mode: str
    title: str
    duration: float = DEFAULT_DURATION
    scenario: Scenario | None = None

    def times(self, dt: float = DEFAULT_DT, *, max_configurations: int | None = None) -> np.ndarray:
        """Times 0, dt, … up to the last multiple of dt not after :attr:`duration` (s).

        The grid is :func:`~robotnik_pin.util.validation.uniform_times` with the floor end rule.

        Raises:
            InputError: ``dt`` not a positive finite number, larger than the duration, or more
                configurations than ``max_configurations`` (:mod:`robotnik_pin.util.limits`).
        """
        dt = _finite_positive(dt, "dt")
        if dt > self.duration:
            raise InputError(f"must not exceed the duration {self.duration:.6g} s", name="dt")
        return uniform_times(0.0, self.duration, dt, end="floor",
                             error=lambda m: InputError(m, name="dt"),
                             max_configurations=max_configurations)


def _finite_positive(value: float, name: str) -> float:
    return check_number(value, lambda m: InputError(m, name=name), positive=True)


def case_motion(
    case: str,
    params: RobotParameters,
    *,
    duration: float | None = None,
    velocity: float | None = None,
    radius: float | None = None,
) -> CaseSpec:
    """Build case A, B, C or D.

    Args:
        case: ``"A"``, ``"B"``, ``"C"`` or ``"D"`` (case-insensitive).
        params: Robot parameters.
        duration: Simulated time (s). Cases A–C: default 10 s, sizes the path. Case D: default
            (``None``) the whole path, 19.9 s; a shorter duration truncates it.
        velocity: Case C only: chassis speed v (m/s), in :data:`VELOCITY_RANGE`; default 6·R
            (case A's wheel speed).
        radius: Case C only: curve radius R_c (m) of the path of G, in (a/2, :data:`MAX_RADIUS`];
            default 2 m.

    Raises:
        InputError: unknown case, a bad number or one outside its range (duration up to
            :data:`MAX_DURATION`), or a case D duration beyond its end;
        ModeError: R_c ≤ a/2; ScenarioError: case D's curves too tight for ``params``.
    """
    key = str(case).upper()
    if key not in CASES:
        raise InputError(f"unknown case {case!r}; choose one of {', '.join(CASES)}", name="case")
    if duration is not None:
        duration = _finite_positive(duration, "duration")
        if duration > MAX_DURATION:
            raise InputError(f"{duration:.6g} s exceeds the longest run of a case, "
                             f"{MAX_DURATION:g} s", name="duration")
    if key != "C" and (velocity is not None or radius is not None):
        raise InputError("--velocity and --radius apply to case C only", name="case")
    if key == "D":
        return _case_d(params, duration)
    duration = DEFAULT_DURATION if duration is None else duration
    R = params.wheel_radius
    if key == "A":
        inputs = PolynomialInputs([0.0, K_A], [0.0, K_A])
        length = R * K_A * duration + 1.0
        return CaseSpec("A", PathMotion(params, Line(length=length), inputs, mode="a.1.2.2"),
                        "a.1.2.2", f"Case A: straight line, constant velocity (θ = {K_A:g}·t)",
                        duration)
    if key == "B":
        inputs = PolynomialInputs([0.0, 0.0, K_B], [0.0, 0.0, K_B])
        length = R * K_B * duration**2 + 1.0
        return CaseSpec("B", PathMotion(params, Line(length=length), inputs, mode="a.1.2.1"),
                        "a.1.2.1", f"Case B: straight line, constant acceleration "
                                   f"(θ = {K_B:g}·t²)", duration)
    v = _finite_positive(velocity, "velocity") if velocity is not None else K_A * R
    if not VELOCITY_RANGE[0] <= v <= VELOCITY_RANGE[1]:
        raise InputError(f"{v:.6g} m/s is outside the range [{VELOCITY_RANGE[0]:g}, "
                         f"{VELOCITY_RANGE[1]:g}] m/s of a robot of this kind", name="velocity")
    rc = _finite_positive(radius, "radius") if radius is not None else DEFAULT_RADIUS
    if rc > MAX_RADIUS:
        raise InputError(f"{rc:.6g} m is outside the range (a/2, {MAX_RADIUS:g}] m; drive a "
                         "straight line (case A) for larger radii", name="radius")
    a = params.track
    if beyond_curvature_limit(1.0 / rc, params.half_track):
        raise ModeError(curvature_message(1.0 / rc, params.half_track), mode="a.2.2")
    V = v / R  # the paper's V, a wheel angular speed (rad/s)
    inputs = PolynomialInputs([0.0, V - V * a / (2 * rc)], [0.0, V + V * a / (2 * rc)])
    path = Arc(length=v * duration + 1.0, curvature=-1.0 / rc)
    return CaseSpec("C", PathMotion(params, path, inputs, mode="a.2.2"), "a.2.2",
                    f"Case C: circular curve R_c = {rc:g} m, constant velocity v = {v:.4g} m/s",
                    duration)


def _case_d(params: RobotParameters, duration: float | None) -> CaseSpec:
    sc = example_scenario(CASE_D_SCENARIO)
    full = sc.duration
    if duration is None:
        duration = full
    elif duration > full * (1.0 + 1e-12):
        raise InputError(f"case D ends at {full:.6g} s (its path is {sc.length:.6g} m long); "
                         f"choose a duration up to that, or none", name="duration")
    modes = ", ".join(dict.fromkeys(sc.modes))
    title = (f"Case D: generic driving, {len(sc.sections)} sections (lines, arcs, clothoids), "
             f"{sc.length:.4g} m in {full:.4g} s")
    if duration < full * (1.0 - 1e-12):
        title += f"; its first {duration:.4g} s"
    return CaseSpec("D", sc.motion(params), modes, title, duration, sc)


def mode_example(code: str, params: RobotParameters) -> PathMotion:
    """A representative 2 s motion in a given driving mode (for the equation breakdown).

    Straight modes drive a line along X (1.2), along Y (1.1) or at 30° (1.3); curve modes a right
    arc of R_c = 2 m. The speed starts at 0.5 m/s and changes by ±0.1 m/s² under traction or
    braking.

    Raises:
        ModeError: unknown or unimplemented mode.
    """
    from robotnik_pin.motion.modes import DrivingMode
    from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment, drive

    mode = DrivingMode.parse(code)
    if not mode.implemented:
        raise ModeError(f"surface '{mode.surface}' is not implemented", mode=mode.code)
    acc = {"1": 0.1, "2": 0.0, "3": -0.1}[mode.motion]
    v0, duration = 0.5, 2.0
    length = v0 * duration + 0.5 * acc * duration**2
    profile = SpeedProfile([SpeedSegment(length, acc)], speed=v0)
    heading = {"1": math.pi / 2, "2": 0.0, "3": math.pi / 6}.get(mode.line or "", 0.0)
    path = (Line(length=length, heading=heading) if mode.straight
            else Arc(length=length, curvature=-1.0 / DEFAULT_RADIUS))
    return drive(params, path, profile, mode=mode.code)
