"""Kinematics: its stacked arrays against Pinocchio's own getters, called directly."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robotnik_pin.core.constraints import ConstraintSet, standard_constraints
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.exceptions import InputError
from robotnik_pin.paper.cases import case_motion

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def case_d(robot):
    spec = case_motion("D", robot.params, duration=4.0)
    return spec, simulate(robot, spec.motion, time_grid(4.0, 0.05))


@pytest.mark.parametrize("all_points", [False, True])
def test_stacked_frames_equal_the_getters(robot, case_d, all_points):
    """H, J, V and A0 of every frame equal oMf, getFrameJacobian, getFrameVelocity and
    getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED) after the user's own kinematics calls at
    (q, v, 0): placements and Jacobians to the bit, velocities and drifts to 1e-13."""
    _, tr = case_d
    kin = Kinematics(robot, all_points=all_points)
    frames = robot.point_frames if all_points else (robot.chassis_frame,
                                                    *(c.wheel_frame for c in robot.corners))
    assert kin.frames == tuple(frames)
    m, d = robot.model, robot.model.createData()
    largest = 0.0
    for q, v in zip(tr.q[::4], tr.v[::4], strict=True):
        kin.update(q).update_velocity(v)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        pin.forwardKinematics(m, d, q, v, np.zeros(robot.nv))
        for i, f in enumerate(frames):
            assert kin.H[i].tobytes() == d.oMf[f].homogeneous.tobytes()
            assert kin.J[i].tobytes() == pin.getFrameJacobian(m, d, f, LWA).tobytes()
            np.testing.assert_allclose(kin.V[i], pin.getFrameVelocity(m, d, f, LWA).vector,
                                       rtol=0, atol=1e-13)
            acc = pin.getFrameClassicalAcceleration(m, d, f, LWA).vector
            np.testing.assert_allclose(kin.A0[i], acc, rtol=0, atol=1e-13)
        largest = max(largest, float(np.max(np.abs(kin.A0))))
    assert largest > 1e-3  # the case turns: the drifts compared are not zeros


def test_arrays_of_one_update_survive_the_next(robot, case_d):
    """Every update writes fresh arrays: what a caller took from configuration k is unchanged by
    the update at configuration k + 1."""
    _, tr = case_d
    kin = Kinematics(robot, all_points=True)
    kin.update(tr.q[0]).update_velocity(tr.v[0])
    kept = {name: getattr(kin, name) for name in ("H", "J", "B", "JB", "J1", "V", "A0", "Bdd0")}
    copies = {name: x.copy() for name, x in kept.items()}
    kin.update(tr.q[-1]).update_velocity(tr.v[-1])
    for name, x in kept.items():
        assert x.tobytes() == copies[name].tobytes(), name
        assert not np.array_equal(getattr(kin, name), x), name  # the run moved


def test_the_fused_standard_set_equals_its_groups(robot, rng, case_d):
    """The standard set assembles its rows in one pass; stacking the groups one by one (each a
    ConstraintSet of its own, the generic path) gives Φ, Φ_q, Φ_t, γ and the row scales to 1e-14, on both
    Kinematics layouts. (Both are checked against finite differences in test_constraints.)"""
    spec, tr = case_d
    cs = standard_constraints(robot, spec.motion.terrain)
    assert cs._fused is not None
    singles = [ConstraintSet([c]) for c in cs.constraints]
    assert all(s._fused is None for s in singles)
    for all_points in (False, True):
        kin = Kinematics(robot, all_points=all_points)
        for k in (1, 30, 70):
            sample = spec.motion.sample(float(tr.t[k]))
            q = pin.integrate(robot.model, tr.q[k], rng.normal(0, 0.01, robot.nv))
            kin.update(q).update_velocity(tr.v[k] + rng.normal(0, 0.1, robot.nv))
            for method in ("residual", "jacobian", "phi_t", "gamma", "scale"):
                fused = getattr(cs, method)(kin, sample)
                stacked = np.concatenate([getattr(g, method)(kin, sample) for g in singles])
                np.testing.assert_allclose(fused, stacked, rtol=0, atol=1e-14, err_msg=method)


def test_point_frames_out_of_order_are_refused(robot):
    class Reordered:
        def __getattr__(self, name):
            return getattr(robot, name)

        point_frames = tuple(reversed(robot.point_frames))

    with pytest.raises(InputError, match="point_frames"):
        Kinematics(Reordered(), all_points=True)  # type: ignore[arg-type]


def test_rocker_points_by_transport_equal_the_frame_getters(robot):
    """Points 2–5 (rocker CMs) transported from the chassis by rigid-body kinematics
    (rocker_point_kinematics) equal Pinocchio's frame placements, velocities and classical
    accelerations (LOCAL_WORLD_ALIGNED, after forwardKinematics(q, v, a)) at random q, v, a:
    positions and rotations to 1e-14, rates to 1e-13."""
    from robotnik_pin.core.points import (
        empty_point_kinematics,
        point_kinematics,
        rocker_point_kinematics,
    )
    from robotnik_pin.terrain.planes import FlatTerrain

    rng = np.random.default_rng(7)
    n = 20
    lo, hi = -np.ones(robot.nq), np.ones(robot.nq)
    Q = np.array([pin.randomConfiguration(robot.model, lo, hi) for _ in range(n)])
    Q[:, :3] = rng.normal(scale=5.0, size=(n, 3))
    V, A = rng.normal(size=(n, robot.nv)), rng.normal(size=(n, robot.nv))
    refs = [point_kinematics(robot, FlatTerrain(), q, v, a) for q, v, a in zip(Q, V, A,
                                                                              strict=True)]
    fields = ("position", "rotation", "velocity", "omega", "acceleration", "alpha")
    pk = empty_point_kinematics((n,))
    for f in fields:  # point 1 only, as the loop's table has it
        getattr(pk, f)[:, 0] = [getattr(r, f)[0] for r in refs]
    rocker_point_kinematics(robot, pk, Q, V, A)
    for f in fields:
        want = np.array([getattr(r, f)[1:5] for r in refs])
        assert np.abs(want).max() > 0.1, f  # not a comparison of zeros
        tol = 1e-14 * (1 + np.abs(Q[:, :3]).max()) if f in ("position", "rotation") else 1e-13
        np.testing.assert_allclose(getattr(pk, f)[:, 1:5], want, rtol=0, atol=tol, err_msg=f)
