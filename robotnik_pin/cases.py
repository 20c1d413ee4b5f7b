"""The paper's worked examples, cases A, B and C, on flat horizontal ground.

- A: straight line at constant velocity, θ6 = θ8 = K·t with K = 6 rad/s (mode a.1.2.2).
- B: straight line with constant acceleration, θ6 = θ8 = K·t² with K = 0.14 rad/s² (mode a.1.2.1).
- C: circular curve at constant velocity (mode a.2.2). The paper writes
  θ6 = (V − V·a/(2R_c))·t, θ8 = (V + V·a/(2R_c))·t with V a *wheel angular speed*; here the speed
  is the chassis' linear speed v (m/s), V = v/R, so θ̇6 = (v/R)(1 − a/(2R_c)). Wheel 6 (rear-right)
  is the inner wheel: the robot turns right (clockwise), yaw negative, as in eqs. (13)–(18).
  Defaults: R_c = 2 m and the mean wheel speed of case A, v = 6·R.

All cases run 10 s at dt = 0.01 s by default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .exceptions import InputError, ModeError
from .modes import PathMotion, PolynomialInputs
from .parameters import RobotParameters
from .paths import Arc, Line

__all__ = ["CASES", "CaseSpec", "case_motion"]

CASES = ("A", "B", "C")
K_A = 6.0  # rad/s
K_B = 0.14  # rad/s²
DEFAULT_RADIUS = 2.0  # m
DEFAULT_DURATION = 10.0  # s
DEFAULT_DT = 0.01  # s


@dataclass(frozen=True)
class CaseSpec:
    """A paper case ready to simulate: its motion, its declared mode and a title."""

    name: str
    motion: PathMotion
    mode: str
    title: str


def _finite_positive(value: float, name: str) -> float:
    if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise InputError(f"must be a positive finite number, got {value!r}", name=name)
    return float(value)


def case_motion(
    case: str,
    params: RobotParameters,
    *,
    duration: float = DEFAULT_DURATION,
    velocity: float | None = None,
    radius: float | None = None,
) -> CaseSpec:
    """Build case A, B or C.

    Args:
        case: ``"A"``, ``"B"`` or ``"C"`` (case-insensitive).
        params: Robot parameters.
        duration: Simulated time (s); sizes the path.
        velocity: Case C only: chassis speed v (m/s); default 6·R (case A's wheel speed).
        radius: Case C only: curve radius R_c (m) of the path of G; default 2 m.

    Raises:
        InputError: unknown case, or a bad number; ModeError: R_c ≤ a/2.
    """
    key = str(case).upper()
    if key not in CASES:
        raise InputError(f"unknown case {case!r}; choose one of {', '.join(CASES)}", name="case")
    duration = _finite_positive(duration, "duration")
    if key != "C" and (velocity is not None or radius is not None):
        raise InputError("--velocity and --radius apply to case C only", name="case")
    R = params.wheel_radius
    if key == "A":
        inputs = PolynomialInputs([0.0, K_A], [0.0, K_A])
        length = R * K_A * duration + 1.0
        return CaseSpec("A", PathMotion(params, Line(length=length), inputs, mode="a.1.2.2"),
                        "a.1.2.2", f"Case A: straight line, constant velocity (θ = {K_A:g}·t)")
    if key == "B":
        inputs = PolynomialInputs([0.0, 0.0, K_B], [0.0, 0.0, K_B])
        length = R * K_B * duration**2 + 1.0
        return CaseSpec("B", PathMotion(params, Line(length=length), inputs, mode="a.1.2.1"),
                        "a.1.2.1", f"Case B: straight line, constant acceleration "
                                   f"(θ = {K_B:g}·t²)")
    v = _finite_positive(velocity, "velocity") if velocity is not None else K_A * R
    rc = _finite_positive(radius, "radius") if radius is not None else DEFAULT_RADIUS
    a = params.track
    if rc <= a / 2:
        raise ModeError(f"curve radius R_c = {rc:g} m must exceed a/2 = {a / 2:g} m (the inner "
                        f"wheel would stop or turn backwards)", mode="a.2.2")
    V = v / R  # the paper's V, a wheel angular speed (rad/s)
    inputs = PolynomialInputs([0.0, V - V * a / (2 * rc)], [0.0, V + V * a / (2 * rc)])
    path = Arc(length=v * duration + 1.0, curvature=-1.0 / rc)
    return CaseSpec("C", PathMotion(params, path, inputs, mode="a.2.2"), "a.2.2",
                    f"Case C: circular curve R_c = {rc:g} m, constant velocity v = {v:.4g} m/s")
