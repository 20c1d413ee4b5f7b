"""Solver results and failures: singular Jacobian, non-convergence, a wheel off the ground."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

from robotnik_pin.core.constraints import standard_constraints
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.core.pinocchio_formulation import PinocchioFormulation
from robotnik_pin.core.pinocchio_formulation import initial_guess as _initial_guess
from robotnik_pin.core.solvers import ROUNDOFF, newton, solve_rates
from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.exceptions import (
    ConvergenceError,
    GroundReachError,
    RobotnikError,
    SingularJacobianError,
)
from robotnik_pin.motion.modes import PathMotion, PolynomialInputs
from robotnik_pin.motion.paths import Line
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import PaperFormulation
from robotnik_pin.robot.model import robot_from_parameters
from robotnik_pin.util.rotations import matrix_from_angles

EPS = np.finfo(float).eps


def _newton(kin, cs, sample, q0, **options):
    """The one Newton on the Pinocchio formulation of the set ``cs`` (its terrain from the
    contact rows)."""
    terrain = next(c.terrain for c in cs.constraints if hasattr(c, "terrain"))
    form = PinocchioFormulation(kin.robot, terrain, constraints=cs)
    return newton(form, form.create_data(), q0, sample, **options)


def _problem(robot, case="C", t=1.0):
    spec = case_motion(case, robot.params)
    return Kinematics(robot), standard_constraints(robot, spec.motion.terrain), spec.motion.sample(t)


def test_newton_converges_quadratically(robot):
    kin, cs, sample = _problem(robot)
    q0 = _initial_guess(robot, sample)
    res = _newton(kin, cs, sample, q0)
    assert res.converged and res.residual_norm <= 1e-12
    h = res.history
    assert len(h) >= 4
    ratios = [h[i + 1] / h[i] ** 2 for i in range(len(h) - 1) if h[i + 1] > 1e-14]
    assert max(ratios) < 10.0, h  # e_{k+1} ≤ C·e_k²


def test_result_reports_failure_without_raising(robot):
    kin, cs, sample = _problem(robot)
    q0 = _initial_guess(robot, sample)
    res = _newton(kin, cs, sample, q0, max_iterations=1)
    assert not res.converged and res.iterations == 1 and res.rows
    with pytest.raises(ConvergenceError) as err:
        _newton(kin, cs, sample, q0, max_iterations=1, raise_on_failure=True)
    assert err.value.q is not None and err.value.history and "t = 1" in str(err.value)


def test_singular_jacobian_is_reported_with_rows(robot):
    """Rocker 2 vertical (B under C): its wheel's contact row loses its only column."""
    kin, cs, sample = _problem(robot)
    q = _initial_guess(robot, sample)
    c = robot.corner(6)
    q[c.rocker_q] = robot.params.rocker_rest_angle - np.pi / 2
    with pytest.raises(SingularJacobianError) as err:
        _newton(kin, cs, sample, q, raise_on_failure=True)
    assert "contact_10" in err.value.rows
    assert isinstance(err.value, RobotnikError)


def _rodrigues_scan(pf: PaperFormulation, t: float, samples: int = 721) -> list[int]:
    """Independent truth for the diagnosis: each rocker turned over its range by Rodrigues'
    formula about its own axis in the paper formulation's geometry (points C, B and the axes read
    from the model at rest), the lowest tyre point's height computed in closed form."""
    sm = pf.sample(t)
    R1 = matrix_from_angles(sm.euler, "zyx")
    n = pf.normal
    out = []
    for k in range(4):
        C = sm.position + R1 @ pf._cC1[k]
        lo_k, hi_k = pf.rocker_limits[k]
        beta = np.linspace(lo_k, hi_k, samples)
        kr = pf._kCr[k]
        K = np.array([[0.0, -kr[2], kr[1]], [kr[2], 0.0, -kr[0]], [-kr[1], kr[0], 0.0]])
        rot = (np.eye(3) + np.sin(beta)[:, None, None] * K
               + (1 - np.cos(beta))[:, None, None] * (K @ K))
        Rr = R1 @ pf._R1r0[k] @ rot
        B = C + Rr @ (pf._bBr[k] - pf._cCr[k])
        a = (Rr @ pf._Rrw0[k]) @ pf._kBw[k]
        gap = B @ n - pf.ground_height - pf.radius * np.sqrt(1 - (a @ n) ** 2)
        if gap.min() > 0 or gap.max() < 0:
            out.append(6 + k)
    return out


def test_wheel_that_cannot_reach_the_ground(robot):
    """A huge roll gain leans the chassis so far that the inner rockers cannot reach.

    The wheels named are those the paper formulation's own scan (Rodrigues rotations of its own
    geometry) finds unreachable, and the error names their contact rows.
    """
    p = robot.params.with_overrides({"driving": {"roll_gain": 3.0}})
    r = robot_from_parameters(p)
    spec = case_motion("C", p)
    with pytest.raises(GroundReachError, match="cannot reach the ground") as err:
        simulate(r, spec.motion, time_grid(0.1, 0.01))
    named = re.match(r"t = 0 s: wheel\(s\) ([\d, ]+) cannot", str(err.value))
    assert named, str(err.value)
    wheels = [int(w) for w in named.group(1).split(", ")]
    assert wheels == _rodrigues_scan(PaperFormulation(r, spec.motion), 0.0) and wheels
    assert list(PaperFormulation(r, spec.motion).unreachable_wheels(0.0)) == wheels
    contact = {6: "contact_10", 7: "contact_11", 8: "contact_12", 9: "contact_13"}
    assert [contact[w] for w in wheels] == err.value.rows[:len(wheels)]
    assert "round-off" not in str(err.value)


def test_chassis_above_reach_is_a_ground_reach_error(robot):
    """The mode's CM 0.5 m up (the robot's rest height is far lower): no tyre touches."""
    params = robot.params.with_overrides({"chassis": {"cm_height": 0.5, "height": 0.4}})
    motion = PathMotion(params, Line(length=5.0), PolynomialInputs([0, 6], [0, 6]),
                        mode="a.1.2.2")
    with pytest.raises(GroundReachError, match=r"wheel\(s\) 6, 7, 8, 9 cannot reach") as err:
        simulate(robot, motion, time_grid(0.05, 0.01))
    assert "above the ground" in str(err.value)


def _case_sample(robot, case, t, duration=200.0):
    spec = case_motion(case, robot.params, duration=duration)
    return (Kinematics(robot), standard_constraints(robot, spec.motion.terrain),
            spec.motion.sample(t))


@pytest.mark.parametrize(("case", "t"), [("A", 177.5), ("B", 87.3)])
def test_roundoff_stall_is_a_convergence_error(robot, case, t):
    """The issue's failures: θ ≈ 1065 rad, where one ulp (2.3e-13) exceeds tol = 1e-13.

    With the absolute test alone (roundoff = 0) Newton stalls on the driver rows: a
    ConvergenceError that says round-off, never a GroundReachError (case B used to blame wheel 8).
    With the row scales (the default) the same solve converges.
    """
    kin, cs, sample = _case_sample(robot, case, t)
    q0 = _initial_guess(robot, sample)
    with pytest.raises(ConvergenceError) as err:
        _newton(kin, cs, sample, q0, tol=1e-13, roundoff=0.0, raise_on_failure=True)
    assert not isinstance(err.value, GroundReachError)
    msg = str(err.value)
    assert "stalled at the round-off level of rows" in msg and "cannot reach" not in msg
    assert set(err.value.rows) == {"driver_6", "driver_8"}, msg
    theta = sample.wheel_angles[0]
    assert 1000.0 < theta < 1100.0 and np.spacing(theta) > 1e-13  # the premise
    res = _newton(kin, cs, sample, q0, tol=1e-13, raise_on_failure=True)
    assert res.converged
    # the driver rows' tolerance: tol + c·ε·(|θ principal| + |θ*|) ≤ tol + c·ε·(π + θ*)
    driver = np.abs(res_phi(kin, cs, sample, res.q)[-2:])
    assert np.all(driver <= 1e-13 + ROUNDOFF * EPS * (np.pi + theta))


def res_phi(kin, cs, sample, q):
    kin.update(q)
    return cs.residual(kin, sample)


def test_tolerance_below_roundoff_names_the_rows(robot):
    """tol = 1e-17 with no scale term: far below what double resolves at θ ≈ 1065 rad."""
    kin, cs, sample = _case_sample(robot, "A", 177.5)
    q0 = _initial_guess(robot, sample)
    res = _newton(kin, cs, sample, q0, tol=1e-17, roundoff=0.0)
    assert not res.converged and "round-off" in res.message
    assert res.rows and all(r in cs.row_names for r in res.rows)
    for r in res.rows:
        assert r in res.message
    # the row scales keep even tol = 1e-17 meaningful: it converges to a few ulps of each row
    assert _newton(kin, cs, sample, q0, tol=1e-17).converged


def test_newton_quadratic_far_from_the_origin(robot):
    """At t = 3000 s on case C's circle (θ8 ≈ 20 000 rad, yaw ≈ −990 rad): e_{k+1} ≤ C·e_k²."""
    kin, cs, sample = _case_sample(robot, "C", 3000.0, duration=3010.0)
    assert sample.wheel_angles[1] > 2e4 and sample.euler[0] < -980.0
    res = _newton(kin, cs, sample, _initial_guess(robot, sample), tol=1e-13,
                         raise_on_failure=True)
    h = res.history
    print("‖Φ‖∞ per iteration:", " → ".join(f"{x:.2e}" for x in h))
    steps = [(h[i], h[i + 1]) for i in range(len(h) - 1) if h[i + 1] > 1e-11]
    assert len(h) >= 3 and len(steps) >= 1
    for ek, ek1 in steps:
        assert ek1 <= 10.0 * ek * ek, h


def test_nan_configuration_is_a_convergence_error(robot):
    kin, cs, sample = _problem(robot)
    q = _initial_guess(robot, sample)
    q[9] = np.nan  # a joint: the free-flyer of a guess is set to the mode's chassis pose
    with pytest.raises(ConvergenceError, match="not finite"):
        _newton(kin, cs, sample, q, raise_on_failure=True)


def test_integrate_keeps_the_quaternion_normalised(robot, solved_cases):
    _, tr = solved_cases["C"]
    np.testing.assert_allclose(np.linalg.norm(tr.q[:, 3:7], axis=1), 1.0, atol=1e-14)
    assert pin.isNormalized(robot.model, tr.q[-1])


def test_linear_results_report_convergence(robot):
    from robotnik_pin.core.solvers import LinearResult, linear_converged

    _, _, sample = _problem(robot)
    form = PinocchioFormulation(robot, case_motion("C", robot.params).motion.terrain)
    data = form.create_data()
    pos = newton(form, data, _initial_guess(robot, sample), sample)
    vel, acc = solve_rates(form, data, sample)
    for res in (pos, vel, acc):
        assert res.converged and res.iterations >= 0 and res.residual_norm <= 1e-12
    assert pos.value is pos.q and vel.value is vel.v and acc.value is acc.a
    assert type(vel) is type(acc) is LinearResult  # one result type for the linear solves
    assert not linear_converged(float("nan"), np.ones(3))
    assert not linear_converged(1e-6, np.ones(3))
    assert linear_converged(1e-12, np.ones(3))


def test_one_lu_serves_velocity_and_acceleration(robot, monkeypatch):
    """One factorisation per configuration: v and a satisfy Φ_q·v = −Φ_t and Φ_q·a = γ to
    round-off and agree with independent dense solves of the same systems to 1e-12."""
    kin, cs, sample = _problem(robot)
    form = PinocchioFormulation(robot, case_motion("C", robot.params).motion.terrain)
    data = form.create_data()
    q = newton(form, data, _initial_guess(robot, sample), sample).q
    J = data.jacobian.copy()
    calls = []
    factor = form.factor

    def counted(*args, **kwargs):
        calls.append(1)
        return factor(*args, **kwargs)

    monkeypatch.setattr(form, "factor", counted)
    vel, acc = solve_rates(form, data, sample)
    assert len(calls) == 1
    kin.update(q)
    rhs_v = -cs.phi_t(kin, sample)
    assert np.max(np.abs(J @ vel.v - rhs_v)) <= 1e-12 * (1 + np.max(np.abs(rhs_v)))
    assert np.allclose(vel.v, np.linalg.lstsq(J, rhs_v, rcond=None)[0], rtol=0, atol=1e-12)
    kin.update_velocity(vel.v)
    rhs_a = cs.gamma(kin, sample)
    assert np.max(np.abs(J @ acc.a - rhs_a)) <= 1e-12 * (1 + np.max(np.abs(rhs_a)))
    assert np.allclose(acc.a, np.linalg.lstsq(J, rhs_a, rcond=None)[0], rtol=0, atol=1e-12)


def test_singular_matrix_has_no_lu_factors(robot):
    """An exact zero pivot gives no factors; a near-singular matrix a reciprocal condition
    below 1e-12 (getcon), against the closed form 1/cond₁ of a diagonal matrix."""
    from robotnik_pin.core.formulation import FormulationData

    form = PinocchioFormulation(robot, case_motion("C", robot.params).motion.terrain)
    data = FormulationData(4, 4)
    J = np.eye(4)
    J[2] = J[1]  # two equal rows: an exact zero pivot
    data.jacobian = J
    assert form.factor(data) == (None, 0.0)
    data.jacobian = np.diag([1.0, 2.0, 1e-14, 4.0])
    factors, rcond = form.factor(data)  # pivots spread by 4e14: checked without being asked
    assert factors is not None and rcond == pytest.approx(1e-14 / 4.0, rel=1e-12)
    data.jacobian = np.diag([1.0, 2.0, 3.0, 4.0])
    assert form.factor(data)[1] == 1.0 and form.factor(data, check=True)[1] == pytest.approx(0.25)
