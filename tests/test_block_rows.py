"""The batched standard rows (core.block_rows) against the single-configuration rows, and the
batched Jacobian against central finite differences of the batched residual.

The single-configuration ``ConstraintSet`` is the reference (its rows are checked against finite
differences in tests/test_constraints.py); the configurations are a solved case D perturbed off
the constraints, with velocities off the solution, so every row is non-zero.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robotnik_pin as rp
from robotnik_pin.core.block_rows import StandardBlockRows
from robotnik_pin.core.constraints import standard_constraints
from robotnik_pin.core.kinematics import BlockKinematics, Kinematics


@pytest.fixture(scope="module")
def block(robot):
    spec = rp.case_motion("D", robot.params)
    tr = rp.simulate(robot, spec.motion, spec.times(0.05))
    idx = np.arange(3, tr.t.size, 7)[:16]
    rng = np.random.default_rng(0)
    Q = np.array([pin.integrate(robot.model, q, rng.normal(scale=0.05, size=robot.nv))
                  for q in tr.q[idx]])
    V = tr.v[idx] + rng.normal(scale=0.1, size=(idx.size, robot.nv))
    grid = spec.motion.sample_grid(tr.t[idx])
    cs = standard_constraints(robot, spec.motion.terrain)
    bk = BlockKinematics(robot, idx.size)
    rows = list(range(idx.size))
    bk.update(Q, rows)
    bk.update_velocity(Q, V, rows)
    return cs, StandardBlockRows(cs), bk, Q, V, grid


def test_block_kinematics_equal_pinocchio_getters(robot):
    """The transported frame Jacobians and drift accelerations of BlockKinematics (data.J and
    data.dJ; docs/kinematics.md, "Block kinematics") equal Pinocchio's own getters,
    getFrameJacobian and getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED), at random
    configurations and velocities of every joint, for the springs closure's 13 frames and the
    default five, written into rows in a scrambled order (1e-13)."""
    from robotnik_pin.core.statics import spring_frames

    m, d = robot.model, robot.data
    rng = np.random.default_rng(11)
    Q = np.array([pin.randomConfiguration(m, -0.6 * np.ones(m.nq), 0.6 * np.ones(m.nq))
                  for _ in range(5)])
    V = rng.normal(scale=0.8, size=(5, robot.nv))
    rows = [4, 0, 6, 2, 1]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for frames in (None, spring_frames(robot)):
        bk = BlockKinematics(robot, 7, frames)
        bk.update(Q, rows)
        bk.update_velocity(Q, V, rows)
        ids = frames or (robot.chassis_frame, *(c.wheel_frame for c in robot.corners))
        for q, v, r in zip(Q, V, rows, strict=True):
            pin.forwardKinematics(m, d, q, v, np.zeros(robot.nv))
            pin.computeJointJacobians(m, d, q)
            pin.updateFramePlacements(m, d)
            for i, f in enumerate(ids):
                np.testing.assert_allclose(bk.H[r, i], d.oMf[f].homogeneous, rtol=0, atol=1e-15)
                np.testing.assert_allclose(bk.J[r, i], pin.getFrameJacobian(m, d, f, lwa),
                                           rtol=0, atol=1e-13)
                np.testing.assert_allclose(
                    bk.A0[r, i], pin.getFrameClassicalAcceleration(m, d, f, lwa).vector,
                    rtol=0, atol=1e-13)


def test_block_rows_equal_the_single_rows(robot, block):
    """Φ, scales, Φ_q, Φ_t and γ of 16 configurations at once equal the ConstraintSet's, one at a
    time: to 4e-15 (Φ, the gaps subtract metres), 1e-15 (Φ_q), exactly (Φ_t, scales), 1e-14 (γ:
    the block's drifts come from data.dJ, the single ones from Pinocchio's getters)."""
    cs, br, bk, Q, V, grid = block
    Vf = np.einsum("kfin,kn->kfi", bk.J, V)
    geo = br.geometry(bk.H)
    got = {"phi": br.residual(bk.H, Q, grid, geo), "scale": br.scale(bk.H, Q, grid),
           "jac": br.jacobian(bk.H, bk.J), "phi_t": br.phi_t(grid),
           "gamma": br.gamma(bk.H, Vf, bk.A0, grid, geo)}
    tol = {"phi": 4e-15, "scale": 0.0, "jac": 1e-15, "phi_t": 0.0, "gamma": 1e-14}
    kin = Kinematics(robot)
    for j in range(Q.shape[0]):
        s = grid.row(j)
        kin.update(Q[j])
        want = {"phi": cs.calc_residual(kin, s).copy(), "scale": cs.calc_scale(kin, s).copy(),
                "jac": cs.calc_jacobian(kin, s).copy(), "phi_t": cs.calc_phi_t(kin, s).copy()}
        kin.update_velocity(V[j])
        want["gamma"] = cs.calc_gamma(kin, s).copy()
        for key, w in want.items():
            np.testing.assert_allclose(got[key][j], w, rtol=0, atol=tol[key], err_msg=key)
    assert np.abs(got["phi"]).max() > 1e-3 and np.abs(got["gamma"]).max() > 0.1


def test_block_jacobian_against_differences(robot, block):
    """Φ_q of the batched rows against central differences of the batched Φ along each tangent
    direction (pin.integrate, step 1e-6): to 1e-8 (the O(h²) truncation)."""
    _, br, _, Q, _, grid = block
    k, nv, h = Q.shape[0], robot.nv, 1e-6
    bk = BlockKinematics(robot, k)
    rows = list(range(k))
    bk.update(Q, rows)
    J = br.jacobian(bk.H, bk.J)
    fd = np.empty_like(J)
    for i in range(nv):
        dq = np.zeros(nv)
        dq[i] = h
        plus = np.array([pin.integrate(robot.model, q, dq) for q in Q])
        minus = np.array([pin.integrate(robot.model, q, -dq) for q in Q])
        bk.update(plus, rows)
        fp = br.residual(bk.H, plus, grid)
        bk.update(minus, rows)
        fm = br.residual(bk.H, minus, grid)
        fd[:, :, i] = (fp - fm) / (2 * h)
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-8)


def test_the_chassis_pose_of_the_guesses(robot):
    """prepare_block puts the free-flyer at the mode's chassis pose: the quaternion from the
    Z-Y-X angles (closed form, batched) gives pin.rpy.rpyToMatrix(ψ, θ, φ) to 1e-15, and the
    chassis rows of the prepared guesses are zero to round-off."""
    from robotnik_pin.core.pinocchio_formulation import PinocchioFormulation

    rng = np.random.default_rng(3)
    euler = rng.uniform(-3.0, 3.0, size=(50, 3))
    euler[:, 1] = rng.uniform(-1.4, 1.4, size=50)
    position = rng.normal(scale=10.0, size=(50, 3))
    spec = rp.case_motion("C", robot.params)
    form = PinocchioFormulation(robot, spec.motion.terrain, spec.motion.plan)
    root = form._root_of_chassis(position, euler)
    for r, e, p in zip(root, euler, position, strict=True):
        R = pin.Quaternion(r[6], *r[3:6]).toRotationMatrix()
        np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(e[2], e[1], e[0]), atol=1e-15)
        np.testing.assert_array_equal(r[:3], p)
        assert abs(np.linalg.norm(r[3:]) - 1.0) < 1e-15
    grid = spec.motion.sample_grid(spec.times(0.1)[:8])
    Q = form.prepare_block(np.array([robot.rest_configuration()] * 8), grid)
    kin = Kinematics(robot)
    cs = standard_constraints(robot, spec.motion.terrain)
    for j, q in enumerate(Q):
        kin.update(q)
        chassis = cs.calc_residual(kin, grid.row(j))[6:12]
        assert np.abs(chassis).max() < 1e-13, chassis
