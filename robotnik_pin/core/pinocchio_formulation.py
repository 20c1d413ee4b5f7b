"""The Pinocchio formulation: the URDF's free-flyer model with the mode's rows on top.

q ∈ R^15 (chassis free-flyer: position, quaternion x y z w; four rocker and four wheel joints),
v ∈ R^14 in the tangent space (the free-flyer part in the chassis frame), ``pin.integrate`` and
``pin.difference``. The rows are the mode's (:func:`~robotnik_pin.core.wheel_rows.constraint_sets`
of its :class:`~robotnik_pin.motion.modes.ChassisPlan`): the position set for Newton, the velocity
set for the velocity and acceleration problems. One :class:`~robotnik_pin.core.kinematics.Kinematics`
update per configuration serves every row.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from robotnik_pin.core.block_rows import StandardBlockRows
from robotnik_pin.core.constraints import ConstraintSet
from robotnik_pin.core.formulation import (
    GRID_FIELDS,
    BlockData,
    BlockRates,
    Formulation,
    FormulationData,
    factor_all,
    grid_rows,
)
from robotnik_pin.core.kinematics import BlockKinematics, Kinematics
from robotnik_pin.core.points import (
    SLIP_COLUMNS,
    PointKinematics,
    contact_point_kinematics,
    points_from_frames,
    points_table,
    rocker_point_kinematics,
    wheel_slip,
)
from robotnik_pin.core.solvers import ground_reach, singular_rows
from robotnik_pin.core.wheel_rows import constraint_sets
from robotnik_pin.exceptions import GroundReachError, InputError, SingularJacobianError
from robotnik_pin.motion.modes import PATH_PLAN, ChassisPlan, MotionGrid, MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.rotations import AngleUnwrapper

__all__ = ["FrameTable", "PinocchioFormulation", "initial_guess"]

_ARG1 = pin.ArgumentPosition.ARG1
#: Largest block of the batched rows (:attr:`PinocchioFormulation.max_block`).
BLOCK = 64
#: Φ_q counts as singular above this condition number (as in the solvers).
_COND_LIMIT = 1e12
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
        # The standard rows on a plane, one system for positions and rates: the block methods
        # are batched (core.block_rows) and the simulate loop hands over blocks of up to 16.
        self.block_rows = (StandardBlockRows(position) if position._fused is not None
                           and not self.separate_velocity else None)
        self.max_block = BLOCK if self.block_rows is not None else 1
        self._block_kinematics: BlockKinematics | None = None
        M1 = robot.model.frames[robot.chassis_frame].placement
        self._root_offset = (None if M1.isIdentity() else
                             (M1.rotation.copy(), M1.translation.copy()))
        lower, upper = robot.joint_limits()
        self._lower, self._upper = lower[7:], upper[7:]
        self._limits = list(zip(self._lower.tolist(), self._upper.tolist(), strict=True))

    def initial_guess(self, sample: MotionSample) -> np.ndarray:
        """:func:`initial_guess` of the robot, the sample and the plan."""
        return initial_guess(self.robot, sample, self.plan)

    def table_builder(self, times: np.ndarray, rows: int, block: int) -> FrameTable:
        """The table from the frames of the chassis and the wheels kept per configuration."""
        return FrameTable(self, times, rows, block)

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

    # ------------------------------------------------------------------------------------------
    # Block methods, batched over the block for the standard rows on a plane (block_rows); the
    # per-configuration defaults otherwise, and for the blocks of one of ``newton`` (block_of).
    # ------------------------------------------------------------------------------------------
    def create_block_data(self, m: int) -> BlockData:
        """Batched buffers (:class:`_Block`) where the rows are the standard ones and m > 1,
        else the default per-configuration ones."""
        if self.block_rows is None or m == 1:  # a block of one: the single rows are faster
            return super().create_block_data(m)
        # One BlockKinematics for every block size (rows 0 … m − 1 of it): a block's frames are
        # read before the next block is solved, and the memory stays that of the largest block.
        if self._block_kinematics is None or self._block_kinematics.H.shape[0] < m:
            self._block_kinematics = BlockKinematics(self.robot, max(m, self.max_block))
        return _Block(self._block_kinematics)

    @property
    def batched_blocks(self) -> bool:
        """With the standard rows on a plane (:mod:`~robotnik_pin.core.block_rows`)."""
        return self.block_rows is not None

    def prepare_block(self, Q: np.ndarray, inputs: Any) -> np.ndarray:
        """With the standard rows the mode prescribes the chassis' whole pose (p*, e*): the
        guesses' free-flyer is set to it (the chassis rows hold from the start, as the paper's
        DOF rows do), the predictor's guess is kept for the joints."""
        if self.block_rows is None:
            return Q
        grid = inputs if isinstance(inputs, MotionGrid) else None
        pos = grid.position if grid is not None else np.array([s.position for s in inputs])
        eul = grid.euler if grid is not None else np.array([s.euler for s in inputs])
        Q[:, :7] = self._root_of_chassis(pos, eul)
        return Q

    def _root_of_chassis(self, position: np.ndarray, euler: np.ndarray) -> np.ndarray:
        """The free-flyer coordinates (k, 7) that put the chassis frame (point 1) at the poses
        (position (k, 3), Z-Y-X angles (k, 3)): root = chassis · M₁⁻¹, M₁ the frame's placement."""
        half = 0.5 * euler
        cy, sy = np.cos(half[:, 0]), np.sin(half[:, 0])
        cp, sp = np.cos(half[:, 1]), np.sin(half[:, 1])
        cr, sr = np.cos(half[:, 2]), np.sin(half[:, 2])
        quat = np.stack((sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                         cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy), axis=1)
        out = np.empty((euler.shape[0], 7))
        out[:, :3], out[:, 3:] = position, quat
        if self._root_offset is None:  # point 1 is the root joint's frame
            return out
        Rm, tm = self._root_offset  # M₁⁻¹ = (Rmᵀ, −Rmᵀ tm): R_root = R₁Rmᵀ, p_root = p₁ − R_root·tm
        for i in range(out.shape[0]):
            R1 = pin.Quaternion(out[i, 6], *out[i, 3:6]).toRotationMatrix()
            Rr = R1 @ Rm.T
            out[i, :3] = position[i] - Rr @ tm
            out[i, 3:] = pin.Quaternion(Rr).coeffs()
        return out

    def update_block(self, block: BlockData, Q: np.ndarray, inputs: Any,
                     active: np.ndarray) -> None:
        """The frames of the active configurations (one ``BlockKinematics`` row each, by
        configuration index, so that a converged configuration's row stays at its solution)."""
        if not isinstance(block, _Block):
            super().update_block(block, Q, inputs, active)
            return
        grid = inputs if isinstance(inputs, MotionGrid) else _grid_of(inputs)
        rows = active.tolist()
        block.kin.update(Q, rows)
        block.active = active
        whole = len(rows) == grid.t.size
        assert self.block_rows is not None
        H, _ = self._frames(block, rows)
        block.extra.update(Q=Q, rows=rows, grid=grid, geo=self.block_rows.geometry(H),
                           sub=grid if whole else _Targets(grid, active))

    def _frames(self, block: _Block, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
        kin = block.kin
        if rows == list(range(len(rows))):
            return kin.H[:len(rows)], kin.J[:len(rows)]
        return kin.H[rows], kin.J[rows]

    def residual_block(self, block: BlockData, inputs: Any) -> np.ndarray:
        """Φ (k, 14) of the active configurations."""
        if not isinstance(block, _Block):
            return super().residual_block(block, inputs)
        assert self.block_rows is not None
        x = block.extra
        H, _ = self._frames(block, x["rows"])
        return self.block_rows.residual(H, x["Q"], x["sub"], x["geo"])

    def scale_block(self, block: BlockData, inputs: Any) -> np.ndarray:
        """Row scales (k, 14) of the active configurations."""
        if not isinstance(block, _Block):
            return super().scale_block(block, inputs)
        assert self.block_rows is not None
        x = block.extra
        H, _ = self._frames(block, x["rows"])
        return self.block_rows.scale(H, x["Q"], x["sub"], x["geo"])

    def factor_block(self, block: BlockData, rows: np.ndarray,
                     check: Sequence[bool]) -> tuple[Any, Sequence[float] | np.ndarray]:
        """LU (getrf) of each selected Φ_q (batched), the reciprocal condition where ``check``
        or where the pivots look suspicious (``Formulation.factor``'s rule)."""
        if not isinstance(block, _Block):
            return super().factor_block(block, rows, check)
        assert self.block_rows is not None
        x = block.extra
        sel = [x["rows"][j] for j in rows.tolist()]
        H, J = self._frames(block, sel)
        geo = x["geo"] if len(sel) == len(x["rows"]) else None
        # (LU, pivots) as Formulation.factor's: the default solve_block solves with them
        return factor_all(self.block_rows.jacobian(H, J, geo), check)

    def jacobian_block(self, block: BlockData, j: int) -> np.ndarray:
        """The dense Φ_q (14 × nv) of active configuration ``j``."""
        if not isinstance(block, _Block):
            return super().jacobian_block(block, j)
        assert self.block_rows is not None
        i = block.extra["rows"][j]
        return self.block_rows.jacobian(block.kin.H[i:i + 1], block.kin.J[i:i + 1])[0]

    def rates_block(self, block: BlockData, result: Any, inputs: Any, n: int, *,
                    jacobians: bool = False) -> BlockRates | None:
        """The rates of the first n configurations, batched: the joint limits, Φ_q (its LU once
        for both solves, the condition where the pivots look suspicious), v, then the drifts
        (``BlockKinematics.update_velocity``), γ and a; errors for the earliest configuration at
        fault, in the order of the one-at-a-time rates (limits, then a singular Φ_q)."""
        if not isinstance(block, _Block):
            return None
        assert self.block_rows is not None
        del jacobians
        if n == 0:  # the block's first configuration failed: solve_block raises its error
            empty = np.zeros((0, self.nv))
            return BlockRates(empty, empty, np.zeros(0), np.zeros(0))
        kin, br = block.kin, self.block_rows
        grid = inputs if isinstance(inputs, MotionGrid) else _grid_of(inputs)
        g = grid if n == grid.t.size else grid_rows(grid, slice(0, n))
        Q = np.array([p.q for p in result.positions[:n]])
        H, J = kin.H[:n], kin.J[:n]
        geo = br.geometry(H)
        jac = br.jacobian(H, J, geo)
        factors, rcond = factor_all(jac, [False] * n)
        out = np.any((Q[:, 7:] < self._lower) | (Q[:, 7:] > self._upper), axis=1)
        for i in np.flatnonzero(out | ~(rcond >= 1.0 / _COND_LIMIT)).tolist():
            if out[i]:
                self.check_limits(Q[i], float(g.t[i]))
            if not rcond[i] >= 1.0 / _COND_LIMIT:
                cond = math.inf if rcond[i] == 0.0 else 1.0 / rcond[i]
                raise SingularJacobianError(
                    f"singular Jacobian of the velocity problem (condition number ≈ {cond:.3e})",
                    rows=singular_rows(jac[i], self.row_names), q=Q[i], time=float(g.t[i]))
        phi_t = br.phi_t(g)
        V = np.array([lapack.dgetrs(*f, -b)[0] for f, b in zip(factors, phi_t, strict=True)])
        rows = list(range(n))
        kin.update_velocity(Q, V, rows)
        Vf = np.einsum("kfin,kn->kfi", J, V)
        gamma = br.gamma(H, Vf, kin.A0[:n], g, geo)
        A = np.array([lapack.dgetrs(*f, b)[0] for f, b in zip(factors, gamma, strict=True)])
        rv = np.abs(np.einsum("kin,kn->ki", jac, V) + phi_t).max(axis=1)
        ra = np.abs(np.einsum("kin,kn->ki", jac, A) - gamma).max(axis=1)
        return BlockRates(V, A, rv, ra)

    def _joint_of_q(self, iq: int) -> str:
        for jid in range(1, self.model.njoints):
            if self.model.joints[jid].idx_q == iq:
                return str(self.model.names[jid])
        return f"q[{iq}]"


class _Block(BlockData):
    """Block buffers of the batched Pinocchio formulation: its :class:`BlockKinematics`."""

    def __init__(self, kin: BlockKinematics) -> None:
        super().__init__()
        self.kin = kin


class _Targets:
    """The rows ``rows`` of a grid's position targets, what Φ and the row scales read (the
    Newton iterations' active configurations; fewer copies than a whole grid's rows)."""

    __slots__ = ("euler", "position", "wheel_angles")

    def __init__(self, grid: MotionGrid, rows: np.ndarray) -> None:
        self.position = grid.position[rows]
        self.euler = grid.euler[rows]
        self.wheel_angles = grid.wheel_angles[rows]


def _grid_of(samples: Sequence[MotionSample]) -> MotionGrid:
    """Samples stacked as a grid (row i = samples[i])."""
    return MotionGrid(*(np.array([getattr(s, f) for s in samples],
                                 dtype=object if f == "mode" else None) for f in GRID_FIELDS))


#: The points (0-based) of the frames the table keeps: the chassis (1) and the wheels (6–9).
_KEPT_POINTS = [0, 5, 6, 7, 8]


class FrameTable:
    """The table of a Pinocchio run (and of a springs run, ``spring_formulation``): per
    configuration, the placements H (5, 4, 4), Jacobians J (5, 6, nv) and drift accelerations
    A0 (5, 6) of the frames of the chassis and the wheels at (q, v) of the kinematics (the
    constraints' own frames); per chunk, their points' velocities
    J·v and accelerations J·a + A0, the rocker CMs 2–5 by rigid-body transport from the chassis
    (:func:`~robotnik_pin.core.points.rocker_point_kinematics`), the contact points 10–17 and the
    paper's table (angles unwrapped across chunks). The buffers hold ``block − 1`` rows past the
    chunk (:class:`~robotnik_pin.core.formulation.TableBuilder`)."""

    def __init__(self, form: PinocchioFormulation, times: np.ndarray, rows: int,
                 block: int, *, slip_columns: bool | None = None) -> None:
        """``slip_columns``: add the wheels' slip (:data:`~robotnik_pin.core.points.SLIP_COLUMNS`;
        default: for a wheel-driven plan)."""
        self.kin = form.kinematics
        if slip_columns if slip_columns is not None else form.plan.planar is not None:
            self.column_names = SLIP_COLUMNS
            self.columns = self._slip_columns
        self._pk: PointKinematics | None = None
        self.frames = [0, *range(self.kin.wheel_rows.start, self.kin.wheel_rows.stop)]
        self.all = len(self.kin.frames) == len(self.frames)  # no rocker frames in between
        self.robot, self.terrain = form.robot, form.terrain
        self.dt = float(times[1] - times[0]) if times.size > 1 else None
        self.extra = block - 1
        size = rows + self.extra
        nf = len(self.frames)
        self.H = np.zeros((size, nf, 4, 4))
        self.J = np.zeros((size, nf, 6, form.nv))
        self.A0 = np.zeros((size, nf, 6))
        self.unwrappers: dict[str, AngleUnwrapper] = {}

    def keep(self, row: int, block: BlockData, i: int, count: int) -> None:
        if isinstance(block, _Block):  # the batched block's frames (chassis and wheels)
            bk, dst, src = block.kin, slice(row, row + count), slice(i, i + count)
            self.H[dst], self.J[dst], self.A0[dst] = bk.H[src], bk.J[src], bk.A0[src]
            return
        kin = self.kin
        if self.all:
            self.H[row], self.J[row], self.A0[row] = kin.H, kin.J, kin.A0
        else:
            f = self.frames
            self.H[row], self.J[row], self.A0[row] = kin.H[f], kin.J[f], kin.A0[f]

    def __call__(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        pk = points_from_frames(self.H[:n], self.J[:n], self.A0[:n], v, a, _KEPT_POINTS)
        rocker_point_kinematics(self.robot, pk, q, v, a)  # points 2–5 of the chunk
        contact_point_kinematics(self.robot, self.terrain, pk)  # points 10–17 of the chunk
        if self.extra:  # the rows a block kept past the chunk: the next chunk's first
            for X in (self.H, self.J, self.A0):
                X[:self.extra] = X[n:n + self.extra]
        self._pk = pk
        return points_table(pk, self.dt, unwrappers=self.unwrappers, contact_orientations=True)

    def _slip_columns(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """(n, 8) the wheels' slip of the chunk just tabled (:func:`wheel_slip`)."""
        del n, q, v, a
        assert self._pk is not None
        return wheel_slip(self._pk)
