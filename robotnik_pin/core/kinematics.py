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

from robotnik_pin.robot.model import RobotModel
from robotnik_pin.util.rotations import cross

__all__ = ["Kinematics"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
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

    Attributes (after :meth:`update_velocity`):
        v: Velocity (14,).
        omega1: Chassis world angular velocity (3,).
        p1d: Chassis CM velocity (3,).
        Bd: Axle point velocities (4, 3).
        p1dd0, alpha1_0: Chassis drift linear / angular acceleration at zero joint acceleration.
        Bdd0: Axle point drift accelerations (4, 3).
        omega_w, alpha_w0: Wheel world angular velocities and drift angular accelerations (4, 3).
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.data
        self.wheel_frames = tuple(c.wheel_frame for c in robot.corners)
        self.chassis_frame = robot.chassis_frame
        self._zero_v = np.zeros(robot.nv)
        #: Changed by every :meth:`update` (increasing, never reused), so that constraints can cache
        #: per configuration.
        self.version = 0

    def update(self, q: np.ndarray) -> Kinematics:
        """Compute placements and Jacobians at ``q``."""
        m, d = self.model, self.data
        self.version = next(_VERSIONS)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        self.q = np.array(q, dtype=float)
        M1 = d.oMf[self.chassis_frame]
        self.p1 = M1.translation.copy()
        self.R1 = M1.rotation.copy()
        self.axis = self.R1[:, 1].copy()
        self.B = np.array([d.oMf[f].translation for f in self.wheel_frames])
        self.Rw = np.array([d.oMf[f].rotation for f in self.wheel_frames])
        Jw = np.array([pin.getFrameJacobian(m, d, f, _LWA) for f in self.wheel_frames])
        self.JB = Jw[:, :3]
        self.Jw_ang = Jw[:, 3:]
        self.J1 = pin.getFrameJacobian(m, d, self.chassis_frame, _LWA)
        return self

    def update_velocity(self, v: np.ndarray) -> Kinematics:
        """Velocities and drift accelerations at (q, v); call :meth:`update` first."""
        m, d = self.model, self.data
        self.v = np.array(v, dtype=float)
        pin.forwardKinematics(m, d, self.q, self.v, self._zero_v)
        self.omega1 = self.J1[3:] @ self.v
        self.p1d = self.J1[:3] @ self.v
        self.Bd = np.einsum("kij,j->ki", self.JB, self.v)
        acc = pin.getFrameClassicalAcceleration(m, d, self.chassis_frame, _LWA)
        self.p1dd0 = acc.linear.copy()
        self.alpha1_0 = acc.angular.copy()
        accs = [pin.getFrameClassicalAcceleration(m, d, f, _LWA) for f in self.wheel_frames]
        self.Bdd0 = np.array([acc.linear for acc in accs])
        self.alpha_w0 = np.array([acc.angular for acc in accs])
        self.omega_w = np.einsum("kij,j->ki", self.Jw_ang, self.v)
        self._axis_rate = cross(self.omega1, self.axis)
        self._axis_drift = cross(self.alpha1_0, self.axis) + cross(self.omega1, self._axis_rate)
        return self

    @property
    def axis_rate(self) -> np.ndarray:
        """ȧ = ω₁ × a (3,) (computed by :meth:`update_velocity`; a copy)."""
        return self._axis_rate.copy()

    @property
    def axis_drift_acceleration(self) -> np.ndarray:
        """Part of ä at zero generalised acceleration: α₀ × a + ω₁ × (ω₁ × a) (3,; a copy)."""
        return self._axis_drift.copy()
