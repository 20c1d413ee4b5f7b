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
from robotnik_pin.core.points import (
    NUM_FRAMES,
    contact_point_kinematics,
    points_from_frames,
    points_table,
)
from robotnik_pin.core.solvers import ground_reach
from robotnik_pin.core.wheel_rows import constraint_sets
from robotnik_pin.exceptions import GroundReachError, InputError
from robotnik_pin.motion.modes import PATH_PLAN, ChassisPlan, MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.rotations import AngleUnwrapper

__all__ = ["PinocchioFormulation", "initial_guess"]

_ARG1 = pin.ArgumentPosition.ARG1
_integrate = pin.integrate  # a module-level name: a lookup on pinocchio costs ~0.15 µs


def initial_guess(robot: RobotModel, sample: MotionSample,
                  plan: ChassisPlan = PATH_PLAN) -> np.ndarray:
    """The chassis at the sample's target pose, the rockers at rest, the wheels at the driver
    angles: a Newton guess of the first configuration of a run.

    The paper's θ_w is the wheel's spin relative to the ground (chassis pitch + ρ_w); an encoder's
    angle (``plan.drivers == "encoder"``) is ρ_w itself (rockers at rest: q_rocker = 0).
    """
    q = robot.rest_configuration()
    q[:3] = sample.position
    phi, theta, psi = sample.euler
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(psi, theta, phi)).coeffs()
    pitch = theta if plan.drivers == "ground" else 0.0
    for c, val in ((robot.corner(6), sample.wheel_angles[0]),
                   (robot.corner(8), sample.wheel_angles[1]),
                   (robot.corner(7), sample.wheel_angles[0]),
                   (robot.corner(9), sample.wheel_angles[1])):
        q[c.wheel_q] = val - pitch
    return q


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

    def initial_guess(self, sample: MotionSample) -> np.ndarray:
        """:func:`initial_guess` of the robot, the sample and the plan."""
        return initial_guess(self.robot, sample, self.plan)

    def table_builder(self, times: np.ndarray, rows: int, block: int) -> _PinocchioTable:
        """The table from the frames of points 1–9 kept per configuration (``all_points``)."""
        if len(self.kinematics.frames) != NUM_FRAMES:
            raise InputError("the table needs the frames of points 1–9 (all_points=True)",
                             name="all_points")
        return _PinocchioTable(self, times, rows, block)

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


class _PinocchioTable:
    """The table of a Pinocchio run: per configuration, the placements H (9, 4, 4), Jacobians J
    (9, 6, nv) and drift accelerations A0 (9, 6) of the frames of points 1–9 at (q, v) of the
    kinematics; per chunk, the points' velocities J·v and accelerations J·a + A0, the contact
    points 10–17 and the paper's table (angles unwrapped across chunks). The buffers hold
    ``block − 1`` rows past the chunk (:class:`~robotnik_pin.core.formulation.TableBuilder`)."""

    def __init__(self, form: PinocchioFormulation, times: np.ndarray, rows: int,
                 block: int) -> None:
        self.kin = form.kinematics
        self.robot, self.terrain = form.robot, form.terrain
        self.dt = float(times[1] - times[0]) if times.size > 1 else None
        self.extra = block - 1
        size = rows + self.extra
        self.H = np.zeros((size, NUM_FRAMES, 4, 4))
        self.J = np.zeros((size, NUM_FRAMES, 6, form.nv))
        self.A0 = np.zeros((size, NUM_FRAMES, 6))
        self.unwrappers: dict[str, AngleUnwrapper] = {}

    def keep(self, row: int) -> None:
        kin = self.kin
        self.H[row], self.J[row], self.A0[row] = kin.H, kin.J, kin.A0

    def __call__(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        pk = points_from_frames(self.H[:n], self.J[:n], self.A0[:n], v, a)
        contact_point_kinematics(self.robot, self.terrain, pk)  # points 10–17 of the chunk
        if self.extra:  # the rows a block kept past the chunk: the next chunk's first
            for X in (self.H, self.J, self.A0):
                X[:self.extra] = X[n:n + self.extra]
        return points_table(pk, self.dt, unwrappers=self.unwrappers)
