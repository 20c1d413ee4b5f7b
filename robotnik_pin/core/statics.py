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
from typing import Any

import numpy as np
import pinocchio as pin

from robotnik_pin.core.block_rows import StandardBlockRows
from robotnik_pin.core.constraints import (
    ChassisConstraint,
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
    FreeFrontConstraint,
    PlanarRollingConstraint,
    TerrainRollingConstraint,
)
from robotnik_pin.exceptions import ConvergenceError, ParameterError, SolverError
from robotnik_pin.motion.modes import MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import DiscContact, FlatTerrain, Terrain
from robotnik_pin.util.rotations import cross

__all__ = [
    "EQUILIBRIUM_ROWS",
    "FORCE_NAMES",
    "TANGENTIAL_RULES",
    "Equilibrium",
    "FrameRates",
    "Frames",
    "LiftOffError",
    "SpringClosure",
    "rest_loads",
    "slip_geometry",
    "spring_frames",
    "static_sample",
    "tangential_rule",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: The force unknowns, in units of the robot's weight W (κ: a ratio).
FORCE_NAMES = ("normal_6", "normal_7", "normal_8", "normal_9", "longitudinal_6",
               "longitudinal_8", "lateral_ratio")
#: The equilibrium rows: the robot's force and moment balance (world), each rocker's moment.
EQUILIBRIUM_ROWS = ("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z",
                    "rocker_2", "rocker_3", "rocker_4", "rocker_5")
_DRIVEN = (0, 2)  # wheels 6 and 8 in the corner order 6, 7, 8, 9
#: The springs' kinematic rows 4–10 among the standard block rows: rolling_7, rolling_9,
#: chassis_x, chassis_y, chassis_phi, driver_6, driver_8.
_PICKED = [4, 5, 6, 7, 9, 12, 13]
#: Equilibrium rows (fractions of W and W·ℓ) are solved to this (round-off ~1e-15).
FORCE_TOL = 1e-12
#: The closure's rules for the tangential forces (docs/dynamics.md §4).
TANGENTIAL_RULES = ("distribution", "law")


def slip_geometry(robot: RobotModel, *, chassis_slip: bool = False) -> np.ndarray:
    """g_i (4, 2) of wheels 6..9 (m): the tread slip s_i = φ̇·g_i of the parameters' slip map
    (docs/dynamics.md §4). Along the wheel's heading s_t = (v_x − φ̇ y_i) − (v_x − φ̇ y_side) =
    φ̇ (y_side − y_i) on a driven wheel (the treads' ICRs y_R = −χ(1 − ε)a/2, y_L = χ(1 + ε)a/2;
    ideal: y = ∓a/2, no slip), 0 on a free wheel, which rolls at its own ground speed; sideways
    s_l = v_y + φ̇ x_i, x_i the contact's nominal position ahead of P: φ̇ x_i for the path-driven
    chassis, which has no lateral velocity at P; φ̇ (x_i − x_ICR) with ``chassis_slip``, the
    wheel-driven mode under the map (v_y = −x_ICR φ̇).

    Raises:
        ParameterError: the ``power`` map, whose χ changes with the wheels' rates.
    """
    p = robot.params
    if p.slip_model == "power":
        raise ParameterError("the springs closure's friction law needs a constant expansion: "
                             "slip model ideal or icr", key="friction.tangential")
    chi, eps, x_icr = ((1.0, 0.0, 0.0) if p.slip_model == "ideal"
                       else (p.slip_chi, p.slip_chi_asymmetry, p.slip_x_icr))
    half = p.track / 2
    y_side = np.array([-chi * (1 - eps) * half, chi * (1 + eps) * half])
    awd = p.drive_configuration == "awd"
    g = np.zeros((4, 2))
    for i, c in enumerate(robot.corners):
        x, y = c.corner.axle[0], c.corner.axle[1]
        side = 0 if y < 0 else 1
        driven = awd or i in _DRIVEN
        g[i] = (y_side[side] - y if driven else 0.0, x - (x_icr if chassis_slip else 0.0))
    return g


def tangential_rule(params: Any) -> str:
    """The springs closure's tangential rule of a parameter set: ``friction.tangential``, where
    ``auto`` is the friction law for an ``awd`` robot with the ``icr`` slip model and the
    distribution rule otherwise."""
    rule = params.friction_tangential
    if rule == "auto":
        return "law" if (params.drive_configuration == "awd"
                         and params.slip_model == "icr") else "distribution"
    return str(rule)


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
        longitudinal: Longitudinal forces F along t (N; zero on a rear drive's free wheels 7, 9).
        lateral: Lateral forces κλ along l (N).
        lateral_ratio: κ.
        motor_torque: Driving torques of wheels 6..9 about the wheel axis (N·m; zero on a rear
            drive's free wheels 7, 9, which have no motor).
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


class Frames:
    """What the springs closure reads of k configurations' frames (leading axis k; world,
    ``LOCAL_WORLD_ALIGNED`` Jacobians of the tangent v (nv,)).

    Attributes:
        q: (k, nq) the configurations.
        p1, a: (k, 3) the chassis frame's origin (point 1) and the wheel axis (its y axis).
        J1: (k, 6, nv) the chassis frame's Jacobian (linear, then angular).
        B, JB: (k, 4, 3) and (k, 4, 3, nv) the axle points of wheels 6..9 (points 6–9).
        C, JC: the pivots (the rocker joints' origins), as B and JB.
        Xr, JXr: the rocker CMs (points 2–5), as B and JB.
    """

    __slots__ = ("B", "C", "J1", "JB", "JC", "JXr", "Xr", "a", "p1", "q")

    def __init__(self, q: np.ndarray, H: np.ndarray, J: np.ndarray) -> None:
        """From the placements H (k, 13, 4, 4) and Jacobians J (k, 13, 6, nv) of the frames
        :func:`spring_frames` orders: the chassis, the wheels 6..9, the pivots, the rocker CMs."""
        self.q = q
        self.p1, self.a, self.J1 = H[:, 0, :3, 3], H[:, 0, :3, 1], J[:, 0]
        self.B, self.JB = H[:, 1:5, :3, 3], J[:, 1:5, :3]
        self.C, self.JC = H[:, 5:9, :3, 3], J[:, 5:9, :3]
        self.Xr, self.JXr = H[:, 9:13, :3, 3], J[:, 9:13, :3]

    def take(self, rows: np.ndarray) -> Frames:
        """The frames of the configurations ``rows``."""
        out = Frames.__new__(Frames)
        for name in Frames.__slots__:
            setattr(out, name, getattr(self, name)[rows])
        return out

    @staticmethod
    def join(parts: list[Frames]) -> Frames:
        """The frames of several blocks of configurations, one after the other."""
        out = Frames.__new__(Frames)
        for name in Frames.__slots__:
            setattr(out, name, np.concatenate([getattr(p, name) for p in parts]))
        return out


class FrameRates:
    """The frames' velocities and drift accelerations (classical, at zero generalised
    acceleration) of k configurations at (q, v), as :class:`Frames` (leading axis k).

    Attributes:
        p1d, p1dd: (k, 3) of the chassis frame's origin; ad, add: (k, 3) ȧ = ω₁ × a and
            ä₀ = α₀ × a + ω₁ × ȧ of the wheel axis.
        Bd, Bdd, Cd, Cdd, Xrd, Xrdd: (k, 4, 3) of the axle points, the pivots, the rocker CMs.
    """

    __slots__ = ("Bd", "Bdd", "Cd", "Cdd", "Xrd", "Xrdd", "ad", "add", "p1d", "p1dd")

    def __init__(self, a: np.ndarray, V: np.ndarray, A0: np.ndarray) -> None:
        """From the axis a (k, 3) and the frames' velocities V = J·v and drift accelerations
        A0, each (k, 13, 6) in the order of :class:`Frames`."""
        self.p1d, self.p1dd = V[:, 0, :3], A0[:, 0, :3]
        w1 = V[:, 0, 3:]
        self.ad = cross(w1, a)
        self.add = cross(A0[:, 0, 3:], a) + cross(w1, self.ad)
        self.Bd, self.Bdd = V[:, 1:5, :3], A0[:, 1:5, :3]
        self.Cd, self.Cdd = V[:, 5:9, :3], A0[:, 5:9, :3]
        self.Xrd, self.Xrdd = V[:, 9:13, :3], A0[:, 9:13, :3]


def spring_frames(robot: RobotModel) -> tuple[int, ...]:
    """The 13 frames the springs closure reads, in the order of :class:`Frames`: the chassis,
    the wheels 6..9, the pivots C (the rocker joints' frames), the rocker CMs (points 2–5)."""
    model = robot.model
    pivots = [model.getFrameId(model.names[model.frames[c.rocker_frame].parentJoint])
              for c in robot.corners]
    return (robot.chassis_frame, *(c.wheel_frame for c in robot.corners), *pivots,
            *(c.rocker_frame for c in robot.corners))


def _mv(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M·x over leading axes: (…, 3, n) · (…, n) → (…, 3)."""
    return (M @ x[..., None])[..., 0]


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x·y along the last axis."""
    return np.einsum("...i,...i->...", x, y)


class _State:
    """Everything the equilibrium rows and their Jacobian read at k configurations (q, f̂):
    :class:`Frames` fr, the contact geometry ``geo`` of the 4k tyres (wheels 6..9 of each
    configuration in turn), the force unknowns f (k, 7) and the effective gravity (k, 3) with its
    two time derivatives. Every attribute has the leading axis k (docs/suspension.md)."""

    #: The closure's kinematics at a single state's configuration (the kinematic rows read it);
    #: None for a block's state.
    kin: Any = None

    def __init__(self, closure: SpringClosure, fr: Frames, geo: DiscContact, f: np.ndarray,
                 ge: tuple[np.ndarray, np.ndarray, np.ndarray],
                 fl: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        c = closure
        k = f.shape[0]
        self.fr, self.geo, self.f = fr, geo, f
        self.q = fr.q
        a = fr.a
        self.a = a
        self.Ja = -_skew(a) @ fr.J1[:, 3:]  # da = −[a]× J_ω₁ dq
        self.A = A = geo.point.reshape(k, 4, 3)
        dA_dB, dA_da = geo.point_derivatives()
        self.JA = (dA_dB.reshape(k, 4, 3, 3) @ fr.JB
                   + dA_da.reshape(k, 4, 3, 3) @ self.Ja[:, None])
        # the surface's normal and its derivative at A
        if geo.surface_hessian is not None and geo.surface_gradient is not None:
            g = geo.surface_gradient.reshape(k, 4, 2)  # what the contact found A with
            Hs = geo.surface_hessian.reshape(k, 4, 2, 2)
        else:
            _, g, Hs = c.terrain.derivatives(A[..., 0], A[..., 1])
        self.H = Hs
        mvec = np.empty((k, 4, 3))
        mvec[..., :2], mvec[..., 2] = -g, 1.0
        mn = np.linalg.norm(mvec, axis=-1)
        n = mvec / mn[..., None]
        Dm = np.zeros((k, 4, 3, 3))
        Dm[..., :2, :2] = -Hs
        eye = np.eye(3)
        P = eye - n[..., :, None] * n[..., None, :]
        self.m, self.n = mvec, n
        self.Jn = (P @ Dm / mn[..., None, None]) @ self.JA
        w = cross(a[:, None], n)
        wn = np.linalg.norm(w, axis=-1)
        t = w / wn[..., None]
        Pt = eye - t[..., :, None] * t[..., None, :]
        self.w, self.t = w, t
        self.Jt = (Pt / wn[..., None, None]) @ (-_skew(n) @ self.Ja[:, None]
                                                + _skew(a)[:, None] @ self.Jn)
        self.l = cross(n, t)
        self.Jl = -_skew(t) @ self.Jn + _skew(n) @ self.Jt
        # forces (N): f_i = W(λ̂ n + F̂ t + L̂ l); the distribution rule: F̂ unknown on the rear
        # wheels, L̂ = κλ̂; the friction law: F̂ = ρ_side λ̂ on the driven wheels, L̂ = (κ + c_l)λ̂
        # with c_l the law's lateral coefficient (docs/dynamics.md §4)
        W = c.weight
        lam = f[:, :4]
        kappa = f[:, 6]
        law = c.tangential == "law"
        if fl is None:
            z4 = np.zeros((k, 4, 2))
            fl = (z4, z4, z4)
        # the law's coefficients (k, 4) along t and l, and their time derivatives
        self.ct: np.ndarray = fl[0][..., 0]
        self.ct_d: np.ndarray = fl[1][..., 0]
        self.ct_dd: np.ndarray = fl[2][..., 0]
        self.cl: np.ndarray = fl[0][..., 1]
        self.cl_d: np.ndarray = fl[1][..., 1]
        self.cl_dd: np.ndarray = fl[2][..., 1]
        F = np.zeros((k, 4))
        rho = np.zeros((k, 4))
        gl = kappa[:, None] + self.cl
        if law:  # F = (c_t + δ(ν_x − ν_ψ y))λ, L = (κ + c_l + ν_ψ x)λ
            nu_x, nu_psi = f[:, 4:5], f[:, 5:6]
            rho[:] = c.driven_mask * (nu_x - nu_psi * c.contact_y) + self.ct
            F = rho * lam
            gl = gl + nu_psi * c.contact_x
        else:
            F[:, _DRIVEN] = f[:, 4:6]
        lat = gl * lam
        self.lam, self.F, self.kappa, self.rho, self.gl, self.lat = lam, F, kappa, rho, gl, lat
        self.forces = W * (lam[..., None] * n + F[..., None] * t + lat[..., None] * self.l)
        self.Jf_q = W * (lam[..., None, None] * self.Jn + F[..., None, None] * self.Jt
                         + lat[..., None, None] * self.Jl)
        Jf_f = np.zeros((k, 4, 3, 7))
        for i in range(4):
            Jf_f[:, i, :, i] = W * (n[:, i] + rho[:, i, None] * t[:, i]
                                    + gl[:, i, None] * self.l[:, i])
            Jf_f[:, i, :, 6] = W * lam[:, i, None] * self.l[:, i]
        if law:
            for i in range(4):
                d, x, y = float(c.driven_mask[i]), float(c.contact_x[i]), float(c.contact_y[i])
                Jf_f[:, i, :, 4] = W * d * lam[:, i, None] * t[:, i]
                Jf_f[:, i, :, 5] = W * lam[:, i, None] * (-d * y * t[:, i] + x * self.l[:, i])
        else:
            for j, i in enumerate(_DRIVEN):
                Jf_f[:, i, :, 4 + j] = W * t[:, i]
        self.Jf_f = Jf_f
        # masses: each rocker's subtree (rocker + wheel) and the robot, from the bodies' CMs
        mr, mw = c.rocker_masses[:, None], c.wheel_masses[:, None]
        ms = mr + mw
        self.ms = ms[:, 0]
        self.Gs = (mr * fr.Xr + mw * fr.B) / ms
        self.JGs = (mr[:, :, None] * fr.JXr + mw[:, :, None] * fr.JB) / ms[:, :, None]
        self.G = (c.chassis_mass * fr.p1 + (ms * self.Gs).sum(axis=1)) / c.mass
        self.Jcom = (c.chassis_mass * fr.J1[:, :3]
                     + (ms[:, :, None] * self.JGs).sum(axis=1)) / c.mass
        self.ge, self.ge_d, self.ge_dd = ge

    def take(self, rows: np.ndarray) -> _State:
        """The state of the configurations ``rows`` (an index array), in that order."""
        out = _State.__new__(_State)
        tyres = (4 * rows[:, None] + np.arange(4)).ravel()
        for name, value in vars(self).items():
            if name == "fr":
                value = value.take(rows)
            elif name == "geo":
                value = value.take(tyres)
            elif name not in _SHARED and isinstance(value, np.ndarray):
                value = value[rows]
            setattr(out, name, value)
        return out

    @staticmethod
    def join(parts: list[_State]) -> _State:
        """The states of several blocks of configurations, one after the other."""
        if len(parts) == 1:
            return parts[0]
        out = _State.__new__(_State)
        for name, value in vars(parts[0]).items():
            if name == "fr":
                value = Frames.join([p.fr for p in parts])
            elif name == "geo":
                value = DiscContact.join([p.geo for p in parts])
            elif name not in _SHARED and isinstance(value, np.ndarray):
                value = np.concatenate([getattr(p, name) for p in parts])
            setattr(out, name, value)
        return out


#: The state's attributes that are not per configuration (the rockers' subtree masses).
_SHARED = frozenset({"ms"})


class SpringClosure:
    """The quasi-static springs closure of the robot on a terrain.

    Args:
        robot: The robot (``rocker.spring_stiffness`` must be positive).
        terrain: The ground (any :class:`~robotnik_pin.terrain.planes.Terrain`).
        stiffness: Override of the springs' stiffness (N·m/rad), else the parameters'.
        drivers: ``"ground"`` (the paper's θ_w rows) or ``"encoder"`` (ρ_w = θ_w(t)).
        rolling: The wheel-driven mode: the velocity system replaces the held x, y, φ by the
            rear tyres' rolling rows (:class:`~robotnik_pin.core.wheel_rows.TerrainRollingConstraint`).
        tangential: The tangential forces: ``"distribution"`` (the rear wheels' longitudinal
            forces unknown, every lateral force κλ), ``"law"`` (the friction law's lateral drag
            of a skid turn, the driven wheels' push or brake ρλ per side, docs/dynamics.md §4);
            default the parameters' ``friction.tangential`` (``auto``: the law for an ``awd``
            robot with the ``icr`` slip model).
        free_front: A rear drive's free front wheels under a slip map (the plan's
            ``free_front``: rows ``free_7``, ``free_9`` instead of ρ₇ = ρ₆, ρ₉ = ρ₈).
        slip: The wheel-driven mode's velocity rows are the parameters' slip map
            (:class:`~robotnik_pin.core.wheel_rows.PlanarRollingConstraint`, flat ground) instead
            of the tyres' ideal rolling on the terrain.

    Raises:
        ParameterError: the stiffness is not positive, or an unknown tangential rule.
    """

    def __init__(self, robot: RobotModel, terrain: Terrain, *,
                 stiffness: float | None = None, drivers: str = "ground",
                 rolling: bool = False, tangential: str | None = None,
                 free_front: tuple[float, float, float] | None = None,
                 slip: bool = False) -> None:
        k = robot.params.rocker_spring_stiffness if stiffness is None else float(stiffness)
        if not (math.isfinite(k) and k > 0.0):
            raise ParameterError(f"the springs closure needs a positive stiffness, got {k:g} "
                                 "N*m/rad", key="rocker.spring_stiffness")
        self.robot, self.terrain, self.stiffness = robot, terrain, k
        self.tangential = tangential_rule(robot.params) if tangential is None else tangential
        if self.tangential not in TANGENTIAL_RULES:
            raise ParameterError(f"must be one of {', '.join(TANGENTIAL_RULES)}, got "
                                 f"{self.tangential!r}", key="friction.tangential")
        p = robot.params
        self.mu, self.v_eps = p.friction_coefficient, p.friction_slip_velocity
        #: The driven wheels 6..9 (the law's longitudinal corrections) and the contacts' nominal
        #: positions (x ahead of P, y to the left; the rest geometry, m).
        self.driven_mask = np.array([1.0, 1.0, 1.0, 1.0] if p.drive_configuration == "awd"
                                    else [1.0, 0.0, 1.0, 0.0])
        self.contact_x = np.array([c.corner.axle[0] for c in robot.corners])
        self.contact_y = np.array([c.corner.axle[1] for c in robot.corners])
        #: The slip map's tread slip per unit yaw rate, g_i (4, 2) (m): along t, y_side − y_i
        #: on the driven wheels (the treads' ICRs at y_R, y_L; a free wheel rolls); along l,
        #: x_i (the contacts' nominal positions ahead of P, rest geometry).
        self.slip_geometry = (slip_geometry(robot, chassis_slip=rolling and slip)
                              if self.tangential == "law" else np.zeros((4, 2)))
        self.model, self.data = robot.model, robot.data
        self.kin = Kinematics(robot, all_points=True)
        self.radius = robot.wheel_radius
        self.rocker_joints = [self.model.frames[c.rocker_frame].parentJoint
                              for c in robot.corners]
        names = [self.model.names[j] for j in self.rocker_joints]
        #: The pivots C (the rocker joints' frames) and the rocker CMs (points 2–5).
        self.pivot_frames = [self.model.getFrameId(n) for n in names]
        self.rocker_cm_frames = [c.rocker_frame for c in robot.corners]
        self._extra_frames = (*self.pivot_frames, *self.rocker_cm_frames)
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
        rolling_rows: Constraint = (RollingConstraint(robot) if free_front is None
                                    else FreeFrontConstraint(robot, free_front))
        self.kinematic = ConstraintSet([self.contact, rolling_rows,
                                        ChassisRows(robot, ("x", "y", "phi")), driver])
        #: The velocity system's kinematic rows (the wheel-driven mode: the tyres' rolling on the
        #: terrain, or the slip map's rows on flat ground).
        planar: Constraint = (PlanarRollingConstraint(robot) if slip
                              else TerrainRollingConstraint(robot, self.contact))
        self.kinematic_velocity = (ConstraintSet([self.contact, rolling_rows, planar, driver])
                                   if rolling else self.kinematic)
        self.row_names = (*self.kinematic.row_names, *EQUILIBRIUM_ROWS)
        # The block rows (path-driven plans): the batched rolling, chassis x, y, φ and driver rows
        # of the standard set (core.block_rows, on the frames 0–4 of :class:`Frames`' order), the
        # contact rows from the 4k tyres' geometry.
        self.block_rows = (StandardBlockRows(ConstraintSet([
            ContactConstraint(robot, FlatTerrain()), RollingConstraint(robot),
            ChassisConstraint(robot), DriverConstraint(robot)]))
            if drivers == "ground" and not rolling and free_front is None else None)
        self._labels = tuple(f"wheel {c.corner.wheel}" for c in robot.corners)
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

    def effective_gravity_grid(self, grid: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`effective_gravity` of every row of a grid (``felt_acceleration`` (k, 3, 2),
        ``heading`` (k, 3)): three (k, 3) arrays."""
        fa, hd = grid.felt_acceleration, grid.heading
        lat, lon = fa[:, :, 0], fa[:, :, 1]
        phi, pd, pdd = hd[:, 0], hd[:, 1], hd[:, 2]
        k = phi.shape[0]
        T = np.zeros((k, 3))
        T[:, 0], T[:, 1] = np.cos(phi), np.sin(phi)
        N = np.zeros((k, 3))
        N[:, 0], N[:, 1] = -T[:, 1], T[:, 0]
        u, w = lon[:, 1] - pd * lat[:, 0], lat[:, 1] + pd * lon[:, 0]
        ud = lon[:, 2] - pdd * lat[:, 0] - pd * lat[:, 1]
        wd = lat[:, 2] + pdd * lon[:, 0] + pd * lon[:, 1]
        col = np.column_stack
        acc = col([lon[:, 0]]) * T + col([lat[:, 0]]) * N
        jerk = col([u]) * T + col([w]) * N
        snap = col([ud - pd * w]) * T + col([wd + pd * u]) * N
        return self.gravity - acc, -jerk, -snap

    def friction_coefficients(self, yaw_rate: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The friction law's coefficients c (k, 4, 2) of wheels 6..9 along t and l, and their
        first two time derivatives, from the filtered yaw rate (k, 3) (ω̄, ω̄̇, ω̄̈)
        (docs/dynamics.md §4): the slip map's treads slide at s_i = ω̄·g_i, and
        c = −μ s/√(|s|² + v_ε²); with r² = ω̄²|g|² + v_ε²: ċ = c′ ω̄̇, c̈ = c″ ω̄̇² + c′ ω̄̈,
        c′ = −μ v_ε² g/r³, c″ = 3μ v_ε² |g|² ω̄ g/r⁵. None for the distribution rule."""
        if self.tangential != "law":
            return None
        yr = np.asarray(yaw_rate, dtype=float)
        g = self.slip_geometry[None]  # (1, 4, 2)
        g2 = np.sum(g * g, axis=-1, keepdims=True)
        w, wd, wdd = (yr[:, i, None, None] for i in range(3))
        e2 = self.v_eps ** 2
        r2 = w * w * g2 + e2
        r = np.sqrt(r2)
        mu = self.mu
        c0 = -mu * w * g / r
        c1 = -mu * e2 * g / (r2 * r)
        c2 = 3.0 * mu * e2 * g2 * w * g / (r2 * r2 * r)
        return c0, c1 * wd, c2 * wd * wd + c1 * wdd

    # -- rows ------------------------------------------------------------------------------
    def _single_frames(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """H (1, 13, 4, 4), J (1, 13, 6, nv) of :func:`spring_frames` at the configuration of
        ``kin`` (just updated: the pivots' and rocker CMs' getters read the same data)."""
        m, d = self.model, self.data
        H = np.empty((1, 13, 4, 4))
        J = np.empty((1, 13, 6, self.robot.nv))
        w = kin.wheel_rows
        H[0, 0], J[0, 0] = kin.H[0], kin.J[0]
        H[0, 1:5], J[0, 1:5] = kin.H[w], kin.J[w]
        for i, fid in enumerate(self._extra_frames):
            H[0, 5 + i] = d.oMf[fid].homogeneous
            J[0, 5 + i] = pin.getFrameJacobian(m, d, fid, _LWA)
        return H, J

    def _state(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> _State:
        """The state (k = 1) of one configuration; ``state.kin`` is the closure's kinematics at q,
        which the kinematic rows read (the contact geometry is theirs)."""
        q = np.asarray(q, dtype=float)
        kin = self.kin.update(q)
        H, J = self._single_frames(kin)
        g0, g1, g2 = self.effective_gravity(sample)
        st = _State(self, Frames(q[None], H, J), self.contact._geometry(kin),
                    np.asarray(f, dtype=float)[None], (g0[None], g1[None], g2[None]),
                    self.friction_coefficients(np.asarray(sample.felt_yaw_rate)[None]))
        st.kin = kin
        return st

    def _single_rates(self, s: _State, v: np.ndarray) -> FrameRates:
        """The :class:`FrameRates` (k = 1) of a single state at the tangent v (nv,): the
        kinematics' velocity update, the pivots' velocities and classical drifts."""
        kin = s.kin
        kin.update_velocity(v)
        m, d = self.model, self.data
        V = np.empty((1, 13, 6))
        A0 = np.empty((1, 13, 6))
        w = kin.wheel_rows
        V[0, 0], A0[0, 0] = kin.V[0], kin.A0[0]
        V[0, 1:5], A0[0, 1:5] = kin.V[w], kin.A0[w]
        JC = s.fr.JC[0]
        V[0, 5:9, :3] = JC @ v
        V[0, 5:9, 3:] = 0.0  # not read
        for i, fid in enumerate(self.pivot_frames):
            A0[0, 5 + i] = pin.getFrameClassicalAcceleration(m, d, fid, _LWA).vector
        V[0, 9:13], A0[0, 9:13] = kin.V[1:5], kin.A0[1:5]
        return FrameRates(s.a, V, A0)

    def _equilibrium(self, s: _State) -> np.ndarray:
        """The ten scaled equilibrium rows (k, 10)."""
        W, L = self.weight, self.length
        k = s.f.shape[0]
        p1 = s.fr.p1
        out = np.empty((k, 10))
        out[:, :3] = (s.forces.sum(axis=1) + self.mass * s.ge) / W
        out[:, 3:6] = (cross(s.A - p1[:, None], s.forces).sum(axis=1)
                       + self.mass * cross(s.G - p1, s.ge)) / (W * L)
        Wi = (cross(s.A - s.fr.C, s.forces)
              + s.ms[:, None] * cross(s.Gs - s.fr.C, s.ge[:, None]))
        alpha = s.q[:, self.rocker_q]
        out[:, 6:] = (_dot(Wi, s.a[:, None]) - self.stiffness * (alpha - self.neutral)) / (W * L)
        return out

    def _equilibrium_jacobian(self, s: _State) -> np.ndarray:
        """∂E/∂(dq, df̂) (k, 10, 21)."""
        W, L = self.weight, self.length
        nv = self.robot.nv
        k = s.f.shape[0]
        fr = s.fr
        J = np.zeros((k, 10, self.nv))
        J[:, :3, :nv] = s.Jf_q.sum(axis=1) / W
        J[:, :3, nv:] = s.Jf_f.sum(axis=1) / W
        Jp1 = fr.J1[:, :3]
        Sf = _skew(s.forces)
        S1 = _skew(s.A - fr.p1[:, None])
        Jm = (-(Sf @ (s.JA - Jp1[:, None])).sum(axis=1) + (S1 @ s.Jf_q).sum(axis=1)
              - self.mass * _skew(s.ge) @ (s.Jcom - Jp1))
        J[:, 3:6, :nv] = Jm / (W * L)
        J[:, 3:6, nv:] = (S1 @ s.Jf_f).sum(axis=1) / (W * L)
        rC = s.A - fr.C
        SC = _skew(rC)
        ms = s.ms[:, None]
        Wi = cross(rC, s.forces) + ms * cross(s.Gs - fr.C, s.ge[:, None])
        dWi = (-Sf @ (s.JA - fr.JC) + SC @ s.Jf_q
               - s.ms[:, None, None] * (_skew(s.ge)[:, None] @ (s.JGs - fr.JC)))
        rows = (np.einsum("kwi,kin->kwn", Wi, s.Ja) + np.einsum("ki,kwin->kwn", s.a, dWi))
        rows[:, np.arange(4), self.rocker_v] -= self.stiffness
        J[:, 6:, :nv] = rows / (W * L)
        J[:, 6:, nv:] = np.einsum("ki,kwij->kwj", s.a, SC @ s.Jf_f) / (W * L)
        return J

    def _equilibrium_phi_t(self, s: _State) -> np.ndarray:
        """∂E/∂t of the equilibrium rows (k, 10): the inertia loads' explicit time dependence."""
        W, L = self.weight, self.length
        k = s.f.shape[0]
        out = np.empty((k, 10))
        out[:, :3] = self.mass * s.ge_d / W
        out[:, 3:6] = self.mass * cross(s.G - s.fr.p1, s.ge_d) / (W * L)
        out[:, 6:] = _dot(s.ms[:, None] * cross(s.Gs - s.fr.C, s.ge_d[:, None]),
                          s.a[:, None]) / (W * L)
        if self.tangential == "law":  # the law's lateral forces change with the yaw rate
            ft = W * ((s.ct_d * s.lam)[..., None] * s.t + (s.cl_d * s.lam)[..., None] * s.l)
            out[:, :3] += ft.sum(axis=1) / W
            out[:, 3:6] += cross(s.A - s.fr.p1[:, None], ft).sum(axis=1) / (W * L)
            out[:, 6:] += _dot(cross(s.A - s.fr.C, ft), s.a[:, None]) / (W * L)
        return out

    def _equilibrium_gamma(self, s: _State, rt: FrameRates, v: np.ndarray) -> np.ndarray:
        """γ = −Ë⁰ of the equilibrium rows (k, 10) at (q, f̂) with rates v = (q̇, f̂̇) (k, 21)
        and the frames' rates ``rt``: every quantity's first derivative and its second at zero
        acceleration (drift), the products expanded (docs/suspension.md, "Velocities and
        accelerations")."""
        c = self
        W, L = c.weight, c.length
        k = v.shape[0]
        nv = self.robot.nv
        a, ad, add = s.a, rt.ad, rt.add
        shape4 = (k, 4, 3)
        A3 = np.broadcast_to
        ad4, add4, a4 = A3(ad[:, None], shape4), A3(add[:, None], shape4), A3(a[:, None], shape4)
        # contact points, pivots, masses: velocities and drift accelerations
        Ad, Add = c.terrain.contact_point_rates(s.geo, rt.Bd.reshape(-1, 3),
                                                rt.Bdd.reshape(-1, 3), ad4.reshape(-1, 3),
                                                add4.reshape(-1, 3))
        Ad, Add = Ad.reshape(shape4), Add.reshape(shape4)
        Cd, Cdd = rt.Cd, rt.Cdd
        mr, mw = c.rocker_masses[:, None], c.wheel_masses[:, None]
        ms = s.ms[:, None]
        Gsd = (mr * rt.Xrd + mw * rt.Bd) / ms
        Gsdd = (mr * rt.Xrdd + mw * rt.Bdd) / ms
        Gd = (c.chassis_mass * rt.p1d + (ms * Gsd).sum(axis=1)) / c.mass
        Gdd = (c.chassis_mass * rt.p1dd + (ms * Gsdd).sum(axis=1)) / c.mass
        # normals, forward and lateral directions
        T3 = c.terrain.third(s.A[..., 0], s.A[..., 1])
        vx, vy = Ad[..., 0], Ad[..., 1]
        md = np.zeros(shape4)
        mdd = np.zeros(shape4)
        md[..., :2] = -_mv(s.H, Ad[..., :2])
        mdd[..., :2] = -_mv(s.H, Add[..., :2])
        mdd[..., 0] -= T3[..., 0] * vx * vx + 2.0 * T3[..., 1] * vx * vy + T3[..., 2] * vy * vy
        mdd[..., 1] -= T3[..., 1] * vx * vx + 2.0 * T3[..., 2] * vx * vy + T3[..., 3] * vy * vy
        n, nd, ndd = _unit_rates(s.m, md, mdd)
        # the crosses in stacks: one call for each group of products (small arrays: the calls,
        # not the flops, cost)
        wdd_parts = cross(np.stack([ad4, a4, add4, ad4, a4]), np.stack([n, nd, n, nd, ndd]))
        wd = wdd_parts[0] + wdd_parts[1]
        wdd = wdd_parts[2] + 2.0 * wdd_parts[3] + wdd_parts[4]
        t, td, tdd = _unit_rates(s.w, wd, wdd)
        lp = cross(np.stack([nd, n, ndd, nd, n]), np.stack([t, td, t, td, tdd]))
        ld = lp[0] + lp[1]
        ldd = lp[2] + 2.0 * lp[3] + lp[4]
        # forces
        fd = v[:, nv:]
        lamd = fd[:, :4]
        kd = fd[:, 6][:, None]
        if c.tangential == "law":  # F = (c_t + δ(ν_x − ν_ψ y))λ, L = (κ + c_l + ν_ψ x)λ
            nxd, npd = fd[:, 4:5], fd[:, 5:6]
            rhod = c.driven_mask * (nxd - npd * c.contact_y) + s.ct_d
            Fd = rhod * s.lam + s.rho * lamd
            Fdd0 = s.ct_dd * s.lam + 2.0 * rhod * lamd
            gld = kd + s.cl_d + npd * c.contact_x
            latd = gld * s.lam + s.gl * lamd
            latdd0 = s.cl_dd * s.lam + 2.0 * gld * lamd
        else:
            Fd = np.zeros((k, 4))
            Fd[:, _DRIVEN] = fd[:, 4:6]
            Fdd0 = np.zeros((k, 4))
            latd = kd * s.lam + s.kappa[:, None] * lamd
            latdd0 = 2.0 * kd * lamd
        lam, F = s.lam[..., None], s.F[..., None]
        kl = s.lat[..., None]
        kld = latd[..., None]
        lamd3, Fd3 = lamd[..., None], Fd[..., None]
        f = s.forces
        f_d = W * (lamd3 * n + lam * nd + Fd3 * t + F * td + kld * s.l + kl * ld)
        f_dd = W * (2.0 * lamd3 * nd + lam * ndd + Fdd0[..., None] * t + 2.0 * Fd3 * td
                    + F * tdd + latdd0[..., None] * s.l + 2.0 * kld * ld + kl * ldd)
        ge, ge_d, ge_dd = (A3(x[:, None], shape4) for x in (s.ge, s.ge_d, s.ge_dd))
        p1, p1d, p1dd = (x[:, None] for x in (s.fr.p1, rt.p1d, rt.p1dd))
        M = c.mass
        out = np.empty((k, 10))
        out[:, :3] = (f_dd.sum(axis=1) + M * s.ge_dd) / W
        r1, r1d, r1dd = s.A - p1, Ad - p1d, Add - p1dd
        g1, g1d, g1dd = (A3(x, shape4) for x in (s.G[:, None] - p1, Gd[:, None] - p1d,
                                                  Gdd[:, None] - p1dd))
        rc, rcd, rcdd = s.A - s.fr.C, Ad - Cd, Add - Cdd
        gs, gsd, gsdd = s.Gs - s.fr.C, Gsd - Cd, Gsdd - Cdd
        left = np.stack([r1dd, r1d, r1, g1dd, g1d, g1,
                         rc, rcd, rcd, rc, rcdd, rc, gs, gsd, gs, gsdd, gsd, gs])
        right = np.stack([f, f_d, f_dd, ge, ge_d, ge_dd,
                          f, f, f_d, f_d, f, f_dd, ge, ge, ge_d, ge, ge_d, ge_dd])
        X = cross(left, right)
        out[:, 3:6] = (X[0] + 2.0 * X[1] + X[2]).sum(axis=1)
        out[:, 3:6] += M * (X[3, :, 0] + 2.0 * X[4, :, 0] + X[5, :, 0])
        out[:, 3:6] /= W * L
        Wi = X[6] + ms * X[12]
        Wid = X[7] + X[9] + ms * (X[13] + X[14])
        Widd = X[10] + 2.0 * X[8] + X[11] + ms * (X[15] + 2.0 * X[16] + X[17])
        out[:, 6:] = (_dot(Wi, add4) + 2.0 * _dot(Wid, ad4) + _dot(Widd, a4)) / (W * L)
        return -out

    def phi_t(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> np.ndarray:
        """∂Φ/∂t (21,): the kinematic rows' and the equilibrium rows'."""
        s = self._state(q, f, sample)
        return np.concatenate([self.kinematic.phi_t(s.kin, sample),
                               self._equilibrium_phi_t(s)[0]])

    def gamma(self, q: np.ndarray, f: np.ndarray, v: np.ndarray,
              sample: MotionSample) -> np.ndarray:
        """γ (21,) at (q, f̂) with rates v = (q̇, f̂̇) (21,): Φ_x·ẍ = γ."""
        s = self._state(q, f, sample)
        v = np.asarray(v, dtype=float)
        rt = self._single_rates(s, v[:self.robot.nv])
        return np.concatenate([self.kinematic.gamma(s.kin, sample),
                               self._equilibrium_gamma(s, rt, v[None])[0]])

    def residual(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> np.ndarray:
        """Φ (21,): the kinematic rows, then the scaled equilibrium rows."""
        s = self._state(q, f, sample)
        return np.concatenate([self.kinematic.residual(s.kin, sample),
                               self._equilibrium(s)[0]])

    def jacobian(self, q: np.ndarray, f: np.ndarray, sample: MotionSample) -> np.ndarray:
        """∂Φ/∂(dq, df̂) (21, 21), dq in the tangent space (``pin.integrate``)."""
        s = self._state(q, f, sample)
        J = np.zeros((len(self.row_names), self.nv))
        J[:11, :self.robot.nv] = self.kinematic.jacobian(s.kin, sample)
        J[11:] = self._equilibrium_jacobian(s)[0]
        return J

    # -- blocks of configurations (path-driven plans) ---------------------------------------
    def block_state(self, Q: np.ndarray, H: np.ndarray, J: np.ndarray, targets: Any,
                    start: np.ndarray | None = None) -> _State:
        """The state of k configurations x = (q, f̂) (Q: (k, nq + 7)) from their frames H, J of
        :func:`spring_frames` (k, 13, …) and the targets' rows (a grid: the felt accelerations
        and headings); ``start``: (k, 4) rim angles of nearby contacts (curved surfaces)."""
        nq = self.robot.nq
        fr = Frames(Q[:, :nq], H, J)
        k = Q.shape[0]
        geo = self.terrain.disc_contact(fr.B.reshape(-1, 3), np.repeat(fr.a, 4, axis=0),
                                        self.radius, labels=self._labels * k,
                                        start=None if start is None else start.reshape(-1))
        yr = getattr(targets, "felt_yaw_rate", None)
        return _State(self, fr, geo, Q[:, nq:], self.effective_gravity_grid(targets),
                      None if yr is None else self.friction_coefficients(yr))

    def _picked(self) -> StandardBlockRows:
        if self.block_rows is None:
            raise SolverError("the block rows are those of a path-driven plan (ground drivers)")
        return self.block_rows

    def block_residual(self, s: _State, H5: np.ndarray, targets: Any) -> np.ndarray:
        """Φ (k, 21) of a block's state; H5 the frames 0–4 (chassis, wheels) of its H."""
        k = s.f.shape[0]
        out = np.empty((k, 21))
        out[:, :4] = s.geo.gap.reshape(k, 4)
        out[:, 4:11] = self._picked().residual(H5, s.q, targets)[:, _PICKED]
        out[:, 11:] = self._equilibrium(s)
        return out

    def block_scale(self, s: _State, H5: np.ndarray, targets: Any) -> np.ndarray:
        """Row scales (k, 21): the contact rows' |B|·|n| + |n·B − gap| (``ContactConstraint``),
        the picked standard rows', 1 for the equilibrium rows."""
        k = s.f.shape[0]
        out = np.ones((k, 21))
        B, n = s.fr.B, s.geo.normal.reshape(k, 4, 3)
        out[:, :4] = (_dot(np.abs(B), np.abs(n))
                      + np.abs(_dot(B, n) - s.geo.gap.reshape(k, 4)))
        out[:, 4:11] = self._picked().scale(H5, s.q, targets)[:, _PICKED]
        return out

    def block_jacobian(self, s: _State, H5: np.ndarray, J5: np.ndarray) -> np.ndarray:
        """Φ_x (k, 21, 21): the contact rows g_B·J_B + (a × g_a)·J_ω₁, the picked standard rows,
        the equilibrium rows."""
        k = s.f.shape[0]
        nv = self.robot.nv
        out = np.zeros((k, 21, self.nv))
        geo, fr = s.geo, s.fr
        axis_term = cross(np.repeat(fr.a, 4, axis=0), geo.g_a).reshape(k, 4, 3)
        out[:, :4, :nv] = (np.einsum("kwi,kwin->kwn", geo.g_B.reshape(k, 4, 3), fr.JB)
                           + np.einsum("kwi,kin->kwn", axis_term, fr.J1[:, 3:]))
        out[:, 4:11, :nv] = self._picked().jacobian(H5, J5)[:, _PICKED]
        out[:, 11:] = self._equilibrium_jacobian(s)
        return out

    def block_phi_t(self, s: _State, targets: Any) -> np.ndarray:
        """Φ_t (k, 21)."""
        k = s.f.shape[0]
        out = np.zeros((k, 21))
        out[:, 4:11] = StandardBlockRows.phi_t(targets)[:, _PICKED]
        out[:, 11:] = self._equilibrium_phi_t(s)
        return out

    def block_gamma(self, s: _State, H5: np.ndarray, V: np.ndarray, A0: np.ndarray,
                    v: np.ndarray, targets: Any) -> np.ndarray:
        """γ (k, 21) at rates v (k, 21), V = J·q̇ and A0 the frames' velocities and drifts
        (k, 13, 6): the contact rows −(g_B·B̈₀ + g_a·ä₀ + the quadratic terms), the picked
        standard rows, the equilibrium rows."""
        k = s.f.shape[0]
        rt = FrameRates(s.a, V, A0)
        geo = s.geo
        Bd, ad = rt.Bd.reshape(-1, 3), np.repeat(rt.ad, 4, axis=0)
        out = np.empty((k, 21))
        out[:, :4] = -(_dot(geo.g_B, rt.Bdd.reshape(-1, 3))
                       + _dot(geo.g_a, np.repeat(rt.add, 4, axis=0))
                       + geo.second_order(Bd, ad)).reshape(k, 4)
        out[:, 4:11] = self._picked().gamma(H5, V[:, :5], A0[:, :5], targets)[:, _PICKED]
        out[:, 11:] = self._equilibrium_gamma(s, rt, v)
        return out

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
            kin = s.kin
            phi_k = self.kinematic.residual(kin, sample)
            phi = np.concatenate([phi_k, self._equilibrium(s)[0]])
            tol_k = row_tolerance(self.kinematic.scale(kin, sample), tol, ROUNDOFF)
            norm = float(np.max(np.abs(phi)))
            history.append(norm)
            if np.all(np.abs(phi_k) <= tol_k) and np.all(np.abs(phi[11:]) <= FORCE_TOL):
                return self._result(s, it, norm, sample)
            if it == max_iterations:
                break
            J = np.zeros((len(self.row_names), self.nv))
            J[:11, :nvq] = self.kinematic.jacobian(kin, sample)
            J[11:] = self._equilibrium_jacobian(s)[0]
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

    def force_columns(self, s: _State) -> np.ndarray:
        """(k, 20) the forces of a state (N, N·m): the normal forces λ, the longitudinal forces F
        and the lateral forces κλ of wheels 6..9, the driving torques of wheels 6..9 about their
        axis, τ = −a·((A − B) × f) (zero on a free wheel: only F has a moment about the axle),
        and the spring torques −k(α − α⁰) on rockers 2..5."""
        W = self.weight
        k = s.f.shape[0]
        out = np.empty((k, 20))
        out[:, :4] = W * s.lam
        out[:, 4:8] = W * s.F
        out[:, 8:12] = W * s.lat
        # zero on a free wheel (no motor): drops the round-off of the normal and lateral forces'
        # moments about its axle
        out[:, 12:16] = np.where(self.driven_mask > 0.0,
                                 -_dot(cross(s.A - s.fr.B, s.forces), s.a[:, None]), 0.0)
        out[:, 16:] = -self.stiffness * (s.q[:, self.rocker_q] - self.neutral)
        return out

    def _result(self, s: _State, iterations: int, norm: float,
                sample: MotionSample) -> Equilibrium:
        cols = self.force_columns(s)[0]
        normal = cols[:4]
        low = np.nonzero(normal < 0.0)[0]
        if low.size:
            wheels = " and ".join(f"wheel {self.robot.corners[i].corner.wheel} "
                                  f"(λ = {normal[i]:.4g} N)" for i in low)
            verb = "lifts" if low.size == 1 else "lift"
            raise LiftOffError(f"{wheels} would need a negative normal force: the equilibrium "
                               f"has no solution on the ground, it {verb} off", q=s.q[0],
                               time=sample.t)
        return Equilibrium(q=s.q[0].copy(), normal=normal, longitudinal=cols[4:8],
                           lateral=cols[8:12], lateral_ratio=float(s.kappa[0]),
                           motor_torque=cols[12:16], spring_torque=cols[16:],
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
