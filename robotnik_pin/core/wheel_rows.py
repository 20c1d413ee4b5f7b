"""The rows the wheel-driven mode adds, and the constraint sets a mode's plan chooses.

- :class:`EncoderDriverConstraint` — the rear wheels' rotations relative to the chassis,
  ρ_w = q_rocker + q_wheel, follow the encoder angles θ_w(t) (rows 'encoder_6', 'encoder_8').
- :class:`FreeFrontConstraint` — the free front wheels of a ``rear`` drive under a slip map roll
  at their own ground speed (rows 'free_7', 'free_9'; docs/slip.md, "Drive configurations").
- :class:`ChassisRows` — the chassis rows of the coordinates a plan prescribes (a subset of
  :class:`~robotnik_pin.core.constraints.ChassisConstraint`).
- :class:`PlanarRollingConstraint` — three velocity-level rows A(q)·v = b(t) that give x, y and φ
  of the chassis from the rolling of the rear wheels (docs/wheel-driven.md, "Rolling rows"):

      r_speed   = u·v_P − (R/2)·(θ̇_6 + θ̇_8) = 0
      r_lateral = n·v_P                     = 0
      r_yaw     = φ̇₁ − (R/a)·(θ̇_6 − θ̇_8)   = 0

  with P = p₁ − h·c the ground point under the CM (c = R₁·e_z), v_P = ṗ₁ − h·ω₁ × c,
  u = (cos φ₁, sin φ₁, 0) and n = (−sin φ₁, cos φ₁, 0) the heading and its left normal, φ₁ the
  chassis' Z-Y-X yaw, θ_w the Z-X-Y spin angles of wheels 6 and 8 (the paper's DOF). These are
  exactly what the path-driven modes impose (G on the path, yaw = heading, θ̇_w from the ideal
  differential drive), so path-driven runs satisfy them. A velocity-level row has no position
  residual: during the position problem the plan holds x, y and φ at the integrated values
  (rows 'chassis_x', 'chassis_y', 'chassis_phi' with the integrator's targets).

:func:`constraint_sets` builds the position set and the velocity set of a plan.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robotnik_pin.core.constraints import (
    ChassisConstraint,
    Constraint,
    ConstraintSet,
    ContactConstraint,
    DriverConstraint,
    RollingConstraint,
    _InPlaceConstraint,
    _LinearConstraint,
    _spin_selector,
)
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.motion.modes import CHASSIS_COORDINATES, ChassisPlan, MotionSample
from robotnik_pin.motion.slip import SlipMap
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.rotations import cross

__all__ = [
    "ChassisRows",
    "EncoderDriverConstraint",
    "FreeFrontConstraint",
    "PlanarRollingConstraint",
    "TerrainRollingConstraint",
    "constraint_sets",
    "row_table",
]

_WHEELS = (0, 2)  # wheels 6 and 8 in the corner order 6, 7, 8, 9


class EncoderDriverConstraint(Constraint):
    """ρ_w − θ_w(t) for wheels 6 and 8, ρ_w = q_rocker + q_wheel (rad; rows 'encoder_6', 'encoder_8').

    Linear in q: the Jacobian is a constant selector, Φ_t = −θ̇_w(t), γ = θ̈_w(t).
    """

    name = "encoder"
    row_names = ("encoder_6", "encoder_8")

    def __init__(self, robot: RobotModel) -> None:
        self.C = np.zeros((2, robot.nv))
        self._iq = np.zeros((2, 2), dtype=int)
        for i, w in enumerate((6, 8)):
            c = robot.corner(w)
            self.C[i, c.rocker_v] = self.C[i, c.wheel_v] = 1.0
            self._iq[i] = (c.rocker_q, c.wheel_q)

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """ρ_w(q) − θ_w(t) (rad), not wrapped: both sides are continuous angles."""
        return k.q[self._iq[:, 0]] + k.q[self._iq[:, 1]] - s.wheel_angles

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """|q_rocker| + |q_wheel| + |θ_w(t)| (rad)."""
        return np.abs(k.q[self._iq]).sum(axis=1) + np.abs(s.wheel_angles)

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The constant selector of q_rocker + q_wheel."""
        return self.C

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """−θ̇_w(t)."""
        return -np.asarray(s.wheel_rates, dtype=float)

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """θ̈_w(t) (the rows are linear in q)."""
        return np.asarray(s.wheel_accelerations, dtype=float)


class FreeFrontConstraint(_LinearConstraint):
    """The free front wheels of a ``rear`` drive roll at their own ground speed (docs/slip.md).

    Under a slip map the driven rear treads slip, and a free front wheel, which nothing drives,
    rolls without longitudinal slip: its centre moves forward at v_x − φ̇·y_w (y₇ = −a/2,
    y₉ = +a/2) and R·ρ̇_w equals that speed. Integrated from the start (ρ_w⁰ = ρ_rear⁰), with
    s(t) = ∫v_x dt the distance of P's forward motion and φ_w(t) the map's yaw, both from the
    sample:

        free_7 = ρ7 − ρ6 − δ₇(t),  R·δ₇ = s − R(θ6 − θ6⁰) + (a/2)(φ_w − φ⁰)
        free_9 = ρ9 − ρ8 − δ₉(t),  R·δ₉ = s − R(θ8 − θ8⁰) − (a/2)(φ_w − φ⁰)

    Linear in q: the selector of :class:`~robotnik_pin.core.constraints.RollingConstraint`,
    Φ_t = −δ̇, γ = δ̈. With ideal rolling δ ≡ 0: the rows are ``rolling_7``, ``rolling_9``.

    Args:
        robot: The robot model (R, a).
        origin: (θ₆⁰, θ₈⁰, φ⁰), the start's rear angles (rad) and yaw (rad).
    """

    name = "free_front"

    def __init__(self, robot: RobotModel, origin: tuple[float, float, float]) -> None:
        rows = np.array([_spin_selector(robot, 7) - _spin_selector(robot, 6),
                         _spin_selector(robot, 9) - _spin_selector(robot, 8)])
        super().__init__(robot, rows, ("free_7", "free_9"))
        self.R = robot.wheel_radius
        self.half = 0.5 * robot.params.track
        self.origin = tuple(float(v) for v in origin)

    def offsets(self, s: MotionSample) -> np.ndarray:
        """(2, 3): δ₇, δ₉ (rad) and their first two time derivatives at the sample."""
        t6, t8, f0 = self.origin
        sd = np.asarray(s.s_derivs, dtype=float)[:3]
        th = np.array([s.wheel_angles, s.wheel_rates, s.wheel_accelerations], dtype=float)
        head = np.asarray(s.heading, dtype=float)[:3] - np.array([f0, 0.0, 0.0])
        rear = th - np.array([[t6, t8], [0.0, 0.0], [0.0, 0.0]])
        out = np.empty((2, 3))
        out[0] = (sd - self.R * rear[:, 0] + self.half * head) / self.R
        out[1] = (sd - self.R * rear[:, 1] - self.half * head) / self.R
        return out

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """ρ7 − ρ6 − δ₇, ρ9 − ρ8 − δ₉ (rad)."""
        np.matmul(self._qsel, k.q, out=out)
        out -= self.offsets(s)[:, 0]

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """|C|·|q_joints| + |δ| (rad)."""
        super().calc_scale(k, s, out)
        out += np.abs(self.offsets(s)[:, 0])

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """−δ̇ (rad/s)."""
        out[:] = -self.offsets(s)[:, 1]

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """δ̈ (rad/s²; the rows are linear in q)."""
        out[:] = self.offsets(s)[:, 2]


class ChassisRows(Constraint):
    """The rows of :class:`ChassisConstraint` for the coordinates in ``coordinates``.

    Args:
        robot: The robot model.
        coordinates: A subset of ``("x", "y", "z", "phi", "theta", "psi")``.
    """

    name = "chassis"

    def __init__(self, robot: RobotModel, coordinates: tuple[str, ...]) -> None:
        self.full = ChassisConstraint(robot)
        self.index = np.array([CHASSIS_COORDINATES.index(c) for c in coordinates], dtype=int)
        self.row_names = tuple(self.full.row_names[i] for i in self.index)

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The selected rows of :meth:`ChassisConstraint.residual`."""
        return self.full.residual(k, s)[self.index]

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The selected rows of :meth:`ChassisConstraint.scale`."""
        return self.full.scale(k, s)[self.index]

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The selected rows of :meth:`ChassisConstraint.jacobian`."""
        return self.full.jacobian(k, s)[self.index]

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The selected rows of :meth:`ChassisConstraint.phi_t`."""
        return self.full.phi_t(k, s)[self.index]

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The selected rows of :meth:`ChassisConstraint.gamma`."""
        return self.full.gamma(k, s)[self.index]


def _zero_sample() -> MotionSample:
    """A sample whose targets and their derivatives are all zero: the γ of the driver and chassis
    rows at it is minus their drift (the rows' second derivative at zero acceleration)."""
    z2, z3 = np.zeros(2), np.zeros(3)
    return MotionSample(t=0.0, mode="", section=0, s_derivs=np.zeros(5), curvature=0.0,
                        wheel_angles=z2, wheel_rates=z2, wheel_accelerations=z2, position=z3,
                        velocity=z3, acceleration=z3, euler=z3, euler_rate=z3,
                        euler_acceleration=z3, felt_acceleration=np.zeros((3, 2)),
                        heading=z3)


class PlanarRollingConstraint(_InPlaceConstraint):
    """The velocity-level rolling rows (module docstring): A(q)·v = 0.

    ``jacobian`` is A(q) (3 × nv), ``phi_t`` is −b = 0 and ``gamma`` = −Ȧ·v (the rows' drift at
    zero generalised acceleration, with a minus). ``residual`` is zero: the rows have no position
    function; the position problem holds x, y and φ instead (:func:`constraint_sets`).

    The wheels' spin rows D_w and the chassis' yaw row Y₁, and their drifts, are those of
    :class:`DriverConstraint` and :class:`ChassisConstraint` (their Jacobian rows, and their γ at a
    sample of zero targets: minus the drift).
    """

    name = "rolling_planar"
    row_names = ("rolling_speed", "rolling_lateral", "rolling_yaw")

    def __init__(self, robot: RobotModel, slip: SlipMap | None = None) -> None:
        self.R = robot.wheel_radius
        self.a = robot.params.track
        self.h = robot.params.cm_height
        #: The slip map of the rows (docs/slip.md; default: the parameters' ``[slip]``).
        self.slip = SlipMap.from_parameters(robot.params) if slip is None else slip
        self._kR, self._kL = self.slip.speed_coefficients
        self._kY = float(self.slip.yaw_coefficient(0.0)[0])  # constant but for ``power``
        self.driver = DriverConstraint(robot)
        self.chassis = ChassisConstraint(robot)
        self._zero = _zero_sample()
        nv = robot.nv
        self._D = np.empty((2, nv))
        self._C = np.empty((6, nv))
        self._C_key: tuple[int, int] | None = None
        self._g2 = np.empty(2)
        self._g6 = np.empty(6)

    def _chassis_rows(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The chassis rows' Φ_q (6 × nv) at k's configuration, once per
        :meth:`Kinematics.update` (the Jacobian and γ both need its yaw row)."""
        key = (id(k), k.version)
        if self._C_key != key:
            self.chassis.calc_jacobian(k, s, self._C)
            self._C_key = key
        return self._C

    def _frames(self, k: Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """u = (cos φ₁, sin φ₁, 0), n = (−sin φ₁, cos φ₁, 0) from R₁ (Z-Y-X yaw), and c = R₁·e_z."""
        R = k.R1
        r00, r10 = float(R[0, 0]), float(R[1, 0])
        norm = math.hypot(r00, r10)
        cf, sf = r00 / norm, r10 / norm
        return np.array([cf, sf, 0.0]), np.array([-sf, cf, 0.0]), R[:, 2]

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero: velocity-level rows have no position residual."""
        out[:] = 0.0

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero (no position residual)."""
        out[:] = 0.0

    def _yaw_coefficient(self, s: MotionSample) -> tuple[float, float]:
        """k_Y and k̇_Y of the slip map at the sample's wheel-rate difference Δω = θ̇₆ − θ̇₈
        (constant but for the ``power`` model, whose χ follows Δω(t))."""
        if self.slip.model != "power":
            return self._kY, 0.0
        r, acc = s.wheel_rates, s.wheel_accelerations
        k, kd, _ = self.slip.yaw_coefficient(float(r[0] - r[1]), float(acc[0] - acc[1]))
        return float(k), float(kd)

    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """A(q, t): rows uᵀ·J_P − (k_R D₆ + k_L D₈), nᵀ·J_P + x_ICR·Y₁, Y₁ − k_Y (D₆ − D₈).

        J_P = J_lin,1 + h·[c]×·J_ω,1 maps v to v_P; D_w = θ row of E⁻¹(e_w)·J_ω,w; Y₁ = φ row of
        E⁻¹(e₁)·J_ω,1; k_R, k_L, k_Y and x_ICR those of the slip map (docs/slip.md; ideal rolling:
        R/2, R/2, R/a, 0).
        """
        D = self._D
        self.driver.calc_jacobian(k, s, D)
        C = self._chassis_rows(k, s)
        u, n, c = self._frames(k)
        Jang = k.J1[3:]
        JP = C[:3] + self.h * cross(c[None, :], Jang.T).T  # [c]×·J_ω column by column
        kY, _ = self._yaw_coefficient(s)
        out[0] = u @ JP - (self._kR * D[0] + self._kL * D[1])
        out[1] = n @ JP + self.slip.x_icr * C[3]
        out[2] = C[3] - kY * (D[0] - D[1])

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero: b(t) = 0 (the wheels' rates enter through the driver rows)."""
        out[:] = 0.0

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """−(d/dt of A(q)·v at a = 0); needs :meth:`Kinematics.update_velocity`.

        d/dt(u·v_P) = φ̇₁·(n·v_P) + u·a_P,0;  d/dt(n·v_P) = −φ̇₁·(u·v_P) + n·a_P,0, with
        a_P,0 = p̈₁,0 − h·(α₁,0 × c + ω₁ × (ω₁ × c)); the angle rows' drifts from the driver and
        chassis rows' γ at zero targets.
        """
        g2, g6 = self._g2, self._g6
        self.driver.calc_gamma(k, self._zero, g2)  # −θ̈_w at a = 0
        self.chassis.calc_gamma(k, self._zero, g6)  # −(p̈₁,0, ë₁ at a = 0)
        u, n, c = self._frames(k)
        w1 = k.omega1
        wc = cross(w1, c)
        vP = k.p1d - self.h * wc
        aP0 = k.p1dd0 - self.h * (cross(k.alpha1_0, c) + cross(w1, wc))
        phid = float(self._chassis_rows(k, s)[3] @ k.v)  # φ̇₁ = Y₁·v
        th6, th8 = -g2[0], -g2[1]  # θ̈_w at a = 0
        phidd = -g6[3]  # φ̈₁ at a = 0
        kY, kYd = self._yaw_coefficient(s)
        if kYd:  # the power model: k_Y(t) through Δω(t), −k̇_Y·(D₆ − D₈)·v
            D = self._D
            self.driver.calc_jacobian(k, s, D)
            spin = float((D[0] - D[1]) @ k.v)
        else:
            spin = 0.0
        out[0] = -(phid * float(n @ vP) + float(u @ aP0) - (self._kR * th6 + self._kL * th8))
        out[1] = -(-phid * float(u @ vP) + float(n @ aP0) + self.slip.x_icr * phidd)
        out[2] = -(phidd - kY * (th6 - th8) - kYd * spin)


class TerrainRollingConstraint(_InPlaceConstraint):
    """The rear wheels roll on the terrain: three velocity-level rows A(q)·v = 0 for the
    wheel-driven mode on any ground (docs/suspension.md, "the wheel-driven mode on terrain").

    Rows 'rolling_6', 'rolling_8': the material point of the tyre at the contact A does not slip
    along the tyre's heading, v_mat·t = 0 with v_mat = v_B + ω_w × (A − B) and
    t = (a × n)/|a × n| in the surface's tangent plane: Jacobian row t·J_B + ((A − B) × t)·J_ω,w,
    γ = −[t·(B̈⁰ + α_w⁰ × r + ω_w × ṙ) + v_mat·ṫ] (r = A − B, ṙ = Ȧ − Ḃ with Ȧ the contact
    point's rate, ṫ from ṅ and ȧ). Row 'rolling_lateral': the planar model's n·v_P = 0
    (:class:`PlanarRollingConstraint`).
    """

    name = "rolling_terrain"
    row_names = ("rolling_6", "rolling_8", "rolling_lateral")
    _WHEELS = (0, 2)  # wheels 6 and 8 in the corner order 6, 7, 8, 9

    def __init__(self, robot: RobotModel, contact: ContactConstraint) -> None:
        self.contact = contact
        self.terrain = contact.terrain
        self.planar = PlanarRollingConstraint(robot)
        self._p3 = np.empty(3)
        self._J3 = np.empty((3, robot.nv))

    def _tangents(self, k: Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
        """The rear contacts' r = A − B, the heading t, |a × n| and the contact geometry."""
        geo = self.contact._geometry(k)
        w = list(self._WHEELS)
        A = geo.point[w]
        n = self.terrain.normal(A[:, 0], A[:, 1])
        c = cross(np.broadcast_to(k.axis, n.shape), n)
        cn = np.linalg.norm(c, axis=1)
        return A - k.B[w], c / cn[:, None], cn, geo

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero: velocity-level rows."""
        out[:] = 0.0

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero (no position residual)."""
        out[:] = 0.0

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero: b(t) = 0 (the wheels' rates enter through the encoder rows)."""
        out[:] = 0.0

    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """t·J_B + ((A − B) × t)·J_ω,w for wheels 6, 8; the planar lateral row."""
        r, t, _, _ = self._tangents(k)
        for j, i in enumerate(self._WHEELS):
            out[j] = t[j] @ k.JB[i] + cross(r[j], t[j]) @ k.Jw_ang[i]
        self.planar.calc_jacobian(k, s, self._J3)
        out[2] = self._J3[1]

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """−(d/dt of the rows' A(q)·v at a = 0); needs :meth:`Kinematics.update_velocity`."""
        r, t, cn, geo = self._tangents(k)
        w = list(self._WHEELS)
        ad = np.array(k.axis_rate_floats)
        add = np.array(k.axis_drift_floats)
        Ad, _ = self.terrain.contact_point_rates(geo, k.Bd, k.Bdd0,
                                                 np.broadcast_to(ad, k.B.shape),
                                                 np.broadcast_to(add, k.B.shape))
        A = geo.point[w]
        g = self.terrain.gradient(A[:, 0], A[:, 1])
        H = self.terrain.hessian(A[:, 0], A[:, 1])
        m = np.column_stack([-g[:, 0], -g[:, 1], np.ones(2)])
        mn = np.linalg.norm(m, axis=1)[:, None]
        n = m / mn
        md = np.zeros((2, 3))
        md[:, :2] = -np.einsum("kij,kj->ki", H, Ad[w, :2])
        nd = (md - np.sum(n * md, axis=1)[:, None] * n) / mn
        cd = cross(np.broadcast_to(ad, n.shape), n) + cross(np.broadcast_to(k.axis, n.shape), nd)
        td = (cd - np.sum(t * cd, axis=1)[:, None] * t) / cn[:, None]
        om = k.omega_w[w]
        vmat = k.Bd[w] + cross(om, r)
        amat = k.Bdd0[w] + cross(k.alpha_w0[w], r) + cross(om, Ad[w] - k.Bd[w])
        out[:2] = -(np.sum(t * amat, axis=1) + np.sum(vmat * td, axis=1))
        self.planar.calc_gamma(k, s, self._p3)
        out[2] = self._p3[1]


def constraint_sets(robot: RobotModel, terrain: Terrain,
                    plan: ChassisPlan) -> tuple[ConstraintSet, ConstraintSet]:
    """The position set and the velocity set of a driving mode's plan.

    Both hold the contact rows (4), the front wheels' rolling with the rear ones (2; for a plan's
    free front wheels :class:`FreeFrontConstraint`) and the drivers (2: the paper's θ_w, or the
    encoder angles). The position set adds all six chassis rows
    (prescribed targets, or for a rolling plan x, y, φ held at the integrated values); the velocity
    set, which also serves the acceleration problem, the prescribed chassis rows plus, for a
    rolling plan, the three velocity-level rolling rows. For the path-driven plan both are one set.
    """
    drivers: Constraint = (DriverConstraint(robot) if plan.drivers == "ground"
                           else EncoderDriverConstraint(robot))
    contact = ContactConstraint(robot, terrain)
    rolling: Constraint = (RollingConstraint(robot) if plan.free_front is None
                           else FreeFrontConstraint(robot, plan.free_front))
    position = ConstraintSet([contact, rolling, ChassisConstraint(robot), drivers])
    if plan.planar is None:
        return position, position
    velocity = ConstraintSet([contact, rolling, ChassisRows(robot, plan.prescribed),
                              PlanarRollingConstraint(robot), drivers])
    return position, velocity


#: What each group of rows says (``robotnik-pin equations``).
_GROUP_TEXT = {
    "contact": "tyre on the ground: gap of the lowest rim point (holonomic)",
    "rolling": "front wheel turns with the rear wheel of its side, ρ7 = ρ6, ρ9 = ρ8 (holonomic)",
    "free_front": "free front wheel of a rear drive rolls at its own ground speed under the slip "
                  "map, ρ7 − ρ6 = δ7(t), ρ9 − ρ8 = δ9(t) (holonomic; docs/slip.md)",
    "chassis": "chassis coordinate = the mode's target (holonomic)",
    "driver": "rear wheel's Z-X-Y spin angle θ_w = θ_w(t), the paper's DOF (holonomic)",
    "encoder": "rear wheel's angle relative to the chassis ρ_w = θ_w(t), an encoder (holonomic)",
    "rolling_planar": "rolling of the rear wheels through the parameters' slip map (ideal, icr, "
                      "power; docs/slip.md), A(q, t)·v = 0 (velocity level)",
}


def group_text(group: str) -> str:
    """What a group of rows says (``robotnik-pin equations``)."""
    return _GROUP_TEXT.get(group, group)


def row_table(robot: RobotModel, terrain: Terrain, plan: ChassisPlan) -> list[dict[str, str]]:
    """The rows of a plan's sets: name, group, the problems that use it, and what it says.

    ``problems`` is ``position+velocity`` for rows in both sets, ``position`` for the rows that
    hold x, y, φ at the integrated values while Newton corrects the rest, ``velocity`` for the
    velocity-level rows (they serve the velocity and acceleration problems and the integrator).
    """
    pos, vel = constraint_sets(robot, terrain, plan)
    in_pos, in_vel = set(pos.row_names), set(vel.row_names)
    out: list[dict[str, str]] = []
    for cs in (pos, vel):
        for c in cs.constraints:
            for name in c.row_names:
                if any(r["row"] == name for r in out):
                    continue
                both = name in in_pos and name in in_vel
                problems = "position+velocity" if both else (
                    "position" if name in in_pos else "velocity")
                text = _GROUP_TEXT.get(c.name, c.name)
                if problems == "position" and c.name == "chassis":
                    text = "chassis coordinate held at the integrated value (position problem)"
                out.append({"row": name, "group": c.name, "problems": problems, "says": text})
    return out
