"""Every constraint Jacobian, Φ_t and γ against finite differences taken with pin.integrate."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robotnik_pin.core.constraints import ConstraintSet, standard_constraints
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.core.pinocchio_formulation import PinocchioFormulation
from robotnik_pin.core.pinocchio_formulation import initial_guess as _initial_guess
from robotnik_pin.core.solvers import newton
from robotnik_pin.paper.cases import case_motion

GROUPS = ("contact", "rolling", "chassis", "driver")


def _setup(robot, case, t):
    spec = case_motion(case, robot.params)
    cs = standard_constraints(robot, spec.motion.terrain)
    return spec.motion, cs, spec.motion.sample(t)


def _near_solution(robot, rng, sample):
    """A configuration near the solved one (chassis near its target, joints perturbed)."""
    q = robot.rest_configuration()
    q[:3] = sample.position + rng.normal(0, 0.01, 3)
    phi, theta, psi = sample.euler + rng.normal(0, 0.05, 3)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(psi, theta, phi)).coeffs()
    for c in robot.corners:
        q[c.rocker_q] = rng.uniform(-0.5, 0.5)
        q[c.wheel_q] = rng.uniform(-20, 20)
    return q


def _groups(cs):
    return {c.name: ConstraintSet([c]) for c in cs.constraints}


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_jacobians_against_finite_differences(robot, rng, case):
    _, cs, sample = _setup(robot, case, 3.7)
    kin = Kinematics(robot)
    h = 1e-6
    for group_name, group in {**_groups(cs), "all": cs}.items():
        for _ in range(10):
            q = _near_solution(robot, rng, sample)
            J = group.jacobian(kin.update(q), sample)
            J_fd = np.zeros_like(J)
            for j in range(robot.nv):
                dq = np.zeros(robot.nv)
                dq[j] = h
                fp = group.residual(kin.update(pin.integrate(robot.model, q, dq)), sample)
                fm = group.residual(kin.update(pin.integrate(robot.model, q, -dq)), sample)
                J_fd[:, j] = (fp - fm) / (2 * h)
            err = np.max(np.abs(J - J_fd))
            assert err <= 1e-7 * (1 + np.max(np.abs(J))), (group_name, err)


@pytest.mark.parametrize("case", ["B", "C"])
def test_phi_t_against_finite_differences(robot, rng, case):
    motion, cs, _ = _setup(robot, case, 4.2)
    kin = Kinematics(robot)
    h = 1e-5
    t = 4.2
    for _ in range(5):
        q = _near_solution(robot, rng, motion.sample(t))
        kin.update(q)
        ft = cs.phi_t(kin, motion.sample(t))
        fd = (cs.residual(kin, motion.sample(t + h)) - cs.residual(kin, motion.sample(t - h))) / (
            2 * h)
        np.testing.assert_allclose(ft, fd, atol=1e-8)
        assert np.max(np.abs(ft)) > 0.1  # the targets do move


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_gamma_against_finite_differences(robot, rng, case):
    """Along q(τ) = q ⊕ (vτ + ½aτ²), t + τ: d²Φ/dτ² at 0 equals Φ_q·a − γ."""
    motion, cs, _ = _setup(robot, case, 5.0)
    kin = Kinematics(robot)
    t = 5.0
    h = 1e-4
    for group_name, group in {**_groups(cs), "all": cs}.items():
        for _ in range(5):
            q = _near_solution(robot, rng, motion.sample(t))
            v = rng.normal(0, 1.0, robot.nv)
            a = rng.normal(0, 1.0, robot.nv)

            def phi(tau, q=q, v=v, a=a, group=group):
                qt = pin.integrate(robot.model, q, v * tau + 0.5 * a * tau * tau)
                return group.residual(kin.update(qt), motion.sample(t + tau))

            second = (phi(h) - 2 * phi(0.0) + phi(-h)) / h**2
            s = motion.sample(t)
            kin.update(q)
            J = group.jacobian(kin, s)
            kin.update_velocity(v)
            gamma = group.gamma(kin, s)
            err = np.max(np.abs(J @ a - gamma - second))
            assert err <= 1e-5 * (1 + np.max(np.abs(second))), (group_name, err)


def test_groups_and_counts(robot):
    _, cs, _ = _setup(robot, "A", 0.0)
    assert [c.name for c in cs.constraints] == list(GROUPS)
    assert cs.size == robot.nv == 14
    assert cs.row_names[:4] == ("contact_10", "contact_11", "contact_12", "contact_13")


def test_row_scales_are_the_magnitudes_subtracted(robot):
    """At t = 3000 s of case C (far from the origin in yaw and spin), against closed forms.

    Driver rows: |θ principal| + |θ*| ∈ [θ*, θ* + π] with θ* = K·t; rolling rows: the sum of the
    |q| of the four joints; chassis rows: |p₁| + |p*| and |e₁| + |e*|, here near 2|p*|, 2|e*|;
    contact rows on flat ground: |B_z| + |R·c| ≤ 2 R + small.
    """
    spec = case_motion("C", robot.params, duration=3010.0)
    sample = spec.motion.sample(3000.0)
    cs = standard_constraints(robot, spec.motion.terrain)
    kin = Kinematics(robot)
    form = PinocchioFormulation(robot, spec.motion.terrain, constraints=cs)
    q = newton(form, form.create_data(), _initial_guess(robot, sample), sample, tol=1e-13,
               raise_on_failure=True).q
    kin.update(q)
    sc = dict(zip(cs.row_names, cs.scale(kin, sample), strict=True))
    p = robot.params
    V = 6.0  # rad/s: v/R of case C's default speed
    for row, K in (("driver_6", V * (1 - p.track / 4.0)), ("driver_8", V * (1 + p.track / 4.0))):
        assert K * 3000.0 - 1e-9 <= sc[row] <= K * 3000.0 + np.pi + 1e-9
    for row, (front, rear) in (("rolling_7", (7, 6)), ("rolling_9", (9, 8))):
        joints = [robot.corner(w) for w in (front, rear)]
        expected = sum(abs(q[c.rocker_q]) + abs(q[c.wheel_q]) for c in joints)
        assert sc[row] == pytest.approx(expected, rel=1e-15)
    yaw = 6.0 * p.wheel_radius * 3000.0 / 2.0  # |φ*| = s/R_c
    assert yaw <= sc["chassis_phi"] <= yaw + np.pi
    for i, row in enumerate(("chassis_x", "chassis_y", "chassis_z")):
        assert sc[row] == pytest.approx(2 * abs(sample.position[i]), abs=1e-9)
    for row in ("contact_10", "contact_11", "contact_12", "contact_13"):
        assert p.wheel_radius <= sc[row] <= 2.1 * p.wheel_radius


def test_plane_gap_second_derivative_against_finite_differences(rng):
    """On a sloping plane, d²gap/dt² = g_B·B̈ + g_a·ä + second_order(Ḃ, ȧ) (the plane's shortcut:
    only the ȧᵀg_aa·ȧ term) matches a central second difference of the gap to 1e-6."""
    from robotnik_pin.terrain.planes import PlaneTerrain

    terrain = PlaneTerrain(normal=(0.1, -0.2, 1.0), point=(0.0, 0.0, 0.05))
    B0, B1, B2 = rng.normal(size=(3, 4, 3))
    w0, w1 = rng.normal(size=(2, 4, 3)) * 0.5

    def state(t):
        B = B0 + B1 * t + B2 * t * t
        raw = np.array([0.1, 1.0, 0.05]) + w0 * t + w1 * t * t  # axis a(t) = raw/|raw|
        return B, raw / np.linalg.norm(raw, axis=1, keepdims=True)

    t, h = 0.3, 1e-4
    B, a = state(t)
    geo = terrain.disc_contact(B, a, 0.1)
    assert geo.linear_in_centre
    gaps = [terrain.disc_contact(*state(t + d), 0.1).gap for d in (-h, 0.0, h)]
    fd2 = (gaps[0] - 2 * gaps[1] + gaps[2]) / h**2
    fd1 = [(state(t + h)[i] - state(t - h)[i]) / (2 * h) for i in (0, 1)]
    fdd = [(state(t + h)[i] - 2 * state(t)[i] + state(t - h)[i]) / h**2 for i in (0, 1)]
    analytic = (np.einsum("ki,ki->k", geo.g_B, fdd[0]) + np.einsum("ki,ki->k", geo.g_a, fdd[1])
                + geo.second_order(fd1[0], fd1[1]))
    assert np.max(np.abs(analytic - fd2)) <= 1e-6 * (1 + np.max(np.abs(fd2)))
    assert np.max(np.abs(geo.second_order(fd1[0], fd1[1]))) > 1e-3  # the term is not trivial
