"""The springs closure on the one formulation interface: the simulate loop drives it like the
others (docs/suspension.md).

State x = (q, f̂): the Pinocchio configuration (15) and the seven force unknowns of
:mod:`robotnik_pin.core.statics` (the normal forces, the driven wheels' longitudinal forces and
the lateral ratio, in units of the robot's weight), tangent (v, f̂̇) of size 21. The rows are the
closure's 21: Φ, the analytic Φ_x, Φ_t and γ. The path prescribes x, y (the ground point G under
the CM, :func:`ground_targets`) and φ; z, θ, ψ, the rockers and the forces come out.

The table is the Pinocchio table of q (the 17 points); the forces go into the trajectory's extra
columns (:data:`FORCE_COLUMNS`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from robotnik_pin.core.formulation import BlockData, Formulation, FormulationData
from robotnik_pin.core.points import (
    contact_point_kinematics,
    empty_point_kinematics,
    fill_point_kinematics,
    points_table,
)
from robotnik_pin.core.statics import FORCE_NAMES, LiftOffError, SpringClosure, static_sample
from robotnik_pin.exceptions import GroundReachError
from robotnik_pin.motion.modes import PATH_PLAN, ChassisPlan, MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.rotations import AngleUnwrapper, cross, matrix_from_angles, omega_from_rates

__all__ = ["FORCE_COLUMNS", "SpringFormulation", "ground_targets"]

_ARG1 = pin.ArgumentPosition.ARG1
_WHEELS = (6, 7, 8, 9)
_CONTACTS = (10, 11, 12, 13)
#: The extra columns of a springs run (N, N·m): per contact point 10–13 the normal force fz,
#: the longitudinal force fx (along the tyre's heading in the tangent plane) and the lateral
#: force fy (to the left in the tangent plane); the driving torques of wheels 6 and 8; the
#: spring torques on rockers 2–5.
FORCE_COLUMNS = (*(f"fz_{c}" for c in _CONTACTS), *(f"fx_{c}" for c in _CONTACTS),
                 *(f"fy_{c}" for c in _CONTACTS), "torque_6", "torque_8",
                 *(f"spring_{r}" for r in (2, 3, 4, 5)))


def ground_targets(sample: MotionSample, cm_height: float) -> MotionSample:
    """The sample with its chassis position targets moved to the ground point under the CM.

    A path-driven sample puts the CM at G + h·c (c = R(e*)·ẑ, the paper's closure tilting the
    chassis by its roll and pitch targets). The springs closure decides the tilt itself; the
    path gives G: p* − h·c, ṗ* − h·ċ, p̈* − h·c̈ with ċ = ω × c, c̈ = α × c + ω × ċ
    (ω, α of the Z-Y-X targets). x and y of these are what the springs closure holds.
    """
    e = np.asarray(sample.euler, dtype=float)
    if not np.all(np.isfinite(e)):
        return sample
    c = matrix_from_angles(e, "zyx")[:, 2]
    w, al = omega_from_rates(e, sample.euler_rate, sample.euler_acceleration, "zyx")
    assert al is not None  # the accelerations were given
    cd = cross(w, c)
    cdd = cross(al, c) + cross(w, cd)
    h = cm_height
    return dataclasses.replace(sample, position=sample.position - h * c,
                               velocity=sample.velocity - h * cd,
                               acceleration=sample.acceleration - h * cdd)


class SpringFormulation(Formulation):
    """The springs closure (:class:`~robotnik_pin.core.statics.SpringClosure`) as a formulation.

    Args:
        robot: The robot model (``rocker.spring_stiffness`` > 0).
        terrain: The ground.
        plan: The mode's plan: path-driven (x, y, φ from the path's ground point), or the
            wheel-driven mode's (x, y, φ held at the integrated values in the position system,
            the rear tyres' rolling rows in the velocity system).
        stiffness: Override of the springs' stiffness (N·m/rad).
    """

    name = "springs"

    def __init__(self, robot: RobotModel, terrain: Terrain, plan: ChassisPlan = PATH_PLAN, *,
                 stiffness: float | None = None) -> None:
        self.robot, self.terrain, self.plan = robot, terrain, plan
        self.model = robot.model
        self.rolling = plan.planar is not None
        self.closure = SpringClosure(robot, terrain, stiffness=stiffness, drivers=plan.drivers,
                                     rolling=self.rolling)
        self.separate_velocity = self.rolling
        self.velocity_row_names = self.closure.velocity_row_names
        #: The closure's kinematics (the loop reads the integrated pose from it).
        self.kinematics = self.closure.kin
        self.nq = robot.nq + len(FORCE_NAMES)
        self.nv = robot.nv + len(FORCE_NAMES)
        self.row_names = self.closure.row_names
        self.max_block = 1
        self._cached_targets: tuple[MotionSample, MotionSample] | None = None
        lower, upper = robot.joint_limits()
        self._lower, self._upper = lower[7:], upper[7:]

    def _targets(self, sample: MotionSample) -> MotionSample:
        """:func:`ground_targets` of the sample, once per sample (the position, velocity and
        acceleration calls of one configuration share it)."""
        if self.rolling:  # x, y, φ of the chassis CM: the integrated pose itself
            return sample
        cached = self._cached_targets
        if cached is not None and cached[0] is sample:
            return cached[1]
        targets = ground_targets(sample, self.robot.params.cm_height)
        self._cached_targets = (sample, targets)
        return targets

    def initial_guess(self, sample: MotionSample) -> np.ndarray:
        """The equilibrium at the first sample, solved by the closure's Newton with its line
        search from the chassis on the plane through the terrain under its wheels."""
        eq = self.closure.solve(self._targets(sample))
        W = self.closure.weight
        f = np.concatenate([eq.normal, eq.longitudinal[[0, 2]], [eq.lateral_ratio * W]]) / W
        return np.concatenate([eq.q, f])

    def table_builder(self, times: np.ndarray, rows: int, block: int) -> _SpringTable:
        """The 17 points of q per chunk, and the forces."""
        del block  # one configuration at a time
        return _SpringTable(self, times, rows)

    def _state(self, data: FormulationData, sample: MotionSample) -> Any:
        state = data.extra.get("state")
        if state is None or state.kin.version != data.extra.get("version"):
            q = data.q
            state = self.closure._state(q[:self.robot.nq], q[self.robot.nq:],
                                        self._targets(sample))
            data.extra["state"], data.extra["version"] = state, state.kin.version
        return state

    def update(self, data: FormulationData, q: np.ndarray, sample: MotionSample) -> None:
        """The closure's state at x = (q, f̂)."""
        data.q = np.array(q, dtype=float)
        data.extra["state"] = None
        self._state(data, sample)

    def calc_position(self, data: FormulationData, sample: MotionSample) -> None:
        s = self._state(data, sample)
        t = self._targets(sample)
        c = self.closure
        data.phi[:11] = c.kinematic.residual(s.kin, t)
        data.phi[11:] = c._equilibrium(s)
        data.jacobian[:] = 0.0
        data.jacobian[:11, :self.robot.nv] = c.kinematic.jacobian(s.kin, t)
        data.jacobian[11:] = c._equilibrium_jacobian(s)

    def calc_scale(self, data: FormulationData, sample: MotionSample) -> None:
        """The kinematic rows' scales; the equilibrium rows' terms are O(1) (fractions of W and
        of W·ℓ), so 1 for them."""
        s = self._state(data, sample)
        data.scale[:11] = self.closure.kinematic.scale(s.kin, self._targets(sample))
        data.scale[11:] = 1.0

    def calc_velocity(self, data: FormulationData, sample: MotionSample) -> None:
        s = self._state(data, sample)
        t = self._targets(sample)
        kv = self.closure.kinematic_velocity
        if self.rolling:
            data.velocity_jacobian[:] = 0.0
            data.velocity_jacobian[:11, :self.robot.nv] = kv.jacobian(s.kin, t)
            data.velocity_jacobian[11:] = self.closure._equilibrium_jacobian(s)
        data.phi_t[:11] = kv.phi_t(s.kin, t)
        data.phi_t[11:] = self.closure._equilibrium_phi_t(s)

    def calc_gamma(self, data: FormulationData, v: np.ndarray, sample: MotionSample) -> None:
        s = self._state(data, sample)
        t = self._targets(sample)
        s.kin.update_velocity(np.asarray(v, dtype=float)[:self.robot.nv])
        data.gamma[:11] = self.closure.kinematic_velocity.gamma(s.kin, t)
        data.gamma[11:] = self.closure._equilibrium_gamma(s, np.asarray(v, dtype=float))

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``pin.integrate`` on q, + on the forces."""
        n, nv = self.robot.nq, self.robot.nv
        return np.concatenate([pin.integrate(self.model, q[:n], dq[:nv]), q[n:] + dq[nv:]])

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        n = self.robot.nq
        return np.concatenate([pin.difference(self.model, q0[:n], q1[:n]), q1[n:] - q0[n:]])

    def integrate_jacobian(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        n, nv = self.robot.nq, self.robot.nv
        out = np.eye(self.nv)
        out[:nv, :nv] = pin.dIntegrate(self.model, q[:n], dq[:nv], _ARG1)
        return out

    def check_limits(self, q: np.ndarray, t: float) -> None:
        """A rocker beyond its range (GroundReachError), or a wheel that would need a negative
        normal force (LiftOffError), naming the wheel and the time."""
        joints = q[7:self.robot.nq]
        bad = np.nonzero((joints < self._lower) | (joints > self._upper))[0]
        if bad.size:
            names = [self.model.names[2 + int(b)] for b in bad]  # one q per joint after the base
            raise GroundReachError(f"joint(s) beyond their limits on the springs: "
                                   f"{joints[bad]} rad", q=q, rows=names, time=float(t))
        lam = q[self.robot.nq:self.robot.nq + 4] * self.closure.weight
        low = np.nonzero(lam < 0.0)[0]
        if low.size:
            wheels = " and ".join(f"wheel {_WHEELS[i]} (λ = {lam[i]:.4g} N)" for i in low)
            raise LiftOffError(f"{wheels} would need a negative normal force: "
                               f"{'it lifts' if low.size == 1 else 'they lift'} off the ground",
                               q=q, time=float(t))

    def forces(self, q: np.ndarray) -> np.ndarray:
        """The :data:`FORCE_COLUMNS` at x = (q, f̂) (N, N·m): geometry and f̂ only."""
        n = self.robot.nq
        return self.forces_of(self.closure._state(q[:n], q[n:], static_sample()))

    def forces_of(self, s: Any) -> np.ndarray:
        """The :data:`FORCE_COLUMNS` of a closure state (the one a solve left)."""
        W = self.closure.weight
        torque = [-s.a @ cross(s.A[i] - s.kin.B[i], s.forces[i]) for i in (0, 2)]
        alpha = s.q[[c.rocker_q for c in self.robot.corners]]
        springs = -self.closure.stiffness * (alpha - self.closure.neutral)
        return np.concatenate([W * s.lam, W * s.F, W * s.kappa * s.lam, torque, springs])


class _SpringTable:
    """The table of a springs run: the 17 points of q (``fill_point_kinematics`` per
    configuration, the contacts vectorised per chunk), the angles unwrapped across chunks; the
    forces (:meth:`columns`)."""

    column_names = FORCE_COLUMNS

    def __init__(self, form: SpringFormulation, times: np.ndarray, rows: int) -> None:
        self.form = form
        self.dt = float(times[1] - times[0]) if times.size > 1 else None
        self.unwrappers: dict[str, AngleUnwrapper] = {}
        self.F = np.zeros((rows, len(FORCE_COLUMNS)))

    def keep(self, row: int, block: BlockData, i: int, count: int) -> None:
        """The forces of the solved configurations, from the state their solve left."""
        for j in range(count):
            self.F[row + j] = self.form.forces_of(block.datas[i + j].extra["state"])

    def __call__(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        robot = self.form.robot
        nq, nv = robot.nq, robot.nv
        pk = empty_point_kinematics((n,))
        for k in range(n):
            fill_point_kinematics(robot, self.form.terrain, q[k, :nq], v[k, :nv], a[k, :nv], pk,
                                  k, contacts=False)
        contact_point_kinematics(robot, self.form.terrain, pk)
        return points_table(pk, self.dt, unwrappers=self.unwrappers, contact_orientations=True)

    def columns(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """(n, len(FORCE_COLUMNS)) the forces and torques of the chunk's configurations."""
        del q, v, a
        return self.F[:n].copy()
