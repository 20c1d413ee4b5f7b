"""The Pinocchio formulation: the URDF's free-flyer model with the mode's rows on top.

q ∈ R^15 (chassis free-flyer: position, quaternion x y z w; four rocker and four wheel joints),
v ∈ R^14 in the tangent space (the free-flyer part in the chassis frame), ``pin.integrate`` and
``pin.difference``. The rows are the mode's (:func:`~robotnik_pin.core.wheel_rows.constraint_sets`
of its :class:`~robotnik_pin.motion.modes.ChassisPlan`): the position set for Newton, the velocity
set for the velocity and acceleration problems. One :class:`~robotnik_pin.core.kinematics.Kinematics`
update per configuration serves every row.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robotnik_pin.core.constraints import ConstraintSet
from robotnik_pin.core.formulation import Formulation, FormulationData
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.core.solvers import ground_reach
from robotnik_pin.core.wheel_rows import constraint_sets
from robotnik_pin.exceptions import GroundReachError, InputError
from robotnik_pin.motion.modes import PATH_PLAN, ChassisPlan, MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain

__all__ = ["PinocchioFormulation"]

_ARG1 = pin.ArgumentPosition.ARG1
_integrate = pin.integrate  # a module-level name: a lookup on pinocchio costs ~0.15 µs


class PinocchioFormulation(Formulation):
    """Kinematics of the Pinocchio model + the rows of a plan (module docstring).

    Args:
        robot: The robot model.
        terrain: The ground the contact rows use.
        plan: What the mode prescribes (default: the path-driven modes').
        constraints: A custom constraint set for a path-driven plan (both systems).
        all_points: Keep the frames of points 1–9 in the kinematics (for the table).
    """

    name = "pinocchio"

    def __init__(self, robot: RobotModel, terrain: Terrain, plan: ChassisPlan = PATH_PLAN, *,
                 constraints: ConstraintSet | None = None, all_points: bool = False) -> None:
        self.robot = robot
        self.model = robot.model
        self.terrain = terrain
        self.plan = plan
        self.nq, self.nv = robot.nq, robot.nv
        position, velocity = constraint_sets(robot, terrain, plan)
        if constraints is not None:
            if plan.planar is not None:
                raise InputError("a custom constraint set is for path-driven motions only",
                                 name="constraints")
            position = velocity = constraints
        self.position_set, self.velocity_set = position, velocity
        self.separate_velocity = velocity is not position
        self.row_names = position.row_names
        self.velocity_row_names = velocity.row_names
        self.kinematics = Kinematics(robot, all_points=all_points)
        lower, upper = robot.joint_limits()
        self._lower, self._upper = lower[7:], upper[7:]
        self._limits = list(zip(self._lower.tolist(), self._upper.tolist(), strict=True))

    def update(self, data: FormulationData, q: np.ndarray, sample: MotionSample) -> None:
        """Joint Jacobians and frame placements at q (:meth:`Kinematics.update`)."""
        self.kinematics.update(q)
        data.q = self.kinematics.q

    def calc_position(self, data: FormulationData, sample: MotionSample) -> None:
        """Φ and Φ_q of the position set (``data.phi``, ``data.jacobian``: the set's buffers)."""
        k, cs = self.kinematics, self.position_set
        data.phi = cs.calc_residual(k, sample)
        data.jacobian = cs.calc_jacobian(k, sample)
        if not self.separate_velocity:
            data.velocity_jacobian = data.jacobian

    def calc_scale(self, data: FormulationData, sample: MotionSample) -> None:
        """The position set's row scales (``data.scale``: the set's buffer)."""
        data.scale = self.position_set.calc_scale(self.kinematics, sample)

    def calc_velocity(self, data: FormulationData, sample: MotionSample) -> None:
        """Φ_t (and Φ_q, for velocity-level rows) of the velocity set."""
        k, vs = self.kinematics, self.velocity_set
        if self.separate_velocity:
            data.velocity_jacobian = vs.calc_jacobian(k, sample)
        data.phi_t = vs.calc_phi_t(k, sample)

    def calc_gamma(self, data: FormulationData, v: np.ndarray, sample: MotionSample) -> None:
        """γ of the velocity set at (q, v) (:meth:`Kinematics.update_velocity`)."""
        self.kinematics.update_velocity(v)
        data.gamma = self.velocity_set.calc_gamma(self.kinematics, sample)

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``pin.integrate``."""
        return _integrate(self.model, q, dq)

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """``pin.difference``."""
        return pin.difference(self.model, q0, q1)

    def integrate_jacobian(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``pin.dIntegrate(…, ARG1)``: SE(3)'s right Jacobian for the free-flyer, I for the joints."""
        return pin.dIntegrate(self.model, q, dq, _ARG1)

    def unreachable_wheels(self, sample: MotionSample) -> dict[int, tuple[float, float]]:
        """:func:`~robotnik_pin.core.formulation.ground_reach` at the sample's chassis pose."""
        return ground_reach(self.robot, self.terrain, sample)

    def check_limits(self, q: np.ndarray, t: float) -> None:
        """GroundReachError when a joint left its range to keep the wheels on the ground."""
        if all(lo <= x <= hi for x, (lo, hi) in zip(q[7:].tolist(), self._limits, strict=True)):
            return
        bad = np.nonzero((q[7:] < self._lower) | (q[7:] > self._upper))[0]
        if bad.size:
            names = [self._joint_of_q(7 + int(b)) for b in bad]
            raise GroundReachError(
                f"joint(s) {', '.join(names)} beyond their limits to keep the wheels on the "
                f"ground: {q[7 + bad]} rad", q=q, rows=names, time=float(t))

    def _joint_of_q(self, iq: int) -> str:
        for jid in range(1, self.model.njoints):
            if self.model.joints[jid].idx_q == iq:
                return str(self.model.names[jid])
        return f"q[{iq}]"
