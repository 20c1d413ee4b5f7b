"""Constraint objects and the constraint groups of the paper, on the Pinocchio model.

A constraint maps (q, t) to residual rows Φ(q, t). It gives

- ``residual``  Φ(q, t);
- ``jacobian``  Φ_q, rows × nv, in the tangent space (``pin.integrate`` convention);
- ``phi_t``     ∂Φ/∂t;
- ``gamma``     γ such that Φ_q·a = γ, i.e. γ = −(Φ̇_q·v) − 2Φ_qt·v − Φ_tt;
- ``scale``     the magnitude of the quantities each row subtracts, so that the solver's tolerance of
  row i is ``tol + c·ε·scale_i`` (docs/kinematics.md, "Tolerances"): a row that subtracts two
  numbers of size X cannot be resolved below about ε·X, e.g. a wheel angle of 1065 rad (one ulp is
  2.3e-13 rad) or a chassis position 2 km from the origin.

The groups mirror the paper (docs/kinematics.md derives every row):

- :class:`ContactConstraint` — tyre–ground contact: the lowest point of each tyre on the terrain (4).
- :class:`RollingConstraint` — the free front wheels roll with the rear wheel of their side (2).
- :class:`ChassisConstraint` — the driving mode's chassis equations: CM position and Z-Y-X angles
  (eqs. 9–18) (6).
- :class:`DriverConstraint` — the prescribed rear-wheel spin angles θ6(t), θ8(t) (2).

4 + 2 + 6 + 2 = 14 = nv: the position, velocity and acceleration problems are square.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import cast

import numpy as np

from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.motion.modes import MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import DiscContact, Terrain
from robotnik_pin.util.rotations import (
    angle_rates,
    angles_from_matrix,
    cross,
    rate_matrix_inverse,
    wrap_to_pi,
)

__all__ = [
    "ChassisConstraint",
    "Constraint",
    "ConstraintSet",
    "ContactConstraint",
    "DriverConstraint",
    "RollingConstraint",
    "standard_constraints",
]


class Constraint(ABC):
    """A group of holonomic constraint rows Φ(q, t) = 0."""

    name: str = "constraint"
    row_names: tuple[str, ...] = ()

    @property
    def size(self) -> int:
        """Number of rows."""
        return len(self.row_names)

    @abstractmethod
    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Φ(q, t), (size,)."""

    @abstractmethod
    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Φ_q (size, nv)."""

    @abstractmethod
    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """∂Φ/∂t (size,)."""

    @abstractmethod
    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """γ (size,); needs :meth:`Kinematics.update_velocity`."""

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Magnitude of the quantities each row subtracts (size,), in the row's unit.

        The round-off of Φ_i is a few ε·scale_i. The default, zeros, suits rows of O(1) terms only
        (the absolute tolerance alone applies); rows whose terms grow along a run override it.
        """
        return np.zeros(self.size)


class ContactConstraint(Constraint):
    """Tyre–ground contact: Φ_i = gap(B_i, a) for the four wheels (rows 'contact_10'…'contact_13').

    Φ̇ = g_B·Ḃ + g_a·ȧ with ȧ = ω₁ × a, so the Jacobian row is g_Bᵀ·J_B + (a × g_a)ᵀ·J_ω.
    """

    name = "contact"

    def __init__(self, robot: RobotModel, terrain: Terrain) -> None:
        self.terrain = terrain
        self.radius = robot.wheel_radius
        self.row_names = tuple(f"contact_{c.corner.contact}" for c in robot.corners)
        self._cache_key: tuple[int, int] | None = None
        self._cache: DiscContact | None = None

    def _geometry(self, k: Kinematics) -> DiscContact:
        key = (id(k), k.version)
        if self._cache_key != key:
            self._cache = self.terrain.disc_contact(k.B, np.broadcast_to(k.axis, k.B.shape),
                                                    self.radius)
            self._cache_key = key
        return cast(DiscContact, self._cache)

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Signed gaps of the four tyres (m)."""
        return self._geometry(k).gap

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """|B|·|n| + |n·B − gap| (m): the terms of n·B and the offset it is compared with.

        On a plane n·x = d that is Σ|B_j n_j| + |d + R·c|: on flat ground about the tyre radius,
        on a slope it grows with the distance travelled.
        """
        g = self._geometry(k)
        nb = np.einsum("ki,ki->k", k.B, g.normal)
        return np.einsum("ki,ki->k", np.abs(k.B), np.abs(g.normal)) + np.abs(nb - g.gap)

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Rows g_Bᵀ·J_B + (a × g_a)ᵀ·J_ω."""
        g = self._geometry(k)
        Jw = k.J1[3:]
        return (np.einsum("ki,kij->kj", g.g_B, k.JB)
                + cross(k.axis[None, :], g.g_a) @ Jw)

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Zero: the terrain does not move."""
        return np.zeros(self.size)

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """−(g_B·B̈₀ + g_a·ä₀ + quadratic velocity terms)."""
        g = self._geometry(k)
        ad = np.broadcast_to(k.axis_rate, k.B.shape)
        add0 = k.axis_drift_acceleration
        return -(np.einsum("ki,ki->k", g.g_B, k.Bdd0) + g.g_a @ add0
                 + g.second_order(k.Bd, ad))


def _spin_selector(robot: RobotModel, wheel: int) -> np.ndarray:
    """Row vector selecting q_rocker + q_wheel (rotation of the wheel relative to the chassis)."""
    row = np.zeros(robot.nv)
    c = robot.corner(wheel)
    row[c.rocker_v] = 1.0
    row[c.wheel_v] = 1.0
    return row


class _LinearConstraint(Constraint):
    """Rows Φ = C·(q_joints) + f(t) with a constant selector C on joint coordinates."""

    def __init__(self, robot: RobotModel, rows: np.ndarray, row_names: Sequence[str]) -> None:
        self.C = rows
        self.row_names = tuple(row_names)
        # Joint coordinates of q sit at idx_q = idx_v + 1 (after the 7-entry free-flyer).
        self._qsel = np.zeros((rows.shape[0], robot.nq))
        self._qsel[:, 7:] = rows[:, 6:]

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """The constant selector."""
        return self.C

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """|C|·|q_joints| (rad): the joint angles the row adds up, e.g. the wheel spins."""
        return np.abs(self._qsel) @ np.abs(k.q)


class RollingConstraint(_LinearConstraint):
    """Front wheels roll with the rear wheel of their side: ρ7 = ρ6, ρ9 = ρ8.

    ρ = q_rocker + q_wheel is the wheel's rotation relative to the chassis. In skid-steer motion the
    contacts on one side share their longitudinal speed, so the free front wheel turns with the
    driven rear one (rows 'rolling_7', 'rolling_9').
    """

    name = "rolling"

    def __init__(self, robot: RobotModel) -> None:
        rows = np.array([_spin_selector(robot, 7) - _spin_selector(robot, 6),
                         _spin_selector(robot, 9) - _spin_selector(robot, 8)])
        super().__init__(robot, rows, ("rolling_7", "rolling_9"))

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """ρ7 − ρ6, ρ9 − ρ8 (rad)."""
        return self._qsel @ k.q

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Zero."""
        return np.zeros(2)

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Zero (linear rows)."""
        return np.zeros(2)


class DriverConstraint(Constraint):
    """The two DOF: the rear wheels' spin angles θ6(t), θ8(t) (rows 'driver_6', 'driver_8').

    θ_w is the wheel's θ in R_w = RotZ(φ)·RotX(ψ)·RotY(θ) (the table's angles of points 6, 8): the
    paper's DOF variables. With e_w = (φ, θ, ψ) of the wheel, ė_w = E(e_w)⁻¹·ω_w, so the Jacobian row
    is the θ row of E⁻¹·J_ω,w and γ = θ̈_w(t) − [E⁻¹(α_w,0 − Ė·ė_w)]_θ.
    """

    name = "driver"
    row_names = ("driver_6", "driver_8")
    _WHEELS = (0, 2)  # positions of wheels 6 and 8 in the corner order 6, 7, 8, 9

    def __init__(self, robot: RobotModel) -> None:
        del robot
        self._cache_key: tuple[int, int] | None = None
        self._cache = (np.zeros((2, 3)), np.zeros((2, 3, 3)))

    def _angles_and_inverse(self, k: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """Z-X-Y angles e_w of wheels 6 and 8 and E(e_w)⁻¹, once per :meth:`Kinematics.update`."""
        key = (id(k), k.version)
        if self._cache_key != key:  # wheel by wheel: the scalar (math) branches are faster
            e = np.array([angles_from_matrix(k.Rw[w], "zxy") for w in self._WHEELS])
            self._cache = (e, np.array([rate_matrix_inverse(row, "zxy") for row in e]))
            self._cache_key = key
        return self._cache

    def _angles(self, k: Kinematics) -> np.ndarray:
        return self._angles_and_inverse(k)[0]

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """θ_w(q) − θ_w(t), wrapped to (−π, π] (rad)."""
        return wrap_to_pi(self._angles(k)[:, 1] - s.wheel_angles)

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """π + |θ_w(t)| (rad): the principal angle θ_w(q) (at most π) and the unbounded target it
        is wrapped against (one ulp of θ = 1065 rad is 2.3e-13 rad)."""
        return np.pi + np.abs(s.wheel_angles)

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """θ rows of E⁻¹·J_ω for wheels 6 and 8."""
        Einv = self._angles_and_inverse(k)[1]
        return np.einsum("kj,kjn->kn", Einv[:, 1], k.Jw_ang[list(self._WHEELS)])

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """−θ̇_w(t)."""
        return -s.wheel_rates

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """θ̈_w(t) − [E⁻¹(α_w,0 − Ė·ė_w)]_θ."""
        e, Einv = self._angles_and_inverse(k)
        edd0 = [cast(np.ndarray, angle_rates(e[i], k.omega_w[w], k.alpha_w0[w], "zxy",
                                             inverse=Einv[i])[1])[1]
                for i, w in enumerate(self._WHEELS)]
        return s.wheel_accelerations - np.array(edd0)


class ChassisConstraint(Constraint):
    """The driving mode's chassis equations: p₁ − p*(t) and (φ₁, θ₁, ψ₁) − e*(t) (Z-Y-X).

    Rows 'chassis_x', 'chassis_y', 'chassis_z', 'chassis_phi', 'chassis_theta', 'chassis_psi'.
    Angle rows: ė₁ = E(e₁)⁻¹·ω₁, so their Jacobian is E⁻¹·J_ω and γ = ë* − E⁻¹·(α₀ − Ė·ė₁).
    """

    name = "chassis"
    row_names = ("chassis_x", "chassis_y", "chassis_z", "chassis_phi", "chassis_theta",
                 "chassis_psi")

    def __init__(self, robot: RobotModel) -> None:
        del robot
        self._cache_key: tuple[int, int] | None = None
        self._cache = (np.zeros(3), np.eye(3))

    def _angles_and_inverse(self, k: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """Z-Y-X angles e₁ of the chassis and E(e₁)⁻¹, once per :meth:`Kinematics.update`."""
        key = (id(k), k.version)
        if self._cache_key != key:
            e1 = angles_from_matrix(k.R1, "zyx")
            self._cache = (e1, rate_matrix_inverse(e1, "zyx"))
            self._cache_key = key
        return self._cache

    def _angles(self, k: Kinematics) -> np.ndarray:
        return self._angles_and_inverse(k)[0]

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Position (m) and wrapped angle (rad) errors."""
        e1 = self._angles(k)
        return np.concatenate([k.p1 - s.position, wrap_to_pi(e1 - s.euler)])

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """|p₁| + |p*| (m) and π + |e*| (rad; the principal e₁ is at most π), per row: the chassis
        far from the origin, and the yaw target that grows by 2π per lap of a circle."""
        return np.concatenate([np.abs(k.p1) + np.abs(s.position), np.pi + np.abs(s.euler)])

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """[J_lin; E⁻¹·J_ω]."""
        Einv = self._angles_and_inverse(k)[1]
        return np.vstack([k.J1[:3], Einv @ k.J1[3:]])

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """−(ṗ*, ė*)."""
        return -np.concatenate([s.velocity, s.euler_rate])

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """(p̈* − p̈₀, ë* − E⁻¹(α₀ − Ė·ė₁))."""
        e1, Einv = self._angles_and_inverse(k)
        _, ang = angle_rates(e1, k.omega1, k.alpha1_0, "zyx", inverse=Einv)
        return np.concatenate([s.acceleration - k.p1dd0, s.euler_acceleration - ang])


class ConstraintSet:
    """Stacked constraint groups with named rows.

    Args:
        constraints: The groups, stacked in order.
    """

    def __init__(self, constraints: Sequence[Constraint]) -> None:
        self.constraints = tuple(constraints)
        self.row_names = tuple(n for c in self.constraints for n in c.row_names)
        self.groups = tuple((c.name, c.size) for c in self.constraints)

    @property
    def size(self) -> int:
        """Total number of rows."""
        return len(self.row_names)

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked Φ."""
        return np.concatenate([c.residual(k, s) for c in self.constraints])

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked Φ_q."""
        return np.vstack([c.jacobian(k, s) for c in self.constraints])

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked Φ_t."""
        return np.concatenate([c.phi_t(k, s) for c in self.constraints])

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked γ."""
        return np.concatenate([c.gamma(k, s) for c in self.constraints])

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked row scales (see :meth:`Constraint.scale`)."""
        return np.concatenate([c.scale(k, s) for c in self.constraints])


def standard_constraints(robot: RobotModel, terrain: Terrain) -> ConstraintSet:
    """The 14 rows of the flat-ground driving modes: contact, rolling, chassis, drivers."""
    return ConstraintSet([ContactConstraint(robot, terrain), RollingConstraint(robot),
                          ChassisConstraint(robot), DriverConstraint(robot)])
