"""Forces along a solved trajectory: inverse dynamics on Pinocchio and the contact split.

docs/dynamics.md derives every step. At each instant (q, v, a) of a trajectory:

1. τ_id = ``pin.rnea(q, v, a)``, the generalised forces the motion needs (gravity included);
2. the balance (B): Σ_i J_Aᵢᵀ (λ_i n_i + F_i t_i + L_i l_i) + S_w τ_w + E w = τ_id − S_r τ_s,
   with the contact forces in the surface's frame at the four contacts A_i, the driven wheels'
   motor torques τ_w, the springs and dampers τ_s = −k(α − α⁰) − cα̇ on the rockers, and the
   closure wrench w (a force along the chassis' z axis and moments about its x and y axes: what
   a kinematic closure such as the paper's height, roll and pitch law needs beyond the springs)
   (14 rows; 17 unknowns for a ``rear`` drive, 19 for ``awd``);
3. the split: the x that satisfies (B) and whose tangential forces are closest to the friction
   law (μλ̂·d from the slip velocities, regularised Coulomb), one equality-constrained least
   squares per instant, the weights at the solution's own loads λ̂ (a fixed point).

:class:`ContactDynamics` does this for stacked instants; :func:`forces` for a whole
:class:`~robotnik_pin.core.trajectory.Trajectory` → :class:`ForceTable` (``to_frame()``: a
DataFrame; ``events()``: the infeasible intervals).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from robotnik_pin.core.statics import FORCE_NAMES, rest_loads, slip_geometry
from robotnik_pin.exceptions import ConvergenceError, InputError
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import FlatTerrain, Terrain
from robotnik_pin.util.rotations import cross

if TYPE_CHECKING:
    import pandas as pd

    from robotnik_pin.core.trajectory import Trajectory

__all__ = [
    "CHECKS",
    "FORCE_TABLE_COLUMNS",
    "ContactDynamics",
    "EventLog",
    "FeasibilityEvent",
    "ForceTable",
    "check_state",
    "check_values",
    "forces",
    "friction_law",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WHEELS = (6, 7, 8, 9)
_ROCKERS = (2, 3, 4, 5)
#: Normal loads below this fraction of the weight count as this much in the split's weights.
LOAD_FLOOR = 0.01
#: The fixed point of the weights: stop when the loads move less than this (fraction of W).
FIXED_POINT_TOL = 1e-12
#: ... or, where the KKT solve's round-off stops Newton short of that, once the loads move by
#: less than this and no longer shrink (the last digits of an ill-conditioned contact).
FIXED_POINT_FLOOR = 1e-9
FIXED_POINT_ITERATIONS = 30
#: The warm start of the fixed point: the instants in blocks of this many, the fixed point
#: solved first at each block's ends, interpolated inside (an instant's forces depend on its block
#: at round-off, so :func:`forces` cuts its chunks at multiples of it).
WARM_STRIDE = 16
#: The springs closure's force unknowns after q in its state.
SPRING_FORCES = len(FORCE_NAMES)
#: The columns of the forces table (docs/dynamics.md §3).
FORCE_TABLE_COLUMNS = (
    "t",
    *(f"normal_{w}" for w in _WHEELS), *(f"longitudinal_{w}" for w in _WHEELS),
    *(f"lateral_{w}" for w in _WHEELS), *(f"torque_{w}" for w in _WHEELS),
    *(f"spring_torque_{j}" for j in _ROCKERS), "closure_force", "closure_moment_x",
    "closure_moment_y", *(f"power_{w}" for w in _WHEELS), "power",
    *(f"friction_use_{w}" for w in _WHEELS), "feasible",
)
#: The checks of an instant, in the order of :attr:`ForceTable.flags`' second axis.
CHECKS = ("lift_off", "friction", "motor")


@dataclass(frozen=True)
class FeasibilityEvent:
    """An interval of instants where one wheel fails one check.

    Attributes:
        check: ``lift_off`` (λ < 0), ``friction`` (|(F, L)| > μλ) or ``motor`` (|τ| above the
            motor's limit).
        wheel: The wheel (6..9).
        t_start, t_end: First and last time of the interval (s).
        samples: Instants in it.
        worst: The worst value: the normal force (N), the friction use |(F, L)|/(μλ) or the
            torque (N·m); t_worst: its time.
        limit: What the check allows (0 N, 1, the torque limit).
    """

    check: str
    wheel: int
    t_start: float
    t_end: float
    samples: int
    worst: float
    t_worst: float
    limit: float

    def line(self) -> str:
        """One line of the ``--forces`` summary."""
        what = {"lift_off": f"normal force {self.worst:.4g} N < 0 (lifts off)",
                "friction": f"needs {self.worst:.3g}× the friction μλ",
                "motor": f"torque {self.worst:.4g} N·m beyond the motor's {self.limit:g} N·m"}
        span = (f"t = {self.t_start:.4g} s" if self.samples == 1
                else f"t = {self.t_start:.4g}…{self.t_end:.4g} s ({self.samples} instants)")
        return f"  wheel {self.wheel}, {span}: {what[self.check]} (worst at {self.t_worst:.4g} s)"


class EventLog:
    """The infeasible intervals of a run, merged across chunks (bounded by the number of
    intervals, not of instants)."""

    def __init__(self, limit: float) -> None:
        self.limit = limit
        self.events: list[FeasibilityEvent] = []
        self._open: dict[tuple[int, int], list[float]] = {}  # (check, wheel) → interval state
        self._last = -1

    def add(self, start: int, t: np.ndarray, flags: np.ndarray, values: np.ndarray) -> None:
        """Instants ``start … start + len(t) − 1``: flags (k, 3, 4), values (k, 3, 4)."""
        if start != self._last + 1:
            self.close()
        for c in range(len(CHECKS)):
            for i in range(4):
                col = flags[:, c, i]
                key = (c, i)
                if not col.any():
                    if key in self._open:
                        self._emit(key)
                    continue
                idx = np.flatnonzero(col)
                # runs of consecutive instants
                breaks = np.flatnonzero(np.diff(idx) > 1)
                starts = np.concatenate([[0], breaks + 1])
                ends = np.concatenate([breaks, [idx.size - 1]])
                for s, e in zip(starts, ends, strict=True):
                    lo, hi = int(idx[s]), int(idx[e])
                    if lo > 0 and key in self._open:
                        self._emit(key)
                    seg = values[lo:hi + 1, c, i]
                    j = int(np.argmin(seg)) if c == 0 else int(np.argmax(np.abs(seg)))
                    worst, tw = float(seg[j]), float(t[lo + j])
                    if key in self._open:  # continues from the previous chunk
                        st = self._open[key]
                        better = worst < st[3] if c == 0 else abs(worst) > abs(st[3])
                        st[1], st[2] = float(t[hi]), st[2] + hi - lo + 1
                        if better:
                            st[3], st[4] = worst, tw
                    else:
                        self._open[key] = [float(t[lo]), float(t[hi]), hi - lo + 1, worst, tw]
                    if hi < t.size - 1:
                        self._emit(key)
        self._last = start + t.size - 1

    def _emit(self, key: tuple[int, int]) -> None:
        t0, t1, n, worst, tw = self._open.pop(key)
        c, i = key
        limit = (0.0, 1.0, self.limit)[c]
        self.events.append(FeasibilityEvent(CHECKS[c], _WHEELS[i], t0, t1, int(n), worst, tw,
                                            limit))

    def close(self) -> list[FeasibilityEvent]:
        """Close the open intervals; the events in time order."""
        for key in list(self._open):
            self._emit(key)
        self.events.sort(key=lambda e: (e.t_start, e.wheel, e.check))
        return self.events


@dataclass
class ForceTable:
    """The forces of a trajectory (docs/dynamics.md §3).

    Attributes:
        t: (N,) times (s).
        normal, longitudinal, lateral: (N, 4) λ, F, L of wheels 6..9 in the surface's frame (N).
        torque: (N, 4) driving torques about the axles (N·m; 0 on free wheels).
        spring_torque: (N, 4) −k(α − α⁰) − cα̇ on rockers 2..5 (N·m).
        closure: (N, 3) the closure wrench w on the chassis: a force along its z axis (N) and
            moments about its x and y axes through its CM (N·m).
        power: (N, 4) motor powers τ·ω (W).
        friction_use: (N, 4) |(F, L)|/(μλ) (inf where λ ≤ 0).
        flags: (N, 3, 4) booleans: the checks :data:`CHECKS` that fail, per wheel.
        generalized: (N, 14) τ_id = rnea(q, v, a).
        torque_limit: The motors' limit (N·m).
        drive: ``rear`` or ``awd``.
    """

    t: np.ndarray
    normal: np.ndarray
    longitudinal: np.ndarray
    lateral: np.ndarray
    torque: np.ndarray
    spring_torque: np.ndarray
    closure: np.ndarray
    power: np.ndarray
    friction_use: np.ndarray
    flags: np.ndarray
    generalized: np.ndarray
    torque_limit: float
    drive: str
    _events: list[FeasibilityEvent] | None = field(default=None, repr=False)

    @property
    def feasible(self) -> np.ndarray:
        """(N,) every check of the instant holds."""
        return np.asarray(~self.flags.any(axis=(1, 2)))

    def array(self) -> np.ndarray:
        """(N, len(FORCE_TABLE_COLUMNS)) the table's numbers in column order."""
        return np.column_stack([
            self.t, self.normal, self.longitudinal, self.lateral, self.torque,
            self.spring_torque, self.closure, self.power,
            self.power.sum(axis=1), self.friction_use, self.feasible.astype(float)])

    def to_frame(self) -> pd.DataFrame:
        """The table as a DataFrame (columns :data:`FORCE_TABLE_COLUMNS`, ``feasible`` bool)."""
        import pandas as pd

        df = pd.DataFrame(self.array(), columns=list(FORCE_TABLE_COLUMNS))
        df["feasible"] = df["feasible"].astype(bool)
        return df

    def events(self) -> list[FeasibilityEvent]:
        """The infeasible intervals, per check and wheel, in time order."""
        if self._events is None:
            log = EventLog(self.torque_limit)
            log.add(0, self.t, self.flags, check_values(self))
            self._events = log.close()
        return self._events

    def take(self, rows: np.ndarray) -> ForceTable:
        """The instants ``rows`` (a mask or indices) as a table."""
        cut: dict[str, Any] = {name: getattr(self, name)[rows] for name in _ARRAYS}
        return ForceTable(**cut, torque_limit=self.torque_limit, drive=self.drive)

    @staticmethod
    def concatenate(parts: Sequence[ForceTable]) -> ForceTable:
        """The tables of consecutive chunks as one."""
        first = parts[0]
        cat: dict[str, Any] = {name: np.concatenate([getattr(p, name) for p in parts])
                               for name in _ARRAYS}
        return ForceTable(**cat, torque_limit=first.torque_limit, drive=first.drive)


_ARRAYS = ("t", "normal", "longitudinal", "lateral", "torque", "spring_torque", "closure",
           "power", "friction_use", "flags", "generalized")


def check_values(ft: ForceTable) -> np.ndarray:
    """(N, 3, 4) the value each check reads: λ, the friction use, τ."""
    return np.stack([ft.normal, ft.friction_use, ft.torque], axis=1)


class ContactDynamics:
    """Inverse dynamics and the contact split of the robot on a terrain (module docstring).

    Args:
        robot: The robot (its parameters give k, c, μ, v_ε, the drive configuration and the
            motor limit).
        terrain: The ground the trajectory was solved on (default flat, z = 0).
    """

    def __init__(self, robot: RobotModel, terrain: Terrain | None = None) -> None:
        self.robot = robot
        self.terrain = terrain if terrain is not None else FlatTerrain()
        p = robot.params
        self.model = robot.model
        self.data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.radius = p.wheel_radius
        self.mu, self.v_eps = p.friction_coefficient, p.friction_slip_velocity
        self.stiffness, self.damping = p.rocker_spring_stiffness, p.rocker_damping
        self.torque_limit = p.motor_torque_limit
        self.drive = p.drive_configuration
        self.wheel_frames = [c.wheel_frame for c in robot.corners]
        self.wheel_v = np.array([c.wheel_v for c in robot.corners])
        self.rocker_v = np.array([c.rocker_v for c in robot.corners])
        self.rocker_q = np.array([c.rocker_q for c in robot.corners])
        #: Corner indices (0..3 for wheels 6..9) of the driven wheels.
        self.driven = np.array([0, 1, 2, 3] if self.drive == "awd" else [0, 2])
        self.mass = float(sum(i.mass for i in self.model.inertias))
        self.weight = self.mass * float(np.linalg.norm(self.model.gravity.linear))
        self.length = float(p.wheelbase)
        #: With a constant-expansion slip map (icr), its treads' slip per unit yaw rate along
        #: the heading (4,) (statics.slip_geometry); None: the trajectory's own (ideal, power).
        self.tread_slip = (slip_geometry(robot)[:, 0] if p.slip_model == "icr" else None)
        loads, torques = rest_loads(robot)
        self.rest_loads = loads
        #: Neutral angles α⁰ (the rest geometry is the equilibrium on flat ground); none without
        #: a spring.
        self.neutral = torques / self.stiffness if self.stiffness > 0 else np.zeros(4)
        nd = self.driven.size
        self.nx = 12 + nd + 3
        # Scaling: rows of τ_id (free-flyer linear: N; angular and joints: N·m), unknowns
        # (forces N, torques and moments N·m) → O(1).
        W, Wl = self.weight, self.weight * self.length
        self.row_scale = np.full(self.nv, 1.0 / Wl)
        self.row_scale[:3] = 1.0 / W
        self.col_scale = np.concatenate([np.full(12, W), np.full(nd, Wl), [W, Wl, Wl]])

    # -- kinematics --------------------------------------------------------------------------
    def _frames(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """τ_id (k, nv), the wheels' placements (k, 4, 4, 4) and Jacobians (k, 4, 6, nv), the
        chassis' angular Jacobian (k, 3, nv) (world)."""
        m, d = self.model, self.data
        k = Q.shape[0]
        tau = np.empty((k, self.nv))
        H = np.empty((k, 4, 4, 4))
        J = np.empty((k, 4, 6, self.nv))
        Jc = np.empty((k, 3, self.nv))
        chassis = self.robot.chassis_frame
        for r in range(k):
            q = Q[r]
            pin.computeJointJacobians(m, d, q)
            pin.updateFramePlacements(m, d)
            for i, f in enumerate(self.wheel_frames):
                H[r, i] = d.oMf[f].homogeneous
                J[r, i] = pin.getFrameJacobian(m, d, f, _LWA)
            Jc[r] = pin.getFrameJacobian(m, d, chassis, _LWA)[3:]
            tau[r] = pin.rnea(m, d, q, V[r], A[r])
        return tau, H, J, Jc

    def evaluate(self, t: np.ndarray, Q: np.ndarray, V: np.ndarray, A: np.ndarray
                 ) -> ForceTable:
        """The forces at stacked instants: t (k,), Q (k, 15), V and A (k, 14) (or a springs
        closure's state, which carries its seven force unknowns after q and v: only the first
        nq, nv are read).

        Raises:
            InputError: non-finite or misshapen inputs (naming the instant).
            ConvergenceError: the split's weights did not reach their fixed point.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        V = np.atleast_2d(np.asarray(V, dtype=float))
        A = np.atleast_2d(np.asarray(A, dtype=float))
        k = t.size
        for name, X, n in (("q", Q, self.nq), ("v", V, self.nv), ("a", A, self.nv)):
            if X.shape[0] != k or X.shape[1] not in (n, n + SPRING_FORCES):
                raise InputError(f"{name} must be ({k}, {n}) or, a springs closure's state, "
                                 f"({k}, {n + SPRING_FORCES}), got {X.shape}", name=name)
            bad = ~np.isfinite(X[:, :n]).all(axis=1)
            if bad.any():
                raise InputError(f"{name} is not finite at t = {t[np.argmax(bad)]:g} s",
                                 name=name)
        Q, V, A = Q[:, :self.nq], V[:, :self.nv], A[:, :self.nv]
        tau, H, J, Jc = self._frames(Q, V, A)
        B = H[:, :, :3, 3]
        axis = H[:, :, :3, 1]
        geo = self.terrain.disc_contact(B.reshape(-1, 3), axis.reshape(-1, 3), self.radius,
                                        labels=tuple(f"wheel {w}" for w in _WHEELS) * k)
        Ap = geo.point.reshape(k, 4, 3)
        n = geo.normal.reshape(k, 4, 3)
        tvec = cross(axis, n)
        tvec /= np.linalg.norm(tvec, axis=-1, keepdims=True)
        lvec = cross(n, tvec)
        r = Ap - B
        # J_A = J_B − [r]× J_ω: column j of [r]× J_ω is r × J_ω[:, j]
        Jw = J[:, :, 3:]
        JA = J[:, :, :3] - cross(r[..., None, :], np.swapaxes(Jw, -1, -2)).swapaxes(-1, -2)
        vmat = np.einsum("kicj,kj->kic", JA, V)
        slide = np.stack([np.sum(vmat * tvec, axis=-1), np.sum(vmat * lvec, axis=-1)], axis=-1)
        if self.tread_slip is not None:
            # the slip map's treads: along the heading φ̇·(y_side − y_i) at the chassis' yaw
            # rate, whatever angles the kinematic rows gave the wheels (docs/dynamics.md §2)
            yaw_rate = np.einsum("kj,kj->k", Jc[:, 2], V)
            slide[..., 0] = yaw_rate[:, None] * self.tread_slip[None]
        dlaw = friction_law(slide, 1.0, self.v_eps)
        # the balance's matrix (k, nv, nx): λ (4), F (4), L (4), τ_w (driven), w (3)
        nd = self.driven.size
        Amat = np.zeros((k, self.nv, self.nx))
        for c, vec in enumerate((n, tvec, lvec)):
            Amat[:, :, 4 * c:4 * c + 4] = np.einsum("kicj,kic->kji", JA, vec)
        cols = np.arange(k)
        for j, i in enumerate(self.driven):
            Amat[cols, self.wheel_v[i], 12 + j] = 1.0
        # w on the free-flyer's rows (in the chassis frame): force along z, moments about x, y
        for j, row in enumerate((2, 3, 4)):
            Amat[:, row, 12 + nd + j] = 1.0
        alpha = Q[:, self.rocker_q]
        alpha_d = V[:, self.rocker_v]
        spring = -self.damping * alpha_d
        if self.stiffness > 0:
            spring = spring - self.stiffness * (alpha - self.neutral)
        rhs = tau.copy()
        rhs[:, self.rocker_v] -= spring
        x = self._split(t, Amat, rhs, dlaw)
        W = self.weight
        lam, F, L = x[:, :4], x[:, 4:8], x[:, 8:12]
        torque = np.zeros((k, 4))
        torque[:, self.driven] = x[:, 12:12 + nd]
        closure = x[:, 12 + nd:]
        omega = V[:, self.wheel_v]
        tangential = np.hypot(F, L)
        with np.errstate(divide="ignore", invalid="ignore"):
            use = np.where(lam > 0, tangential / (self.mu * np.where(lam > 0, lam, 1.0)), np.inf)
        flags = np.stack([lam < -1e-9 * W, use > 1.0 + 1e-9,
                          np.abs(torque) > self.torque_limit * (1.0 + 1e-12)], axis=1)
        return ForceTable(t=t, normal=lam, longitudinal=F, lateral=L, torque=torque,
                          spring_torque=spring, closure=closure, power=torque * omega,
                          friction_use=use, flags=flags, generalized=tau,
                          torque_limit=self.torque_limit, drive=self.drive)

    def _split(self, t: np.ndarray, Amat: np.ndarray, tau: np.ndarray, dlaw: np.ndarray
               ) -> np.ndarray:
        """The equality-constrained least squares of docs/dynamics.md §2 at the fixed point of
        its weights (k, nx): the unknowns in N and N·m.

        In scaled unknowns the objective Σ_i |(F_i, L_i) − μ ŵ_i d_i|²/ŵ_i (ŵ = λ̂/W) has the
        Hessian 2·diag(1/ŵ_i) on F_i and L_i and the gradient's constant part 2μd_i, so the KKT
        matrix K(ŵ) changes only on that diagonal. The fixed point λ(ŵ) = ŵ is found by Newton:
        ∂x/∂ŵ_j = K⁻¹ e_{F_j}·2F_j/ŵ_j² + K⁻¹ e_{L_j}·2L_j/ŵ_j² (one factorisation of K for x and
        the eight columns), on ŵ ≥ floor. Started from the rest loads on the first and last
        instant of each block of :data:`WARM_STRIDE`, and from their loads interpolated on the
        others (an instant that does not settle from there starts again from the rest loads).
        """
        k = t.size
        W = self.weight
        nx, nv = self.nx, self.nv
        As = Amat * self.row_scale[None, :, None] * self.col_scale[None, None, :]
        K = np.zeros((k, nx + nv, nx + nv))
        K[:, nx:, :nx] = As
        K[:, :nx, nx:] = np.swapaxes(As, 1, 2)
        rhs = np.zeros((k, nx + nv, 9))
        rhs[:, nx:, 0] = tau * self.row_scale
        rhs[:, 4:8, 0] = 2.0 * self.mu * dlaw[:, :, 0]
        rhs[:, 8:12, 0] = 2.0 * self.mu * dlaw[:, :, 1]
        for j in range(8):
            rhs[:, 4 + j, 1 + j] = 1.0
        rest = np.broadcast_to(self.rest_loads / W, (k, 4))
        start_loads, warm = rest, False
        if k >= 2 * WARM_STRIDE:
            # a warm start: the instants in blocks of WARM_STRIDE (in their order, from the
            # first); the fixed point first on each block's first and last instant, their loads
            # interpolated between them. An instant's start depends on its own block only.
            first = np.arange(0, k, WARM_STRIDE)
            ends = np.unique(np.r_[first, np.minimum(first + WARM_STRIDE - 1, k - 1)])
            x_ends, left, _ = self._fixed_point(K[ends], rhs[ends], rest[ends])
            if not left.size:
                loads = np.maximum(x_ends[:, :4], LOAD_FLOOR)
                start_loads = np.column_stack([np.interp(np.arange(k), ends, loads[:, i])
                                               for i in range(4)])
                warm = True
        out, left, moved = self._fixed_point(K, rhs, start_loads)
        if left.size and warm:  # where the warm start misled: from the rest loads
            out[left], again, moved = self._fixed_point(K[left], rhs[left], rest[left])
            left = left[again]
        if left.size:
            i = int(np.argmax(moved))
            worst = int(left[i])
            raise ConvergenceError(
                f"the contact split's weights did not settle in {FIXED_POINT_ITERATIONS} "
                f"iterations at t = {t[worst]:g} s (the loads still move by "
                f"{moved[i] * W:.3g} N)", time=float(t[worst]))
        return out * self.col_scale

    def _fixed_point(self, K: np.ndarray, rhs: np.ndarray, start: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Newton on the weights' fixed point λ(ŵ) = ŵ of :meth:`_split` from the scaled loads
        ``start`` (k, 4): the scaled unknowns (k, nx), the indices of the instants that did not
        settle in :data:`FIXED_POINT_ITERATIONS` (their rows of the unknowns undefined) and how
        far their loads still moved (scaled)."""
        k = K.shape[0]
        nx = self.nx
        diag = np.arange(4, 12)
        lam_hat = np.array(start, dtype=float)
        out = np.empty((k, nx))
        active = np.arange(k)
        last = np.full(k, np.inf)
        for _ in range(FIXED_POINT_ITERATIONS):
            w = np.maximum(lam_hat[active], LOAD_FLOOR)
            Ka = K[active]
            Ka[:, diag, diag] = 2.0 / np.concatenate([w, w], axis=1)
            sol = np.linalg.solve(Ka, rhs[active])
            xs = sol[:, :nx, 0]
            lam = xs[:, :4]
            gap = np.maximum(lam, LOAD_FLOOR) - w
            m = np.abs(gap).max(axis=1)
            done = (m <= FIXED_POINT_TOL) | ((m <= FIXED_POINT_FLOOR) & (m > 0.5 * last[active]))
            last[active] = m
            out[active[done]] = xs[done]
            if done.all():
                return out, active[:0], m[:0]
            # Newton on g(ŵ) = max(λ(ŵ), floor) − ŵ for the others (ŵ ≥ floor)
            keep = ~done
            F, L = xs[keep, 4:8], xs[keep, 8:12]
            wk = w[keep]
            Y = sol[keep, :4, 1:]  # ∂λ/∂(rhs unit columns)
            D = Y[:, :, :4] * (2.0 * F / wk ** 2)[:, None, :] \
                + Y[:, :, 4:] * (2.0 * L / wk ** 2)[:, None, :]
            D *= (lam[keep] > LOAD_FLOOR)[:, :, None]
            step = np.linalg.solve(D - np.eye(4), -gap[keep][..., None])[..., 0]
            lam_hat[active[keep]] = np.maximum(lam_hat[active[keep]], LOAD_FLOOR) + step
            active = active[keep]
            m = m[keep]
        return out, active, m


def forces(traj: Trajectory, robot: RobotModel, terrain: Terrain | None = None, *,
           chunk: int = 2048) -> ForceTable:
    """The forces of a solved trajectory (docs/dynamics.md).

    Args:
        traj: Any trajectory of the robot (Pinocchio, paper or springs formulation).
        robot: The robot it was solved for (its parameters: springs, friction, drive, motors).
        terrain: The ground it was solved on (default flat).
        chunk: Instants per batched evaluation, rounded up to a multiple of
            :data:`WARM_STRIDE` (the result does not depend on it, to the bit).
    """
    check_state(traj, robot)
    chunk = -(-max(int(chunk), 1) // WARM_STRIDE) * WARM_STRIDE
    cd = ContactDynamics(robot, terrain)
    parts = [cd.evaluate(traj.t[s:s + chunk], traj.q[s:s + chunk], traj.v[s:s + chunk],
                         traj.a[s:s + chunk]) for s in range(0, max(traj.t.size, 1), chunk)]
    return ForceTable.concatenate(parts)


def check_state(traj: Trajectory, robot: RobotModel) -> None:
    """A trajectory's state must be the Pinocchio model's (q of 15 columns) or a springs
    closure's (its seven force unknowns after q).

    Raises:
        InputError: any other state, e.g. the paper formulation's 102 variables (solve with the
            Pinocchio formulation: the two agree to 1e-9).
    """
    width = traj.q.shape[1] if traj.q.ndim == 2 else -1
    if width not in (robot.nq, robot.nq + SPRING_FORCES):
        raise InputError(f"the forces need the Pinocchio model's state (q of {robot.nq} or, from "
                         f"the springs closure, {robot.nq + SPRING_FORCES} columns), got {width}: "
                         "solve with the Pinocchio formulation (the paper's agrees with it to "
                         "1e-9)", name="trajectory")


def friction_law(slide: np.ndarray, mu: float, v_eps: float) -> np.ndarray:
    """The regularised Coulomb force per unit normal load, −μ s/√(|s|² + v_ε²), of slip
    velocities s (..., 2)."""
    return -mu * slide / np.sqrt(np.sum(slide * slide, axis=-1, keepdims=True) + v_eps ** 2)

