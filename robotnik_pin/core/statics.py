"""The springs closure: the chassis' height, pitch and roll and the rocker angles from the
quasi-static equilibrium of the robot on its four contacts and its four torsion springs.

docs/suspension.md derives every row. Unknowns: q (tangent 14) and f̂ = (λ̂₆…λ̂₉, F̂₆, F̂₈, κ), the
normal forces, the driven wheels' longitudinal forces and the lateral-force ratio, in units of
the robot's weight W. Rows: the mode's kinematic rows (contact 4, rolling 2, chassis x, y, φ 3,
drivers 2) and ten equilibrium rows (the robot's force and moment balance, each rocker's moment
about its pivot axis), 21 × 21, solved by one Newton with an analytic Jacobian.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robotnik_pin.core.constraints import (
    Constraint,
    ConstraintSet,
    ContactConstraint,
    DriverConstraint,
    RollingConstraint,
)
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.core.solvers import ROUNDOFF, row_tolerance
from robotnik_pin.core.wheel_rows import (
    ChassisRows,
    EncoderDriverConstraint,
    TerrainRollingConstraint,
)
from robotnik_pin.exceptions import ConvergenceError, ParameterError, SolverError
from robotnik_pin.motion.modes import MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import FlatTerrain, Terrain
from robotnik_pin.util.rotations import cross

__all__ = [
    "EQUILIBRIUM_ROWS",
    "FORCE_NAMES",
    "Equilibrium",
    "LiftOffError",
    "SpringClosure",
    "rest_loads",
    "static_sample",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: The force unknowns, in units of the robot's weight W (κ: a ratio).
FORCE_NAMES = ("normal_6", "normal_7", "normal_8", "normal_9", "longitudinal_6",
               "longitudinal_8", "lateral_ratio")
#: The equilibrium rows: the robot's force and moment balance (world), each rocker's moment.
EQUILIBRIUM_ROWS = ("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z",
                    "rocker_2", "rocker_3", "rocker_4", "rocker_5")
_DRIVEN = (0, 2)  # wheels 6 and 8 in the corner order 6, 7, 8, 9
#: Equilibrium rows (fractions of W and W·ℓ) are solved to this (round-off ~1e-15).
FORCE_TOL = 1e-12


class LiftOffError(SolverError):
    """The equilibrium needs a negative normal force: a wheel lifts off the ground."""


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]× of each row of v (k, 3) → (k, 3, 3)."""
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


@dataclass(frozen=True)
class Equilibrium:
    """A solved quasi-static equilibrium.

    Attributes:
        q: The configuration (15,).
        normal: Normal forces λ of wheels 6..9 (N).
        longitudinal: Longitudinal forces F along t (N; zero on the free wheels 7, 9).
        lateral: Lateral forces κλ along l (N).
        lateral_ratio: κ.
        motor_torque: Driving torques of wheels 6 and 8 about the wheel axis (N·m).
        spring_torque: Spring torques −k(α − α⁰) on rockers 2..5 (N·m).
        iterations: Newton iterations.
        residual: ‖Φ‖∞ of the scaled rows at the solution.
    """

    q: np.ndarray
    normal: np.ndarray
    longitudinal: np.ndarray
    lateral: np.ndarray
    lateral_ratio: float
    motor_torque: np.ndarray
    spring_torque: np.ndarray
    iterations: int
    residual: float


def _unit_rates(w: np.ndarray, wd: np.ndarray,
                wdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n = w/|w| and its first two time derivatives (rows): ṅ = (ẇ − ṙ n)/r,
    n̈ = (ẅ − r̈ n − 2 ṙ ṅ)/r with ṙ = n·ẇ, r̈ = ṅ·ẇ + n·ẅ."""
    r = np.linalg.norm(w, axis=-1)[..., None]
    n = w / r
    rd = np.sum(n * wd, axis=-1)[..., None]
    nd = (wd - rd * n) / r
    rdd = np.sum(nd * wd + n * wdd, axis=-1)[..., None]
    return n, nd, (wdd - rdd * n - 2.0 * rd * nd) / r


class _State:
    """Everything the rows and their Jacobian read at one (q, f̂)."""

    def __init__(self, closure: SpringClosure, q: np.ndarray, f: np.ndarray,
                 sample: MotionSample) -> None:
        c = closure
        kin = c.kin.update(q)
        m, d = c.model, c.data
        self.kin, self.q, self.f = kin, q, f
        a = kin.axis
        self.a = a
        # pivots C (the rocker joints' frames) and rocker CMs, their placements and Jacobians
        # (computeJointJacobians and updateFramePlacements ran in kin.update)
        self.C = np.array([d.oMf[fid].translation for fid in c.pivot_frames])
        self.JC = np.array([pin.getFrameJacobian(m, d, fid, _LWA)[:3] for fid in c.pivot_frames])
        self.Xr = np.array([d.oMf[fid].translation for fid in c.rocker_cm_frames])
        self.JXr = np.array([pin.getFrameJacobian(m, d, fid, _LWA)[:3]
                             for fid in c.rocker_cm_frames])
        self.Ja = -_skew(a) @ kin.J1[3:]  # da = −[a]× J_ω₁ dq
        # the contact rows' own geometry (cached per update of the kinematics)
        self.geo = geo = c.contact._geometry(kin)
        self.A = geo.point
        dA_dB, dA_da = geo.point_derivatives()
        self.JA = dA_dB @ kin.JB + dA_da @ self.Ja
        # the surface's normal and its derivative at A
        _, g, H = c.terrain.derivatives(self.A[:, 0], self.A[:, 1])
        self.H = H
        mvec = np.column_stack([-g[:, 0], -g[:, 1], np.ones(4)])
        mn = np.linalg.norm(mvec, axis=1)
        n = mvec / mn[:, None]
        Dm = np.zeros((4, 3, 3))
        Dm[:, :2, :2] = -H
        P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
        self.m, self.n = mvec, n
        self.Jn = (P @ Dm / mn[:, None, None]) @ self.JA
        w = cross(a[None], n)
        wn = np.linalg.norm(w, axis=1)
        t = w / wn[:, None]
        Pt = np.eye(3)[None] - t[:, :, None] * t[:, None, :]
        self.w, self.t = w, t
        self.Jt = (Pt / wn[:, None, None]) @ (-_skew(n) @ self.Ja[None] + _skew(a)[None] @ self.Jn)
        self.l = cross(n, t)
        self.Jl = -_skew(t) @ self.Jn + _skew(n) @ self.Jt
        # forces (N): f_i = W(λ̂ n + F̂ t + κλ̂ l)
        W = c.weight
        lam = f[:4]
        F = np.zeros(4)
        F[list(_DRIVEN)] = f[4:6]
        kappa = f[6]
        self.lam, self.F, self.kappa = lam, F, kappa
        self.forces = W * (lam[:, None] * n + F[:, None] * t + (kappa * lam)[:, None] * self.l)
        self.Jf_q = W * (lam[:, None, None] * self.Jn + F[:, None, None] * self.Jt
                         + (kappa * lam)[:, None, None] * self.Jl)
        Jf_f = np.zeros((4, 3, 7))
        for i in range(4):
            Jf_f[i, :, i] = W * (n[i] + kappa * self.l[i])
            Jf_f[i, :, 6] = W * lam[i] * self.l[i]
        for j, i in enumerate(_DRIVEN):
            Jf_f[i, :, 4 + j] = W * t[i]
        self.Jf_f = Jf_f
        # masses: each rocker's subtree (rocker + wheel) and the robot, from the bodies' CMs
        mr, mw = c.rocker_masses[:, None], c.wheel_masses[:, None]
        ms = mr + mw
        self.ms = ms[:, 0]
        self.Gs = (mr * self.Xr + mw * kin.B) / ms
        self.JGs = (mr[:, :, None] * self.JXr + mw[:, :, None] * kin.JB) / ms[:, :, None]
        self.G = (c.chassis_mass * kin.p1 + (ms * self.Gs).sum(axis=0)) / c.mass
        self.Jcom = (c.chassis_mass * kin.J1[:3] + (ms[:, :, None] * self.JGs).sum(axis=0)) / c.mass
        self.ge, self.ge_d, self.ge_dd = c.effective_gravity(sample)


class SpringClosure:
    """The quasi-static springs closure of the robot on a terrain.

    Args:
        robot: The robot (``rocker.spring_stiffness`` must be positive).
        terrain: The ground (any :class:`~robotnik_pin.terrain.planes.Terrain`).
        stiffness: Override of the springs' stiffness (N·m/rad), else the parameters'.
        drivers: ``"ground"`` (the paper's θ_w rows) or ``"encoder"`` (ρ_w = θ_w(t)).
        rolling: The wheel-driven mode: the velocity system replaces the held x, y, φ by the
            rear tyres' rolling rows (:class:`~robotnik_pin.core.wheel_rows.TerrainRollingConstraint`).

    Raises:
        ParameterError: the stiffness is not positive.
    """

    def __init__(self, robot: RobotModel, terrain: Terrain, *,
                 stiffness: float | None = None, drivers: str = "ground",
                 rolling: bool = False) -> None:
        k = robot.params.rocker_spring_stiffness if stiffness is None else float(stiffness)
        if not (math.isfinite(k) and k > 0.0):
            raise ParameterError(f"the springs closure needs a positive stiffness, got {k:g} "
                                 "N*m/rad", key="rocker.spring_stiffness")
        self.robot, self.terrain, self.stiffness = robot, terrain, k
        self.model, self.data = robot.model, robot.data
        self.kin = Kinematics(robot, all_points=True)
        self.radius = robot.wheel_radius
        self.rocker_joints = [self.model.frames[c.rocker_frame].parentJoint
                              for c in robot.corners]
        names = [self.model.names[j] for j in self.rocker_joints]
        #: The pivots C (the rocker joints' frames) and the rocker CMs (points 2–5).
        self.pivot_frames = [self.model.getFrameId(n) for n in names]
        self.rocker_cm_frames = [c.rocker_frame for c in robot.corners]
        inertias = self.model.inertias
        self.chassis_mass = float(inertias[1].mass)
        self.rocker_masses = np.array([inertias[j].mass for j in self.rocker_joints])
        self.wheel_masses = np.array([inertias[self.model.frames[c.wheel_frame].parentJoint].mass
                                      for c in robot.corners])
        self.rocker_v = np.array([c.rocker_v for c in robot.corners])
        self.rocker_q = np.array([c.rocker_q for c in robot.corners])
        self.gravity = np.array(self.model.gravity.linear)
        self.mass = float(sum(i.mass for i in self.model.inertias))
        self.weight = self.mass * float(np.linalg.norm(self.gravity))
        self.length = float(robot.params.wheelbase)
        self.contact = ContactConstraint(robot, terrain)
        self.drivers = drivers
        driver: Constraint = (DriverConstraint(robot) if drivers == "ground"
                              else EncoderDriverConstraint(robot))
        rolling_rows = RollingConstraint(robot)
        self.kinematic = ConstraintSet([self.contact, rolling_rows,
                                        ChassisRows(robot, ("x", "y", "phi")), driver])
        #: The velocity system's kinematic rows (the wheel-driven mode: the tyres' rolling).
        self.kinematic_velocity = (ConstraintSet([self.contact, rolling_rows,
                                                  TerrainRollingConstraint(robot, self.contact),
                                                  driver]) if rolling else self.kinematic)
        self.row_names = (*self.kinematic.row_names, *EQUILIBRIUM_ROWS)
        self.velocity_row_names = (*self.kinematic_velocity.row_names, *EQUILIBRIUM_ROWS)
        self.nv = robot.nv + len(FORCE_NAMES)
        loads, torques = rest_loads(robot)
        self.rest_forces = np.concatenate([loads / self.weight, np.zeros(3)])
        #: Neutral angles α⁰ of the springs (rad): the rest geometry is the flat equilibrium.
        self.neutral = torques / k

    def effective_gravity(self, sample: MotionSample
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """g_e = g − a_f and its first two time derivatives (world, m/s², …).

        a_f = ā_lon T + ā_lat N is the felt (lag-filtered) acceleration of the sample in the
        heading's frame, T = (cos φ, sin φ, 0), N = (−sin φ, cos φ, 0), φ the heading; with
        Ṫ = φ̇ N, Ṅ = −φ̇ T: ȧ_f = u T + w N, u = ā̇_lon − φ̇ ā_lat, w = ā̇_lat + φ̇ ā_lon, and
        ä_f = (u̇ − φ̇ w) T + (ẇ + φ̇ u) N (docs/suspension.md, "The inertia loads").
        """
        fa = sample.felt_acceleration
        lat, lon = fa[:, 0], fa[:, 1]
        phi, pd, pdd = (float(x) for x in sample.heading)
        T = np.array([math.cos(phi), math.sin(phi), 0.0])
        N = np.array([-T[1], T[0], 0.0])
        u, w = lon[1] - pd * lat[0], lat[1] + pd * lon[0]
        ud = lon[2] - pdd * lat[0] - pd * lat[1]
        wd = lat[2] + pdd * lon[0] + pd * lon[1]
        acc = lon[0] * T + lat[0] * N
        jerk = u * T + w * N
        snap = (ud - pd * w) * T + (wd + pd * u) * N
        return self.gravity - acc, -jerk, -snap

    # -- rows ------------------------------------------------------------------------------
    def _state(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> _State:
        return _State(self, np.asarray(q, dtype=float), np.asarray(f, dtype=float), sample)

    def _equilibrium(self, s: _State) -> np.ndarray:
        W, L = self.weight, self.length
        out = np.empty(10)
        out[:3] = (s.forces.sum(axis=0) + self.mass * s.ge) / W
        r1 = s.A - s.kin.p1
        out[3:6] = (cross(r1, s.forces).sum(axis=0)
                    + self.mass * cross(s.G - s.kin.p1, s.ge)) / (W * L)
        Wi = (cross(s.A - s.C, s.forces)
              + s.ms[:, None] * cross(s.Gs - s.C, s.ge[None]))
        alpha = s.q[self.rocker_q]
        out[6:] = (Wi @ s.a - self.stiffness * (alpha - self.neutral)) / (W * L)
        return out

    def _equilibrium_jacobian(self, s: _State) -> np.ndarray:
        W, L = self.weight, self.length
        nv = self.robot.nv
        J = np.zeros((10, self.nv))
        J[:3, :nv] = s.Jf_q.sum(axis=0) / W
        J[:3, nv:] = s.Jf_f.sum(axis=0) / W
        Jp1 = s.kin.J1[:3]
        Sf = _skew(s.forces)
        r1 = s.A - s.kin.p1
        S1 = _skew(r1)
        Jm = (-(Sf @ (s.JA - Jp1[None])).sum(axis=0) + (S1 @ s.Jf_q).sum(axis=0)
              - self.mass * _skew(s.ge) @ (s.Jcom - Jp1))
        J[3:6, :nv] = Jm / (W * L)
        J[3:6, nv:] = (S1 @ s.Jf_f).sum(axis=0) / (W * L)
        rC = s.A - s.C
        SC = _skew(rC)
        Sg = _skew(s.ge)
        a = s.a
        for i in range(4):
            Wi = cross(rC[i], s.forces[i]) + s.ms[i] * cross(s.Gs[i] - s.C[i], s.ge)
            dWi = (-Sf[i] @ (s.JA[i] - s.JC[i]) + SC[i] @ s.Jf_q[i]
                   - s.ms[i] * Sg @ (s.JGs[i] - s.JC[i]))
            row = Wi @ s.Ja + a @ dWi
            row[self.rocker_v[i]] -= self.stiffness
            J[6 + i, :nv] = row / (W * L)
            J[6 + i, nv:] = a @ (SC[i] @ s.Jf_f[i]) / (W * L)
        return J

    def _equilibrium_phi_t(self, s: _State) -> np.ndarray:
        """∂E/∂t of the equilibrium rows (the inertia loads' explicit time dependence)."""
        W, L = self.weight, self.length
        out = np.empty(10)
        out[:3] = self.mass * s.ge_d / W
        out[3:6] = self.mass * cross(s.G - s.kin.p1, s.ge_d) / (W * L)
        out[6:] = (s.ms[:, None] * cross(s.Gs - s.C, s.ge_d[None])) @ s.a / (W * L)
        return out

    def _equilibrium_gamma(self, s: _State, v: np.ndarray) -> np.ndarray:
        """γ = −Ë⁰ of the equilibrium rows at (q, f̂) with rates v = (q̇, f̂̇): every quantity's
        first derivative and its second at zero acceleration (drift), the products expanded
        (docs/suspension.md, "Velocities and accelerations"). Needs ``kin.update_velocity``."""
        c, kin = self, s.kin
        W, L = c.weight, c.length
        m, d = c.model, c.data
        ad = np.array(kin.axis_rate_floats)
        add = np.array(kin.axis_drift_floats)
        a = s.a
        # contact points, pivots, masses: velocities and drift accelerations
        Ad, Add = c.terrain.contact_point_rates(s.geo, kin.Bd, kin.Bdd0,
                                                np.broadcast_to(ad, kin.B.shape),
                                                np.broadcast_to(add, kin.B.shape))
        vq = v[:self.robot.nv]
        Cd = s.JC @ vq
        Cdd = np.array([pin.getFrameClassicalAcceleration(m, d, fid, _LWA).linear
                        for fid in c.pivot_frames])
        Xrd, Xrdd = kin.V[1:5, :3], kin.A0[1:5, :3]
        mr, mw = c.rocker_masses[:, None], c.wheel_masses[:, None]
        ms = s.ms[:, None]
        Gsd = (mr * Xrd + mw * kin.Bd) / ms
        Gsdd = (mr * Xrdd + mw * kin.Bdd0) / ms
        Gd = (c.chassis_mass * kin.p1d + (ms * Gsd).sum(axis=0)) / c.mass
        Gdd = (c.chassis_mass * kin.p1dd0 + (ms * Gsdd).sum(axis=0)) / c.mass
        # normals, forward and lateral directions
        T3 = c.terrain.third(s.A[:, 0], s.A[:, 1])
        vx, vy = Ad[:, 0], Ad[:, 1]
        md = np.zeros((4, 3))
        mdd = np.zeros((4, 3))
        md[:, :2] = -np.einsum("kij,kj->ki", s.H, Ad[:, :2])
        mdd[:, :2] = -np.einsum("kij,kj->ki", s.H, Add[:, :2])
        mdd[:, 0] -= T3[:, 0] * vx * vx + 2.0 * T3[:, 1] * vx * vy + T3[:, 2] * vy * vy
        mdd[:, 1] -= T3[:, 1] * vx * vx + 2.0 * T3[:, 2] * vx * vy + T3[:, 3] * vy * vy
        n, nd, ndd = _unit_rates(s.m, md, mdd)
        # the crosses in stacks: one call for each group of products (small arrays: the calls,
        # not the flops, cost)
        A3 = np.broadcast_to
        wdd_parts = cross(np.stack([A3(ad, n.shape), A3(a, n.shape), A3(add, n.shape),
                                    A3(ad, n.shape), A3(a, n.shape)]),
                          np.stack([n, nd, n, nd, ndd]))
        wd = wdd_parts[0] + wdd_parts[1]
        wdd = wdd_parts[2] + 2.0 * wdd_parts[3] + wdd_parts[4]
        t, td, tdd = _unit_rates(s.w, wd, wdd)
        lp = cross(np.stack([nd, n, ndd, nd, n]), np.stack([t, td, t, td, tdd]))
        ld = lp[0] + lp[1]
        ldd = lp[2] + 2.0 * lp[3] + lp[4]
        # forces
        fd = v[self.robot.nv:]
        lamd = fd[:4]
        Fd = np.zeros(4)
        Fd[list(_DRIVEN)] = fd[4:6]
        kd = fd[6]
        lam, F, k_ = s.lam[:, None], s.F[:, None], s.kappa
        kl = k_ * lam
        kld = (kd * s.lam + k_ * lamd)[:, None]
        lamd, Fd = lamd[:, None], Fd[:, None]
        f = s.forces
        f_d = W * (lamd * n + lam * nd + Fd * t + F * td + kld * s.l + kl * ld)
        f_dd = W * (2.0 * lamd * nd + lam * ndd + 2.0 * Fd * td + F * tdd
                    + 2.0 * kd * lamd * s.l + 2.0 * kld * ld + kl * ldd)
        ge, ge_d, ge_dd = s.ge, s.ge_d, s.ge_dd
        p1, p1d, p1dd = kin.p1, kin.p1d, kin.p1dd0
        M = c.mass
        out = np.empty(10)
        out[:3] = (f_dd.sum(axis=0) + M * ge_dd) / W
        r1, r1d, r1dd = s.A - p1, Ad - p1d, Add - p1dd
        g1, g1d, g1dd = s.G - p1, Gd - p1d, Gdd - p1dd
        rc, rcd, rcdd = s.A - s.C, Ad - Cd, Add - Cdd
        gs, gsd, gsdd = s.Gs - s.C, Gsd - Cd, Gsdd - Cdd
        G4 = (4, 3)
        left = np.stack([r1dd, r1d, r1, A3(g1dd, G4), A3(g1d, G4), A3(g1, G4),
                         rc, rcd, rcd, rc, rcdd, rc, gs, gsd, gs, gsdd, gsd, gs])
        right = np.stack([f, f_d, f_dd, A3(ge, G4), A3(ge_d, G4), A3(ge_dd, G4),
                          f, f, f_d, f_d, f, f_dd, A3(ge, G4), A3(ge, G4), A3(ge_d, G4),
                          A3(ge, G4), A3(ge_d, G4), A3(ge_dd, G4)])
        X = cross(left, right)
        out[3:6] = (X[0] + 2.0 * X[1] + X[2]).sum(axis=0)
        out[3:6] += M * (X[3, 0] + 2.0 * X[4, 0] + X[5, 0])
        out[3:6] /= W * L
        Wi = X[6] + ms * X[12]
        Wid = X[7] + X[9] + ms * (X[13] + X[14])
        Widd = X[10] + 2.0 * X[8] + X[11] + ms * (X[15] + 2.0 * X[16] + X[17])
        out[6:] = (Wi @ add + 2.0 * Wid @ ad + Widd @ a) / (W * L)
        return -out

    def phi_t(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> np.ndarray:
        """∂Φ/∂t (21,): the kinematic rows' and the equilibrium rows'."""
        s = self._state(q, f, sample)
        return np.concatenate([self.kinematic.phi_t(s.kin, sample), self._equilibrium_phi_t(s)])

    def gamma(self, q: np.ndarray, f: np.ndarray, v: np.ndarray,
              sample: MotionSample) -> np.ndarray:
        """γ (21,) at (q, f̂) with rates v = (q̇, f̂̇) (21,): Φ_x·ẍ = γ."""
        s = self._state(q, f, sample)
        s.kin.update_velocity(np.asarray(v, dtype=float)[:self.robot.nv])
        return np.concatenate([self.kinematic.gamma(s.kin, sample),
                               self._equilibrium_gamma(s, np.asarray(v, dtype=float))])

    def residual(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> np.ndarray:
        """Φ (21,): the kinematic rows, then the scaled equilibrium rows."""
        s = self._state(q, f, sample)
        return np.concatenate([self.kinematic.residual(s.kin, sample), self._equilibrium(s)])

    def jacobian(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> np.ndarray:
        """∂Φ/∂(dq, df̂) (21, 21), dq in the tangent space (``pin.integrate``)."""
        s = self._state(q, f, sample)
        J = np.zeros((len(self.row_names), self.nv))
        J[:11, :self.robot.nv] = self.kinematic.jacobian(s.kin, sample)
        J[11:] = self._equilibrium_jacobian(s)
        return J

    # -- the solve -------------------------------------------------------------------------
    def initial_guess(self, sample: MotionSample) -> np.ndarray:
        """The chassis at the sample's x, y, φ, on the plane through the terrain under its four
        wheels at rest (height and tilt), the rockers at rest, the wheels at the driver angles."""
        robot = self.robot
        q = robot.rest_configuration()
        x, y = float(sample.position[0]), float(sample.position[1])
        phi = float(sample.euler[0])
        cf, sf = math.cos(phi), math.sin(phi)
        feet = np.array([[c.corner.axle[0], c.corner.axle[1]] for c in robot.corners])
        wx = x + cf * feet[:, 0] - sf * feet[:, 1]
        wy = y + sf * feet[:, 0] + cf * feet[:, 1]
        z = self.terrain.height(wx, wy)
        X = np.column_stack([np.ones(4), feet])
        c0, cx, cy = np.linalg.lstsq(X, z, rcond=None)[0]  # z ≈ c0 + cx·x_body + cy·y_body
        theta, psi = -math.atan(cx), math.atan(cy * math.cos(math.atan(cx)))
        q[:3] = (x, y, c0 + self.robot.params.cm_height / math.cos(math.atan(cx)))
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(psi, theta, phi)).coeffs()
        pitch = theta if self.drivers == "ground" else 0.0  # encoders: ρ_w, rockers at rest
        for c, val in zip(robot.corners, np.repeat(sample.wheel_angles, 2),
                          strict=True):
            q[c.wheel_q] = val - pitch
        return q

    def solve(self, sample: MotionSample, guess: tuple[np.ndarray, np.ndarray] | None = None, *,
              max_iterations: int = 40, tol: float = 1e-10) -> Equilibrium:
        """Newton on (q, f̂) with a backtracking line search.

        Raises:
            ConvergenceError: no convergence in ``max_iterations``.
            LiftOffError: the solution needs a negative normal force (a wheel lifts off).
        """
        q, f = ((self.initial_guess(sample), self.rest_forces.copy()) if guess is None
                else (np.array(guess[0], dtype=float), np.array(guess[1], dtype=float)))
        nvq = self.robot.nv
        history: list[float] = []
        for it in range(max_iterations + 1):
            s = self._state(q, f, sample)
            phi_k = self.kinematic.residual(s.kin, sample)
            phi = np.concatenate([phi_k, self._equilibrium(s)])
            tol_k = row_tolerance(self.kinematic.scale(s.kin, sample), tol, ROUNDOFF)
            norm = float(np.max(np.abs(phi)))
            history.append(norm)
            if np.all(np.abs(phi_k) <= tol_k) and np.all(np.abs(phi[11:]) <= FORCE_TOL):
                return self._result(s, it, norm, sample)
            if it == max_iterations:
                break
            J = np.zeros((len(self.row_names), self.nv))
            J[:11, :nvq] = self.kinematic.jacobian(s.kin, sample)
            J[11:] = self._equilibrium_jacobian(s)
            try:
                dx = -np.linalg.solve(J, phi)
            except np.linalg.LinAlgError as exc:
                raise ConvergenceError("the equilibrium's Jacobian is singular", q=q,
                                       history=history, time=sample.t) from exc
            step, merit = 1.0, float(phi @ phi)
            for _ in range(12):
                q1 = pin.integrate(self.model, q, step * dx[:nvq])
                f1 = f + step * dx[nvq:]
                r1 = self.residual(q1, f1, sample)
                if float(r1 @ r1) <= (1.0 - 1e-4 * step) * merit or merit < 1e-20:
                    break
                step *= 0.5
            q, f = q1, f1
        raise ConvergenceError(f"the springs' equilibrium did not converge in {max_iterations} "
                               f"iterations (last ‖Φ‖∞ = {history[-1]:.3g})", q=q,
                               history=history, time=sample.t)

    def _result(self, s: _State, iterations: int, norm: float,
                sample: MotionSample) -> Equilibrium:
        W = self.weight
        normal = W * s.lam
        low = np.nonzero(normal < 0.0)[0]
        if low.size:
            wheels = " and ".join(f"wheel {self.robot.corners[i].corner.wheel} "
                                  f"(λ = {normal[i]:.4g} N)" for i in low)
            verb = "lifts" if low.size == 1 else "lift"
            raise LiftOffError(f"{wheels} would need a negative normal force: the equilibrium "
                               f"has no solution on the ground, it {verb} off", q=s.q,
                               time=sample.t)
        B = s.kin.B
        torque = np.array([-s.a @ cross(s.A[i] - B[i], s.forces[i]) for i in _DRIVEN])
        alpha = s.q[self.rocker_q]
        return Equilibrium(q=s.q.copy(), normal=normal, longitudinal=W * s.F,
                           lateral=W * s.kappa * s.lam, lateral_ratio=float(s.kappa),
                           motor_torque=torque,
                           spring_torque=-self.stiffness * (alpha - self.neutral),
                           iterations=iterations, residual=norm)


#: What each equilibrium row and force unknown says (``robotnik-pin equations``).
EQUILIBRIUM_TEXT = {
    "force": "the robot's force balance: Σ f_i + M·g_e = 0 (world, / W)",
    "moment": "the robot's moment balance about p₁: Σ (A_i − p₁) × f_i + M (G − p₁) × g_e = 0 "
              "(/ W·ℓ)",
    "rocker": "rocker + wheel about the pivot axis: a·[(A − C) × f + m (G_i − C) × g_e] "
              "− k(α − α⁰) = 0 (/ W·ℓ)",
}
FORCE_TEXT = {
    "normal": "normal force λ of the wheel (/ W)",
    "longitudinal": "longitudinal force F of the driven wheel, what its motor gives (/ W)",
    "lateral_ratio": "κ: every lateral force is κ·λ (Coulomb, all wheels sliding sideways)",
}


def springs_row_table(robot: RobotModel, *, drivers: str = "ground", rolling: bool = False
                      ) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    """The springs closure's rows (name, group, problems, what it says) and its unknowns (name,
    what it is), for ``robotnik-pin equations``: 21 rows per problem, 14 + 7 unknowns; with
    ``rolling`` (the wheel-driven mode) the held x, y, φ serve the position problem and the
    tyres' rolling rows the velocity problem."""
    from robotnik_pin.core.wheel_rows import group_text

    closure = SpringClosure(robot, FlatTerrain(), drivers=drivers, rolling=rolling)
    pos, vel = closure.kinematic, closure.kinematic_velocity
    rows: list[dict[str, str]] = []
    for cs in (pos, vel):
        for c in cs.constraints:
            for name in c.row_names:
                if any(r["row"] == name for r in rows):
                    continue
                both = name in pos.row_names and name in vel.row_names
                problems = "position+velocity" if both else (
                    "position" if name in pos.row_names else "velocity")
                text = group_text(c.name)
                if c.name == "rolling_terrain":
                    text = ("rear tyre does not slip along its heading on the surface, "
                            "v_mat(A)·t = 0; lateral: n·v_P = 0 (velocity level)")
                elif problems == "position" and c.name == "chassis":
                    text = "chassis coordinate held at the integrated value (position problem)"
                rows.append({"row": name, "group": c.name, "problems": problems, "says": text})
    rows += [{"row": name, "group": "equilibrium", "problems": "position+velocity",
              "says": EQUILIBRIUM_TEXT[name.split("_")[0]]} for name in EQUILIBRIUM_ROWS]
    unknowns = [{"unknown": f"dq[{i}]", "says": "configuration, tangent space (pin.integrate)"}
                for i in range(robot.nv)]
    unknowns += [{"unknown": name, "says": FORCE_TEXT[name.rsplit("_", 1)[0]
                                                      if name != "lateral_ratio" else name]}
                 for name in FORCE_NAMES]
    return rows, unknowns


def static_sample(x: float = 0.0, y: float = 0.0, yaw: float = 0.0, *,
                  acceleration: tuple[float, float] = (0.0, 0.0),
                  wheel_angles: tuple[float, float] = (0.0, 0.0), t: float = 0.0) -> MotionSample:
    """A :class:`MotionSample` of the robot standing (or moving uniformly, with the horizontal
    ``acceleration`` of its CM, m/s²) at (x, y) with heading ``yaw``: what the springs closure
    reads (x, y, φ, the acceleration, the rear wheels' angles)."""
    z3 = np.zeros(3)
    c, sn = math.cos(yaw), math.sin(yaw)
    felt = np.zeros((3, 2))  # (a_lat, a_lon) in the heading's frame
    felt[0] = (-sn * acceleration[0] + c * acceleration[1], c * acceleration[0] + sn * acceleration[1])
    return MotionSample(t=t, mode="a.s", section=0, s_derivs=np.zeros(5), curvature=0.0,
                        wheel_angles=np.array(wheel_angles, dtype=float), wheel_rates=np.zeros(2),
                        wheel_accelerations=np.zeros(2), position=np.array([x, y, 0.0]),
                        velocity=z3.copy(),
                        acceleration=np.array([acceleration[0], acceleration[1], 0.0]),
                        euler=np.array([yaw, 0.0, 0.0]), euler_rate=z3.copy(),
                        euler_acceleration=z3.copy(), felt_acceleration=felt,
                        heading=np.array([yaw, 0.0, 0.0]))


def rest_loads(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """The normal loads (N, wheels 6..9) and the spring torques on the rockers (N·m, rockers
    2..5) that hold the robot at rest on flat ground in the rest geometry.

    Σλ = W, the x and y moment balance about p₁, and zero warp λ₆ − λ₇ − λ₈ + λ₉ = 0 give the
    loads; each rocker's moment balance about its pivot axis gives its torque
    τ_i = −a·[(A_i − C_i) × λ_i ẑ + m_i (G_i − C_i) × g] (docs/suspension.md, "The preload").
    """
    model, data = robot.model, robot.data
    q = robot.rest_configuration()
    kin = Kinematics(robot).update(q)
    g = np.array(model.gravity.linear)
    pin.jacobianCenterOfMass(model, data, q, True)  # data.com[j]: subtree CMs in the world
    G = data.com[0].copy()
    M = float(data.mass[0])
    geo = FlatTerrain().disc_contact(kin.B, np.broadcast_to(kin.axis, kin.B.shape),
                                     robot.wheel_radius)
    A, n = geo.point, geo.normal
    r = A - kin.p1
    # rows: Σλ = M|g|; moments about p₁ (x, y) of λ n at A and of M g at G vanish; zero warp
    mx = cross(r, n)  # moment per unit λ
    mg = M * cross(G - kin.p1, g)
    lhs = np.array([np.ones(4), mx[:, 0], mx[:, 1], [1.0, -1.0, -1.0, 1.0]])
    rhs = np.array([M * np.linalg.norm(g), -mg[0], -mg[1], 0.0])
    loads = np.linalg.solve(lhs, rhs)
    joints = [model.frames[c.rocker_frame].parentJoint for c in robot.corners]
    a = kin.axis
    torques = np.empty(4)
    for i, j in enumerate(joints):
        C = data.oMi[j].translation
        Wi = (cross(A[i] - C, loads[i] * n[i])
              + data.mass[j] * cross(data.com[j] - C, g))
        torques[i] = -a @ Wi
    return loads, torques
