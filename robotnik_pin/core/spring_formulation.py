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
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from robotnik_pin.core.formulation import (
    BlockData,
    BlockRates,
    Formulation,
    FormulationData,
    factor_all,
    grid_rows,
)
from robotnik_pin.core.kinematics import BlockKinematics
from robotnik_pin.core.pinocchio_formulation import BLOCK, FrameTable
from robotnik_pin.core.solvers import singular_rows
from robotnik_pin.core.statics import (
    FORCE_NAMES,
    LiftOffError,
    SpringClosure,
    spring_frames,
    static_sample,
)
from robotnik_pin.exceptions import GroundReachError, SingularJacobianError
from robotnik_pin.motion.modes import PATH_PLAN, ChassisPlan, MotionGrid, MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.rotations import cross, matrix_from_angles, omega_from_rates

__all__ = ["FORCE_COLUMNS", "SpringFormulation", "ground_targets"]

_ARG1 = pin.ArgumentPosition.ARG1
_WHEELS = (6, 7, 8, 9)
_CONTACTS = (10, 11, 12, 13)
#: The extra columns of a springs run (N, N·m): per contact point 10–13 the normal force fz,
#: the longitudinal force fx (along the tyre's heading in the tangent plane) and the lateral
#: force fy (to the left in the tangent plane); the driving torques of wheels 6–9 (zero on a
#: rear drive's free front wheels); the spring torques on rockers 2–5.
FORCE_COLUMNS = (*(f"fz_{c}" for c in _CONTACTS), *(f"fx_{c}" for c in _CONTACTS),
                 *(f"fy_{c}" for c in _CONTACTS), *(f"torque_{w}" for w in _WHEELS),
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


def ground_targets_grid(grid: MotionGrid, cm_height: float) -> MotionGrid:
    """:func:`ground_targets` of every row of a grid (rows whose angles are not finite keep
    their targets, as there)."""
    e = grid.euler
    c = matrix_from_angles(e, "zyx")[..., 2]
    w, al = omega_from_rates(e, grid.euler_rate, grid.euler_acceleration, "zyx")
    assert al is not None
    cd = cross(w, c)
    cdd = cross(al, c) + cross(w, cd)
    keep = ~np.all(np.isfinite(e), axis=1)[:, None]
    h = cm_height
    return dataclasses.replace(
        grid, position=np.where(keep, grid.position, grid.position - h * c),
        velocity=np.where(keep, grid.velocity, grid.velocity - h * cd),
        acceleration=np.where(keep, grid.acceleration, grid.acceleration - h * cdd))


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
        slip = self.rolling and robot.params.slip_model != "ideal"
        self.closure = SpringClosure(robot, terrain, stiffness=stiffness, drivers=plan.drivers,
                                     rolling=self.rolling, free_front=plan.free_front, slip=slip)
        self.separate_velocity = self.rolling
        self.velocity_row_names = self.closure.velocity_row_names
        #: The closure's kinematics (the loop reads the integrated pose from it).
        self.kinematics = self.closure.kin
        self.nq = robot.nq + len(FORCE_NAMES)
        self.nv = robot.nv + len(FORCE_NAMES)
        self.row_names = self.closure.row_names
        #: Path-driven plans go in blocks of up to BLOCK configurations (batched: the closure's
        #: block rows); the wheel-driven mode integrates one configuration at a time.
        self.max_block = BLOCK if self.closure.block_rows is not None else 1
        #: Blocks grow while Newton takes up to three iterations: the closure's per-block calls
        #: cost more than the few extra iterations of a longer predictor reach.
        self.block_growth_iterations = 3
        self._frames = spring_frames(robot)
        self._block_kinematics: BlockKinematics | None = None
        self._cached_targets: tuple[MotionSample, MotionSample] | None = None
        self._cached_grid: tuple[MotionGrid, MotionGrid] | None = None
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
        return _SpringTable(self, times, rows, block)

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
        data.phi[11:] = c._equilibrium(s)[0]
        data.jacobian[:] = 0.0
        data.jacobian[:11, :self.robot.nv] = c.kinematic.jacobian(s.kin, t)
        data.jacobian[11:] = c._equilibrium_jacobian(s)[0]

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
            data.velocity_jacobian[11:] = self.closure._equilibrium_jacobian(s)[0]
        data.phi_t[:11] = kv.phi_t(s.kin, t)
        data.phi_t[11:] = self.closure._equilibrium_phi_t(s)[0]

    def calc_gamma(self, data: FormulationData, v: np.ndarray, sample: MotionSample) -> None:
        s = self._state(data, sample)
        t = self._targets(sample)
        v = np.asarray(v, dtype=float)
        rt = self.closure._single_rates(s, v[:self.robot.nv])
        data.gamma[:11] = self.closure.kinematic_velocity.gamma(s.kin, t)
        data.gamma[11:] = self.closure._equilibrium_gamma(s, rt, v[None])[0]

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

    # ------------------------------------------------------------------------------------------
    # Block methods (path-driven plans): the Pinocchio calls per configuration into a
    # BlockKinematics of the closure's 13 frames, every row batched over the block
    # (SpringClosure.block_*); a block of one takes the single-configuration methods.
    # ------------------------------------------------------------------------------------------
    def create_block_data(self, m: int) -> BlockData:
        """Batched buffers (:class:`_SpringBlock`) for m > 1 on a path-driven plan."""
        if self.max_block == 1 or m == 1:
            return super().create_block_data(m)
        if self._block_kinematics is None or self._block_kinematics.H.shape[0] < m:
            self._block_kinematics = BlockKinematics(self.robot, max(m, self.max_block),
                                                     self._frames)
        return _SpringBlock(self._block_kinematics)

    @property
    def batched_blocks(self) -> bool:
        """On a path-driven plan (the closure's block rows)."""
        return self.max_block > 1

    def _grid_targets(self, grid: MotionGrid) -> MotionGrid:
        """:func:`ground_targets_grid` of a block's grid, once per grid."""
        cached = self._cached_grid
        if cached is not None and cached[0] is grid:
            return cached[1]
        targets = ground_targets_grid(grid, self.robot.params.cm_height)
        self._cached_grid = (grid, targets)
        return targets

    def _block_state(self, block: _SpringBlock, Q: np.ndarray, rows: list[int],
                     targets: MotionGrid) -> tuple[Any, np.ndarray, np.ndarray]:
        """The closure's batched state of configurations ``rows`` at Q (their frames read from
        the block's kinematics), the rim angles kept per row as the next warm start."""
        kin = block.kin
        H, J = kin.H[rows], kin.J[rows]
        st = self.closure.block_state(Q, H, J, targets, start=block.start[rows])
        if st.geo.angles is not None:
            block.start[rows] = st.geo.angles.reshape(len(rows), 4)
        return st, H, J

    def update_block(self, block: BlockData, Q: np.ndarray, inputs: Any,
                     active: np.ndarray) -> None:
        """The frames of the active configurations (Pinocchio, one kinematics row each, by
        configuration index), then their batched state and Φ."""
        if not isinstance(block, _SpringBlock):
            super().update_block(block, Q, inputs, active)
            return
        rows = active.tolist()
        block.kin.update(Q[:, :self.robot.nq], rows)
        block.active = active
        targets = self._grid_targets(inputs)
        sub = targets if len(rows) == targets.t.size else grid_rows(targets, active)
        st, H, J = self._block_state(block, Q, rows, sub)
        if block.extra.get("inputs") is not inputs:  # a new solve: its states from here on
            block.history = []
        block.history.append((active.copy(), st))
        block.extra.update(st=st, H5=H[:, :5], J5=J[:, :5], sub=sub, jac=None, inputs=inputs,
                           phi=self.closure.block_residual(st, H[:, :5], sub))

    def _block_jacobian(self, block: _SpringBlock) -> np.ndarray:
        x = block.extra
        if x["jac"] is None:
            x["jac"] = self.closure.block_jacobian(x["st"], x["H5"], x["J5"])
        return np.asarray(x["jac"])

    def residual_block(self, block: BlockData, inputs: Any) -> np.ndarray:
        """Φ (k, 21) of the active configurations."""
        if not isinstance(block, _SpringBlock):
            return super().residual_block(block, inputs)
        return np.asarray(block.extra["phi"])

    def scale_block(self, block: BlockData, inputs: Any) -> np.ndarray:
        """Row scales (k, 21) of the active configurations."""
        if not isinstance(block, _SpringBlock):
            return super().scale_block(block, inputs)
        x = block.extra
        return self.closure.block_scale(x["st"], x["H5"], x["sub"])

    def factor_block(self, block: BlockData, rows: np.ndarray,
                     check: Sequence[bool]) -> tuple[Any, Sequence[float] | np.ndarray]:
        """LU of each selected Φ_x (batched rows), the condition where asked or suspicious."""
        if not isinstance(block, _SpringBlock):
            return super().factor_block(block, rows, check)
        return factor_all(self._block_jacobian(block)[rows], check)

    def jacobian_block(self, block: BlockData, j: int) -> np.ndarray:
        """The dense Φ_x (21 × 21) of active configuration ``j``."""
        if not isinstance(block, _SpringBlock):
            return super().jacobian_block(block, j)
        return self._block_jacobian(block)[j]

    def rates_block(self, block: BlockData, result: Any, inputs: Any, n: int, *,
                    jacobians: bool = False) -> BlockRates | None:
        """The rates of the first n configurations, batched: their state at the solutions (the
        kinematics rows hold them), the limits and lift-off, Φ_x (one LU for both solves), v,
        the drifts (``BlockKinematics.update_velocity``), γ and a; the forces kept for the
        table. Errors for the earliest configuration at fault, as one at a time."""
        if not isinstance(block, _SpringBlock):
            return None
        del jacobians
        if n == 0:  # the block's first configuration failed: solve_block raises its error
            empty = np.zeros((0, self.nv))
            return BlockRates(empty, empty, np.zeros(0), np.zeros(0))
        c, kin = self.closure, block.kin
        targets = self._grid_targets(inputs)
        g = targets if n == targets.t.size else grid_rows(targets, slice(0, n))
        Q = np.array([p.q for p in result.positions[:n]])
        rows = list(range(n))
        st = _converged_state(block.history, n)  # each configuration's last Newton state
        H, J = kin.H[:n], kin.J[:n]  # (the kinematics rows hold the same iterates)
        H5, J5 = H[:, :5], J[:, :5]
        jac = c.block_jacobian(st, H5, J5)
        factors, rcond = factor_all(jac, [False] * n)
        nq = self.robot.nq
        joints = Q[:, 7:nq]
        out = (np.any((joints < self._lower) | (joints > self._upper), axis=1)
               | np.any(Q[:, nq:nq + 4] < 0.0, axis=1))
        for i in np.flatnonzero(out | ~(rcond >= 1e-12)).tolist():
            if out[i]:
                self.check_limits(Q[i], float(g.t[i]))
            cond = math.inf if rcond[i] == 0.0 else 1.0 / rcond[i]
            raise SingularJacobianError(
                f"singular Jacobian of the velocity problem (condition number ≈ {cond:.3e})",
                rows=singular_rows(jac[i], self.row_names), q=Q[i], time=float(g.t[i]))
        phi_t = c.block_phi_t(st, g)
        V = np.array([lapack.dgetrs(*f, -b)[0] for f, b in zip(factors, phi_t, strict=True)])
        nv = self.robot.nv
        kin.update_velocity(Q[:, :nq], V[:, :nv], rows)
        Vf = np.einsum("kfin,kn->kfi", J, V[:, :nv])
        gamma = c.block_gamma(st, H5, Vf, kin.A0[:n], V, g)
        A = np.array([lapack.dgetrs(*f, b)[0] for f, b in zip(factors, gamma, strict=True)])
        rv = np.abs(np.einsum("kin,kn->ki", jac, V) + phi_t).max(axis=1)
        ra = np.abs(np.einsum("kin,kn->ki", jac, A) - gamma).max(axis=1)
        block.forces = c.force_columns(st)
        return BlockRates(V, A, rv, ra)

    def forces(self, q: np.ndarray) -> np.ndarray:
        """The :data:`FORCE_COLUMNS` at x = (q, f̂) (N, N·m): geometry and f̂ only."""
        n = self.robot.nq
        return self.forces_of(self.closure._state(q[:n], q[n:], static_sample()))

    def forces_of(self, s: Any) -> np.ndarray:
        """The :data:`FORCE_COLUMNS` of a single closure state (the one a solve left)."""
        return self.closure.force_columns(s)[0]


def _converged_state(history: list[tuple[np.ndarray, Any]], n: int) -> Any:
    """The state of configurations 0 … n − 1 of a block at their last Newton update (the
    iterate that converged): from the (active, state) pairs of the solve, the latest holding
    each configuration."""
    owner = np.full(n, -1)
    pos = np.zeros(n, dtype=np.intp)
    for e in range(len(history) - 1, -1, -1):
        active = history[e][0]
        free = (active < n) & (owner[np.minimum(active, n - 1)] < 0)
        owner[active[free]], pos[active[free]] = e, np.flatnonzero(free)
        if owner.min() >= 0:
            break
    assert owner.min() >= 0, "a configuration without a Newton state"
    entries = np.unique(owner)
    if entries.size == 1 and np.array_equal(pos, np.arange(n)):
        st = history[int(entries[0])][1]
        return st if st.f.shape[0] == n else st.take(np.arange(n))
    parts, order = [], []
    for e in entries.tolist():
        mine = np.flatnonzero(owner == e)
        parts.append(history[e][1].take(pos[mine]))
        order.append(mine)
    joined = parts[0].join(parts)
    return joined.take(np.argsort(np.concatenate(order)))


class _SpringBlock(BlockData):
    """Block buffers of the batched springs closure: its :class:`BlockKinematics` (the 13
    frames of :func:`~robotnik_pin.core.statics.spring_frames`), the rim angles of each row's
    last contact (warm starts), the forces of the last rates."""

    def __init__(self, kin: BlockKinematics) -> None:
        super().__init__()
        self.kin = kin
        self.start = np.full((kin.H.shape[0], 4), np.nan)
        self.forces = np.zeros((0, len(FORCE_COLUMNS)))
        #: (active configurations, their state) of each update of the current solve
        self.history: list[tuple[np.ndarray, Any]] = []


class _SpringTable(FrameTable):
    """The table of a springs run: the Pinocchio table of q (the frames of the chassis and the
    wheels kept per configuration, the 17 points per chunk), and the forces (:meth:`columns`;
    the buffers hold ``block − 1`` rows past the chunk)."""

    column_names = FORCE_COLUMNS

    def __init__(self, form: SpringFormulation, times: np.ndarray, rows: int,
                 block: int = 1) -> None:
        super().__init__(form, times, rows, block, slip_columns=False)  # type: ignore[arg-type]
        self.form = form
        self.nq, self.nv = form.robot.nq, form.robot.nv
        self.J = np.zeros((*self.J.shape[:3], self.nv))  # Jacobians of q's tangent only
        self.F = np.zeros((rows + self.extra, len(FORCE_COLUMNS)))

    def keep(self, row: int, block: BlockData, i: int, count: int) -> None:
        """The frames and forces of the solved configurations (a block's, or the single
        kinematics' at (q, v) and the state its solve left)."""
        if isinstance(block, _SpringBlock):
            bk, dst, src = block.kin, slice(row, row + count), slice(i, i + count)
            self.H[dst], self.J[dst], self.A0[dst] = bk.H[src, :5], bk.J[src, :5], bk.A0[src, :5]
            self.F[dst] = block.forces[src]
            return
        super().keep(row, block, i, count)
        for j in range(count):
            self.F[row + j] = self.form.forces_of(block.datas[i + j].extra["state"])

    def __call__(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        nq, nv = self.nq, self.nv
        return super().__call__(n, q[:, :nq], v[:, :nv], a[:, :nv])

    def columns(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """(n, len(FORCE_COLUMNS)) the forces and torques of the chunk's configurations."""
        del q, v, a
        out = self.F[:n].copy()
        if self.extra:
            self.F[:self.extra] = self.F[n:n + self.extra]
        return out
