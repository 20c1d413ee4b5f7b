"""Frame kinematics of one configuration, computed once and shared by every constraint.

The call order is explicit (DESIGN §9: Jacobian getters on stale data return old values silently):

1. :meth:`Kinematics.update` — ``computeJointJacobians`` (which runs forward kinematics) then
   ``updateFramePlacements``; copies the chassis pose, the axle points B and their Jacobians
   (``LOCAL_WORLD_ALIGNED``).
2. :meth:`Kinematics.update_velocity` — ``forwardKinematics(q, v, 0)``; copies the velocities and the
   *drift* accelerations (classical accelerations at zero generalised acceleration), the terms that
   make up γ.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin

from robotnik_pin.exceptions import InputError
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.util.rotations import cross

__all__ = ["Kinematics"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Module-level names of the Pinocchio calls of the hot loop (a lookup on the pinocchio module
# costs ~0.15 µs, a third of a getter).
_joint_jacobians = pin.computeJointJacobians
_frame_placements = pin.updateFramePlacements
_frame_jacobian = pin.getFrameJacobian
_forward_kinematics = pin.forwardKinematics
_classical_acceleration = pin.getFrameClassicalAcceleration
_jacobians_time_variation = pin.computeJointJacobiansTimeVariation
#: Versions of every Kinematics object come from one counter: (id, version) names an update even
#: after a Kinematics object is freed and another one gets its id.
_VERSIONS = itertools.count(1)


class Kinematics:
    """Cached kinematic quantities of the robot at (q, v).

    Attributes (after :meth:`update`):
        q: Configuration (15,).
        p1: Chassis CM position (3,), world.
        R1: Chassis rotation matrix (3, 3), world ← chassis.
        axis: Common wheel axis a = chassis y axis in world (3,).
        B: Axle points of wheels 6..9 (4, 3), world.
        Rw: Wheel rotation matrices (4, 3, 3).
        JB: Their translational Jacobians (4, 3, nv), LOCAL_WORLD_ALIGNED.
        Jw_ang: Wheel angular Jacobians (4, 3, nv), world.
        J1: Chassis frame Jacobian (6, nv), LOCAL_WORLD_ALIGNED (linear; angular = world ω).
        H: Homogeneous placements (F, 4, 4) of :attr:`frames` (chassis, [rockers,] wheels 6..9),
            world; p1, R1, axis, B and Rw are views of it.
        J: Their frame Jacobians (F, 6, nv), LOCAL_WORLD_ALIGNED; J1, JB and Jw_ang are views.
        J_flat: J as (6·F, nv) (a view): frame f's rows are 6f … 6f + 5 (linear, then angular),
            so that a group's rows are one product with a (rows, 6·F) coefficient matrix.

    Attributes (after :meth:`update_velocity`):
        v: Velocity (14,).
        omega1: Chassis world angular velocity (3,).
        p1d: Chassis CM velocity (3,).
        Bd: Axle point velocities (4, 3).
        p1dd0, alpha1_0: Chassis drift linear / angular acceleration at zero joint acceleration.
        Bdd0: Axle point drift accelerations (4, 3).
        omega_w, alpha_w0: Wheel world angular velocities and drift angular accelerations (4, 3).
        V: Frame velocities J·v (F, 6) of :attr:`frames`, (linear, angular), world.
        A0: Their classical drift accelerations (F, 6) at zero joint acceleration.
        axis_rate_floats, axis_drift_floats: ȧ and its drift part ä₀ (as :attr:`axis_rate`,
            :attr:`axis_drift_acceleration`) as tuples of three Python floats.

    Args:
        robot: The robot.
        all_points: Also the rocker CMs (points 2–5), so that :attr:`H`, :attr:`J` and
            :attr:`A0` hold the frames of points 1–9 (F = 9; else F = 5).

    Raises:
        InputError: ``robot.point_frames`` not ordered chassis, rockers, wheels 6..9.

    Every :meth:`update` and :meth:`update_velocity` writes fresh arrays, so an array taken from
    one configuration keeps its values after the next update.
    """

    def __init__(self, robot: RobotModel, *, all_points: bool = False) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.data
        self.wheel_frames = tuple(c.wheel_frame for c in robot.corners)
        self.chassis_frame = robot.chassis_frame
        #: Frames of the stacked arrays: the chassis (point 1) and the wheels 6..9 (points 6–9);
        #: with ``all_points`` the nine frames of points 1–9 (``robot.point_frames``: the rocker
        #: CMs 2–5 between them), for the table.
        self.frames = (tuple(robot.point_frames) if all_points
                       else (self.chassis_frame, *self.wheel_frames))
        #: Rows of the wheels 6..9 in the stacked arrays.
        self.wheel_rows = slice(5, 9) if all_points else slice(1, 5)
        if tuple(self.frames[i] for i in range(self.wheel_rows.start, self.wheel_rows.stop)) \
                != self.wheel_frames or self.frames[0] != self.chassis_frame:
            raise InputError("point frames must be the chassis, the rockers, then the wheels",
                             name="robot.point_frames")
        rows = [0, *range(self.wheel_rows.start, self.wheel_rows.stop)]
        #: (row, frame) read by update (the constraints' frames), and by update_velocity (the
        #: rocker CMs, only for the table: Newton's iterations do not pay for them).
        # Per frame: its row, a live reference to its placement in data.oMf (DESIGN §9: updated
        # in place by every updateFramePlacements), its id, and its parent joint and placement
        # (the cheaper overload of the acceleration getter).
        frames = [(i, self.data.oMf[f], f, self.model.frames[f].parentJoint,
                   self.model.frames[f].placement) for i, f in enumerate(self.frames)]
        self._solver_frames = [fr for fr in frames if fr[0] in rows]
        self._point_frames = [fr for fr in frames if fr[0] not in rows]
        self._all_frames = frames
        self._zero_v = np.zeros(robot.nv)
        #: Changed by every :meth:`update` (increasing, never reused), so that constraints can cache
        #: per configuration.
        self.version = 0

    def update(self, q: np.ndarray) -> Kinematics:
        """Compute placements and Jacobians at ``q``.

        One ``computeJointJacobians`` + ``updateFramePlacements``, then one placement and one
        Jacobian getter per frame of the chassis and the wheels, written into fresh stacked
        arrays (:attr:`H`, :attr:`J`); the named attributes are views of them. The rows of the
        rocker CMs (``all_points``) stay zero until :meth:`update_velocity` fills them.
        """
        m, d = self.model, self.data
        self.version = next(_VERSIONS)
        _joint_jacobians(m, d, q)
        _frame_placements(m, d)
        self.q = np.array(q, dtype=float)
        nf, w = len(self.frames), self.wheel_rows
        H = np.zeros((nf, 4, 4))
        J = np.zeros((nf, 6, m.nv))
        for i, oMf, f, _, _ in self._solver_frames:
            H[i] = oMf.homogeneous
            J[i] = _frame_jacobian(m, d, f, _LWA)
        self.H, self.J = H, J
        self.J_flat = J.reshape(-1, m.nv)
        self.p1 = H[0, :3, 3]
        self.R1 = H[0, :3, :3]
        self.axis = H[0, :3, 1]
        self.B = H[w, :3, 3]
        self.Rw = H[w, :3, :3]
        self.J1 = J[0]
        self.JB = J[w, :3]
        self.Jw_ang = J[w, 3:]
        return self

    def update_velocity(self, v: np.ndarray) -> Kinematics:
        """Velocities and drift accelerations at (q, v); call :meth:`update` first.

        One ``forwardKinematics(q, v, 0)`` and one classical-acceleration getter per frame; the
        velocities are J·v of the Jacobians :meth:`update` holds. With ``all_points``, first the
        placements and Jacobians of the rocker CMs at q (rows 1–4 of :attr:`H` and :attr:`J`).
        """
        m, d = self.model, self.data
        self.v = np.array(v, dtype=float)
        _forward_kinematics(m, d, self.q, self.v, self._zero_v)
        w = self.wheel_rows
        H, J = self.H, self.J
        for i, oMf, f, _, _ in self._point_frames:  # the rocker CMs: still at q (same oMi, J)
            H[i] = oMf.homogeneous
            J[i] = _frame_jacobian(m, d, f, _LWA)
        A0 = np.empty((len(self.frames), 6))
        for i, _, _, joint, placement in self._all_frames:
            A0[i] = _classical_acceleration(m, d, joint, placement, _LWA).vector
        V = self.J @ self.v
        self.V, self.A0 = V, A0
        self.p1d = V[0, :3]
        self.omega1 = V[0, 3:]
        self.Bd = V[w, :3]
        self.omega_w = V[w, 3:]
        self.p1dd0 = A0[0, :3]
        self.alpha1_0 = A0[0, 3:]
        self.Bdd0 = A0[w, :3]
        self.alpha_w0 = A0[w, 3:]
        # ȧ = ω₁ × a and ä₀ = α₀ × a + ω₁ × ȧ on Python floats (DESIGN §9: no numpy on 3-vectors)
        w0, w1, w2 = V[0, 3:].tolist()
        x0, x1, x2 = A0[0, 3:].tolist()
        a0, a1, a2 = self.axis.tolist()
        d0, d1, d2 = w1 * a2 - w2 * a1, w2 * a0 - w0 * a2, w0 * a1 - w1 * a0
        self.axis_rate_floats = (d0, d1, d2)
        self.axis_drift_floats = (x1 * a2 - x2 * a1 + (w1 * d2 - w2 * d1),
                                  x2 * a0 - x0 * a2 + (w2 * d0 - w0 * d2),
                                  x0 * a1 - x1 * a0 + (w0 * d1 - w1 * d0))
        return self

    @property
    def axis_rate(self) -> np.ndarray:
        """ȧ = ω₁ × a (3,) (computed by :meth:`update_velocity`; a copy)."""
        return np.array(self.axis_rate_floats)

    @property
    def axis_drift_acceleration(self) -> np.ndarray:
        """Part of ä at zero generalised acceleration: α₀ × a + ω₁ × (ω₁ × a) (3,; a copy)."""
        return np.array(self.axis_drift_floats)


class BlockKinematics:
    """The constraints' frames (chassis, wheels 6..9, or any others) at a block of up to m
    configurations.

    The batched counterpart of :class:`Kinematics` for the block methods of the Pinocchio
    formulation: per configuration the same Pinocchio calls, in the same order (DESIGN §9), written
    into rows of stacked buffers; everything after them is vectorised over the block
    (:mod:`robotnik_pin.core.block_rows`).

    Attributes:
        H: (m, F, 4, 4) world placements of the frames (by default F = 5: the chassis frame and
            the wheel frames 6..9).
        J: (m, F, 6, nv) their ``LOCAL_WORLD_ALIGNED`` frame Jacobians (linear, then angular).
        A0: (m, F, 6) their classical drift accelerations at (q, v, 0).
    """

    def __init__(self, robot: RobotModel, m: int, frames: tuple[int, ...] | None = None) -> None:
        """``frames``: the frame ids of the rows (default: the chassis and the wheels 6..9)."""
        model = robot.model
        self.model, self.data = model, robot.data
        if frames is None:
            frames = (robot.chassis_frame, *(c.wheel_frame for c in robot.corners))
        self._frames = [(i, self.data.oMf[f], f) for i, f in enumerate(frames)]
        nf, nv = len(frames), robot.nv
        self.H = np.zeros((m, nf, 4, 4))
        self.J = np.zeros((m, nf, 6, nv))
        self.A0 = np.zeros((m, nf, 6))
        self._Jw = np.zeros((m, 6, nv))  # data.J: the joints' WORLD Jacobian (at the origin)
        self._dJw = np.zeros((m, 6, nv))  # data.dJ: its time derivative
        # the columns that move each frame: the velocity indices of its parent joint's supports
        self._mask = np.zeros((nf, 1, nv))
        for i, f in enumerate(frames):
            for j in model.supports[model.frames[f].parentJoint]:
                if j > 0:
                    joint = model.joints[j]
                    self._mask[i, 0, joint.idx_v:joint.idx_v + joint.nv] = 1.0

    def update(self, Q: np.ndarray, rows: list[int]) -> None:
        """Placements and Jacobians of configuration ``Q[j]`` into row ``rows[j]``.

        Per configuration ``computeJointJacobians`` + ``updateFramePlacements``, the frames'
        placements and the model's WORLD Jacobian ``data.J`` (the spatial velocity of each
        joint's motion at the world origin); then, for the whole block, each frame's
        ``LOCAL_WORLD_ALIGNED`` Jacobian by transport to its origin p:
        J_lin = (J_w,lin − [p]× J_w,ang)·S, J_ang = J_w,ang·S (S: the columns of the joints
        that support the frame; docs/kinematics.md, "Block kinematics"), which equals
        ``getFrameJacobian(…, LOCAL_WORLD_ALIGNED)`` (tests/test_block_rows.py).
        """
        m, d, H, Jw = self.model, self.data, self.H, self._Jw
        for q, r in zip(Q, rows, strict=True):
            _joint_jacobians(m, d, q)
            _frame_placements(m, d)
            Hr = H[r]
            for i, oMf, _ in self._frames:
                Hr[i] = oMf.homogeneous
            Jw[r] = d.J
        idx = _rows_index(rows)
        W = Jw[idx][:, None]  # (k, 1, 6, nv)
        P = H[idx][:, :, :3, 3]  # (k, F, 3)
        J = np.empty((P.shape[0], P.shape[1], 6, W.shape[-1]))
        J[:, :, :3] = (W[:, :, :3] - cross(P[..., None, :], np.swapaxes(W[:, :, 3:], -1, -2)
                                           ).swapaxes(-1, -2)) * self._mask
        J[:, :, 3:] = W[:, :, 3:] * self._mask
        self.J[idx] = J

    def update_velocity(self, Q: np.ndarray, V: np.ndarray, rows: list[int]) -> None:
        """Drift accelerations at (``Q[j]``, ``V[j]``, 0) into row ``rows[j]`` (after
        :meth:`update` at the same ``Q[j]``).

        Per configuration ``computeJointJacobiansTimeVariation`` (``data.dJ``, the WORLD
        Jacobian's time derivative); then for the block, with the frame's velocity
        (v_p, ω) = J·v: α₀ = J̇_w,ang·S·v and a₀ = (J̇_w,lin − [p]× J̇_w,ang)·S·v + ω × v_p, the
        classical acceleration of the frame's origin at zero joint acceleration (the
        derivative of v_p = v_O + ω × p), which equals ``getFrameClassicalAcceleration``.
        """
        m, d, dJw = self.model, self.data, self._dJw
        for q, v, r in zip(Q, V, rows, strict=True):
            _jacobians_time_variation(m, d, q, v)
            dJw[r] = d.dJ
        idx = _rows_index(rows)
        Vk = np.asarray(V, dtype=float)
        W = dJw[idx][:, None] * self._mask  # (k, F, 6, nv)
        wv = (W @ Vk[:, None, :, None])[..., 0]  # (k, F, 6): J̇_w·S·v
        P = self.H[idx][:, :, :3, 3]
        Vf = (self.J[idx] @ Vk[:, None, :, None])[..., 0]  # (v_p, ω) of each frame
        A = np.empty_like(wv)
        A[..., :3] = wv[..., :3] - cross(P, wv[..., 3:]) + cross(Vf[..., 3:], Vf[..., :3])
        A[..., 3:] = wv[..., 3:]
        self.A0[idx] = A


def _rows_index(rows: list[int]) -> slice | list[int]:
    """The rows as a slice where they are 0 … k − 1 (views, not copies), else the list."""
    return slice(0, len(rows)) if rows == list(range(len(rows))) else rows
