"""Solver results and failures: singular Jacobian, non-convergence, a wheel off the ground."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robotnik_pin.cases import case_motion
from robotnik_pin.constraints import standard_constraints
from robotnik_pin.exceptions import (
    ConvergenceError,
    GroundReachError,
    RobotnikError,
    SingularJacobianError,
)
from robotnik_pin.kinematics import Kinematics
from robotnik_pin.model import robot_from_parameters
from robotnik_pin.solvers import solve_position
from robotnik_pin.trajectory import _initial_guess, simulate, time_grid


def _problem(robot, case="C", t=1.0):
    spec = case_motion(case, robot.params)
    return Kinematics(robot), standard_constraints(robot, spec.motion.terrain), spec.motion.sample(t)


def test_newton_converges_quadratically(robot):
    kin, cs, sample = _problem(robot)
    q0 = _initial_guess(robot, sample)
    res = solve_position(kin, cs, sample, q0)
    assert res.converged and res.residual_norm <= 1e-12
    h = res.history
    assert len(h) >= 4
    ratios = [h[i + 1] / h[i] ** 2 for i in range(len(h) - 1) if h[i + 1] > 1e-14]
    assert max(ratios) < 10.0, h  # e_{k+1} ≤ C·e_k²


def test_result_reports_failure_without_raising(robot):
    kin, cs, sample = _problem(robot)
    q0 = _initial_guess(robot, sample)
    res = solve_position(kin, cs, sample, q0, max_iterations=1)
    assert not res.converged and res.iterations == 1 and res.rows
    with pytest.raises(ConvergenceError) as err:
        solve_position(kin, cs, sample, q0, max_iterations=1, raise_on_failure=True)
    assert err.value.q is not None and err.value.history and "t = 1" in str(err.value)


def test_singular_jacobian_is_reported_with_rows(robot):
    """Rocker 2 vertical (B under C): its wheel's contact row loses its only column."""
    kin, cs, sample = _problem(robot)
    q = _initial_guess(robot, sample)
    c = robot.corner(6)
    q[c.rocker_q] = robot.params.rocker_rest_angle - np.pi / 2
    with pytest.raises(SingularJacobianError) as err:
        solve_position(kin, cs, sample, q, raise_on_failure=True)
    assert "contact_10" in err.value.rows
    assert isinstance(err.value, RobotnikError)


def test_wheel_that_cannot_reach_the_ground(robot):
    """A huge roll gain leans the chassis so far that the inner rockers cannot reach."""
    p = robot.params.with_overrides({"driving": {"roll_gain": 3.0}})
    r = robot_from_parameters(p)
    spec = case_motion("C", p)
    with pytest.raises(GroundReachError, match="ground") as err:
        simulate(r, spec.motion, time_grid(0.1, 0.01))
    assert err.value.rows


def test_nan_configuration_is_a_convergence_error(robot):
    kin, cs, sample = _problem(robot)
    q = _initial_guess(robot, sample)
    q[0] = np.nan
    with pytest.raises(ConvergenceError, match="not finite"):
        solve_position(kin, cs, sample, q, raise_on_failure=True)


def test_integrate_keeps_the_quaternion_normalised(robot, solved_cases):
    _, tr = solved_cases["C"]
    np.testing.assert_allclose(np.linalg.norm(tr.q[:, 3:7], axis=1), 1.0, atol=1e-14)
    assert pin.isNormalized(robot.model, tr.q[-1])


def test_linear_results_report_convergence(robot):
    from robotnik_pin.solvers import solve_acceleration, solve_velocity

    kin, cs, sample = _problem(robot)
    pos = solve_position(kin, cs, sample, _initial_guess(robot, sample))
    vel = solve_velocity(kin, cs, sample, pos.jacobian)
    acc = solve_acceleration(kin, cs, sample, pos.jacobian, vel.v)
    for res in (pos, vel, acc):
        assert res.converged and res.iterations >= 0 and res.residual_norm <= 1e-12
    assert pos.value is pos.q and vel.value is vel.v and acc.value is acc.a
    from robotnik_pin.solvers import linear_converged

    assert not linear_converged(float("nan"), np.ones(3))
    assert not linear_converged(1e-6, np.ones(3))
    assert linear_converged(1e-12, np.ones(3))
