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

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import cast

import numpy as np

from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.motion.modes import MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import DiscContact, PlaneTerrain, Terrain
from robotnik_pin.util.rotations import cross

__all__ = [
    "ChassisConstraint",
    "Constraint",
    "ConstraintSet",
    "ContactConstraint",
    "DriverConstraint",
    "RollingConstraint",
    "standard_constraints",
]

_TWO_PI = 2.0 * math.pi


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

    # In-place forms, used by :class:`ConstraintSet` to write its preallocated buffers. The
    # defaults copy the array methods; the standard groups compute in place (and their array
    # methods are these on a fresh buffer), so a new group only needs the five methods above.

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write Φ into ``out`` (size,)."""
        out[:] = self.residual(k, s)

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write the row scales into ``out`` (size,)."""
        out[:] = self.scale(k, s)

    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write Φ_q into ``out`` (size, nv)."""
        out[:] = self.jacobian(k, s)

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write ∂Φ/∂t into ``out`` (size,)."""
        out[:] = self.phi_t(k, s)

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write γ into ``out`` (size,)."""
        out[:] = self.gamma(k, s)


class _InPlaceConstraint(Constraint):
    """A group computed in place: its array methods fill a fresh buffer with the calc_* form."""

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Φ(q, t), (size,)."""
        out = np.empty(self.size)
        self.calc_residual(k, s, out)
        return out

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Row scales (size,), see :meth:`Constraint.scale`."""
        out = np.empty(self.size)
        self.calc_scale(k, s, out)
        return out

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Φ_q (size, nv)."""
        out = np.empty((self.size, k.model.nv))
        self.calc_jacobian(k, s, out)
        return out

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """∂Φ/∂t (size,)."""
        out = np.empty(self.size)
        self.calc_phi_t(k, s, out)
        return out

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """γ (size,); needs :meth:`Kinematics.update_velocity`."""
        out = np.empty(self.size)
        self.calc_gamma(k, s, out)
        return out

    @abstractmethod
    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write Φ into ``out``."""

    @abstractmethod
    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write the row scales into ``out``."""

    @abstractmethod
    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write Φ_q into ``out``."""

    @abstractmethod
    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write ∂Φ/∂t into ``out``."""

    @abstractmethod
    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Write γ into ``out``."""


def _frame_coefficients(k: Kinematics, rows: int) -> np.ndarray:
    """Zero coefficients (rows, 6·F) on the stacked frame Jacobian ``k.J_flat`` of ``k``."""
    return np.zeros((rows, 6 * len(k.frames)))


def _wrap(x: float) -> float:
    """:func:`wrap_to_pi` of one Python float."""
    return -((-x + math.pi) % _TWO_PI - math.pi)


class ContactConstraint(_InPlaceConstraint):
    """Tyre–ground contact: Φ_i = gap(B_i, a) for the four wheels (rows 'contact_10'…'contact_13').

    Φ̇ = g_B·Ḃ + g_a·ȧ with ȧ = ω₁ × a, so the Jacobian row is g_Bᵀ·J_B + (a × g_a)ᵀ·J_ω.

    On a :class:`PlaneTerrain` (n·x = d) the four tyres share the axis a, so s = n·a,
    c = √(1 − s²), g_B = n, g_a = (R·s/c)·n and ∂²gap/∂a² = (R/c³)·n·nᵀ are one set of numbers
    (the formulas of :mod:`robotnik_pin.terrain.planes`), computed on Python floats once per
    configuration; any other terrain goes through :meth:`Terrain.disc_contact`.
    """

    name = "contact"

    def __init__(self, robot: RobotModel, terrain: Terrain) -> None:
        self.terrain = terrain
        self.radius = robot.wheel_radius
        self.row_names = tuple(f"contact_{c.corner.contact}" for c in robot.corners)
        self._labels = tuple(f"wheel {c.corner.wheel}" for c in robot.corners)
        self._start: np.ndarray | None = None
        self._cache_key: tuple[int, int] | None = None
        self._cache: DiscContact | None = None
        self._plane = isinstance(terrain, PlaneTerrain)
        if self._plane:
            plane = cast(PlaneTerrain, terrain)
            self._n = plane.n.copy()
            self._abs_n = np.abs(self._n)
            self._nf = tuple(self._n.tolist())
            self._d = float(plane.d)
        self._plane_key: tuple[int, int] | None = None
        self._sc = (0.0, 1.0)
        self._coef: np.ndarray | None = None

    def _geometry(self, k: Kinematics) -> DiscContact:
        key = (id(k), k.version)
        if self._cache_key != key:
            self._cache = geo = self.terrain.disc_contact(
                k.B, np.broadcast_to(k.axis, k.B.shape), self.radius, labels=self._labels,
                start=self._start)
            self._start = geo.angles  # a warm start for the next configuration (curved ground)
            self._cache_key = key
        return cast(DiscContact, self._cache)

    def _plane_sc(self, k: Kinematics) -> tuple[float, float]:
        """(s, c) = (n·a, √(1 − s²)) on the plane, once per :meth:`Kinematics.update`."""
        key = (id(k), k.version)
        if self._plane_key != key:
            n0, n1, n2 = self._nf
            a0, a1, a2 = k.axis.tolist()
            sa = a0 * n0 + a1 * n1 + a2 * n2
            self._sc = (sa, math.sqrt(1.0 - sa * sa))
            self._plane_key = key
        return self._sc

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Signed gaps of the four tyres (m)."""
        if self._plane:
            np.subtract(k.B @ self._n, self._plane_gap_offset(k), out=out)
        else:
            out[:] = self._geometry(k).gap

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """|B|·|n| + |n·B − gap| (m): the terms of n·B and the offset it is compared with.

        On a plane n·x = d that is Σ|B_j n_j| + |d + R·c|: on flat ground about the tyre radius,
        on a slope it grows with the distance travelled.
        """
        if self._plane:
            c = self._plane_sc(k)[1]
            np.add(np.abs(k.B) @ self._abs_n, abs(self._d + self.radius * c), out=out)
            return
        g = self._geometry(k)
        nb = np.einsum("ki,ki->k", k.B, g.normal)
        out[:] = np.einsum("ki,ki->k", np.abs(k.B), np.abs(g.normal)) + np.abs(nb - g.gap)

    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Rows g_Bᵀ·J_B + (a × g_a)ᵀ·J_ω."""
        Jw = k.J1[3:]
        if not self._plane:
            g = self._geometry(k)
            out[:] = (np.einsum("ki,kij->kj", g.g_B, k.JB)
                      + cross(k.axis[None, :], g.g_a) @ Jw)
            return
        # One product with the stacked frame Jacobian: row i = n on wheel i's linear rows, and
        # a × g_a = (R·s/c)·(a × n) on the chassis' angular rows.
        C = self._coefficients(k)
        C[:, 3:6] = self._plane_axis_term(k)
        np.dot(C, k.J_flat, out=out)

    def _plane_axis_term(self, k: Kinematics) -> tuple[float, float, float]:
        """a × g_a = (R·s/c)·(a × n) on the plane: the rows' coefficients on J_ω of the chassis."""
        sa, c = self._plane_sc(k)
        f = self.radius * sa / c
        n0, n1, n2 = self._nf
        a0, a1, a2 = k.axis.tolist()
        return (f * (a1 * n2 - a2 * n1), f * (a2 * n0 - a0 * n2), f * (a0 * n1 - a1 * n0))

    def _plane_gap_offset(self, k: Kinematics) -> float:
        """d + R·c on the plane: gap_i = n·B_i − (d + R·c)."""
        return self._d + self.radius * self._plane_sc(k)[1]

    def _plane_gamma_common(self, k: Kinematics) -> float:
        """g_a·ä₀ + (R/c³)·(n·ȧ)² on the plane, the same for the four tyres: γ_i = −(n·B̈₀_i + it)."""
        sa, c = self._plane_sc(k)
        n0, n1, n2 = self._nf
        d0, d1, d2 = k.axis_rate_floats
        e0, e1, e2 = k.axis_drift_floats
        nad = n0 * d0 + n1 * d1 + n2 * d2  # n·ȧ
        return ((self.radius * sa / c) * (n0 * e0 + n1 * e1 + n2 * e2)
                + (self.radius / c**3) * nad * nad)

    def _coefficients(self, k: Kinematics) -> np.ndarray:
        """The (4, 6·F) coefficients of the plane rows on ``k.J_flat`` (n constant, once per F)."""
        if self._coef is None or self._coef.shape[1] != 6 * len(k.frames):
            C = _frame_coefficients(k, 4)
            for i, row in enumerate(range(k.wheel_rows.start, k.wheel_rows.stop)):
                C[i, 6 * row:6 * row + 3] = self._n
            self._coef = C
        return self._coef

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero: the terrain does not move."""
        out[:] = 0.0

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """−(g_B·B̈₀ + g_a·ä₀ + quadratic velocity terms)."""
        if not self._plane:
            g = self._geometry(k)
            ad = np.broadcast_to(k.axis_rate, k.B.shape)
            add0 = k.axis_drift_acceleration
            out[:] = -(np.einsum("ki,ki->k", g.g_B, k.Bdd0) + g.g_a @ add0
                       + g.second_order(k.Bd, ad))
            return
        np.subtract(-self._plane_gamma_common(k), k.Bdd0 @ self._n, out=out)


def _spin_selector(robot: RobotModel, wheel: int) -> np.ndarray:
    """Row vector selecting q_rocker + q_wheel (rotation of the wheel relative to the chassis)."""
    row = np.zeros(robot.nv)
    c = robot.corner(wheel)
    row[c.rocker_v] = 1.0
    row[c.wheel_v] = 1.0
    return row


class _LinearConstraint(_InPlaceConstraint):
    """Rows Φ = C·(q_joints) + f(t) with a constant selector C on joint coordinates."""

    def __init__(self, robot: RobotModel, rows: np.ndarray, row_names: Sequence[str]) -> None:
        self.C = rows
        self.row_names = tuple(row_names)
        # Joint coordinates of q sit at idx_q = idx_v + 1 (after the 7-entry free-flyer).
        self._qsel = np.zeros((rows.shape[0], robot.nq))
        self._qsel[:, 7:] = rows[:, 6:]
        self._abs_qsel = np.abs(self._qsel)

    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """The constant selector."""
        out[:] = self.C

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """|C|·|q_joints| (rad): the joint angles the row adds up, e.g. the wheel spins."""
        np.matmul(self._abs_qsel, np.abs(k.q), out=out)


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
        # (q index of +1, +1, −1, −1) per row: rocker and wheel of the front, then of the rear wheel
        self._terms = [(*np.nonzero(r > 0)[0].tolist(), *np.nonzero(r < 0)[0].tolist())
                       for r in self._qsel]

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """ρ7 − ρ6, ρ9 − ρ8 (rad)."""
        np.matmul(self._qsel, k.q, out=out)

    def _residual_values(self, q: list[float]) -> list[float]:
        """The rows from q as Python floats (the ±1 entries of the selector)."""
        return [(q[a] + q[b]) - (q[c] + q[d]) for a, b, c, d in self._terms]

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero."""
        out[:] = 0.0

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Zero (linear rows)."""
        out[:] = 0.0


class DriverConstraint(_InPlaceConstraint):
    """The two DOF: the rear wheels' spin angles θ6(t), θ8(t) (rows 'driver_6', 'driver_8').

    θ_w is the wheel's θ in R_w = RotZ(φ)·RotX(ψ)·RotY(θ) (the table's angles of points 6, 8): the
    paper's DOF variables. With e_w = (φ, θ, ψ) of the wheel, ė_w = E(e_w)⁻¹·ω_w, so the Jacobian row
    is the θ row of E⁻¹·J_ω,w and γ = θ̈_w(t) − [E⁻¹(α_w,0 − Ė·ė_w)]_θ. Computed on Python floats
    (the closed forms of :mod:`robotnik_pin.util.rotations`), once per configuration.
    """

    name = "driver"
    row_names = ("driver_6", "driver_8")
    _WHEELS = (0, 2)  # positions of wheels 6 and 8 in the corner order 6, 7, 8, 9

    def __init__(self, robot: RobotModel) -> None:
        del robot
        self._cache_key: tuple[int, int] | None = None
        self._cache: list[tuple[float, ...]] = []
        self._coef: np.ndarray | None = None

    def _angles_and_inverse(self, k: Kinematics) -> list[tuple[float, ...]]:
        """Per wheel 6, 8: (φ, θ, ψ, cos φ, sin φ, cos ψ, sin ψ) of its Z-X-Y angles, once per
        :meth:`Kinematics.update`."""
        key = (id(k), k.version)
        if self._cache_key != key:
            out: list[tuple[float, ...]] = []
            for R in k.Rw[::2].tolist():  # wheels 6 and 8
                # Z-X-Y: R[0][1] = −sφ·cψ, R[1][1] = cφ·cψ, R[2][1] = sψ, hypot(R20, R22) = cψ
                # (≥ 0), so the sines and cosines come from the matrix, without trigonometry.
                cp = math.hypot(R[2][0], R[2][2])
                r = math.hypot(R[0][1], R[1][1])
                out.append((math.atan2(-R[0][1], R[1][1]), math.atan2(-R[2][0], R[2][2]),
                            math.atan2(R[2][1], cp), R[1][1] / r, -R[0][1] / r, cp, R[2][1]))
            self._cache = out
            self._cache_key = key
        return self._cache

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """θ_w(q) − θ_w(t), wrapped to (−π, π] (rad)."""
        out[:] = self._residual_values(k, s)

    def _residual_values(self, k: Kinematics, s: MotionSample) -> list[float]:
        e6, e8 = self._angles_and_inverse(k)
        t6, t8 = s.wheel_angles.tolist()
        return [_wrap(e6[1] - t6), _wrap(e8[1] - t8)]

    def _jacobian_coefficients(self, k: Kinematics, C: np.ndarray) -> None:
        """Write (−sφ/cψ, cφ/cψ) of wheels 6, 8 into their angular columns of C (2, 6·F)."""
        for i, e in enumerate(self._angles_and_inverse(k)):
            col = 6 * (k.wheel_rows.start + self._WHEELS[i]) + 3  # the wheel's angular rows
            C[i, col] = -e[4] / e[5]
            C[i, col + 1] = e[3] / e[5]

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """π + |θ_w(t)| (rad): the principal angle θ_w(q) (at most π) and the unbounded target it
        is wrapped against (one ulp of θ = 1065 rad is 2.3e-13 rad)."""
        np.add(np.pi, np.abs(s.wheel_angles), out=out)

    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """θ rows of E⁻¹·J_ω for wheels 6 and 8: (−sφ/cψ, cφ/cψ, 0)·J_ω."""
        C = self._coef
        if C is None or C.shape[1] != 6 * len(k.frames):
            C = self._coef = _frame_coefficients(k, 2)
        self._jacobian_coefficients(k, C)
        np.dot(C, k.J_flat, out=out)

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """−θ̇_w(t)."""
        np.negative(s.wheel_rates, out=out)

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """θ̈_w(t) − [E⁻¹(α_w,0 − Ė·ė_w)]_θ."""
        out[:] = self._gamma_values(k, s)

    def _gamma_values(self, k: Kinematics, s: MotionSample) -> list[float]:
        omegas = k.omega_w[::2].tolist()
        alphas = k.alpha_w0[::2].tolist()
        acc = s.wheel_accelerations.tolist()
        out = [0.0, 0.0]
        for i, e in enumerate(self._angles_and_inverse(k)):
            _, _, _, cf, sf, cp, sp = e
            w0, w1, w2 = omegas[i]
            x0, x1, _ = alphas[i]
            # ė = E⁻¹ω (Z-X-Y), then the first two entries of Ė·ė
            f1 = (sf * sp / cp) * w0 + (-cf * sp / cp) * w1 + w2
            t1 = (-sf / cp) * w0 + (cf / cp) * w1
            p1 = cf * w0 + sf * w1
            r0 = t1 * (-cf * cp * f1 + sf * sp * p1) - p1 * sf * f1
            r1 = t1 * (-sf * cp * f1 - cf * sp * p1) + p1 * cf * f1
            out[i] = acc[i] - ((-sf / cp) * (x0 - r0) + (cf / cp) * (x1 - r1))
        return out


class ChassisConstraint(_InPlaceConstraint):
    """The driving mode's chassis equations: p₁ − p*(t) and (φ₁, θ₁, ψ₁) − e*(t) (Z-Y-X).

    Rows 'chassis_x', 'chassis_y', 'chassis_z', 'chassis_phi', 'chassis_theta', 'chassis_psi'.
    Angle rows: ė₁ = E(e₁)⁻¹·ω₁, so their Jacobian is E⁻¹·J_ω and γ = ë* − E⁻¹·(α₀ − Ė·ė₁).
    Computed on Python floats (the closed forms of :mod:`robotnik_pin.util.rotations`), once per
    configuration.
    """

    name = "chassis"
    row_names = ("chassis_x", "chassis_y", "chassis_z", "chassis_phi", "chassis_theta",
                 "chassis_psi")

    def __init__(self, robot: RobotModel) -> None:
        del robot
        self._cache_key: tuple[int, int] | None = None
        self._cache: tuple[tuple[float, float, float], np.ndarray] = ((0.0, 0.0, 0.0), np.eye(3))
        self._trig = (1.0, 0.0, 1.0, 0.0)  # cos φ₁, sin φ₁, cos θ₁, sin θ₁ of the cached angles
        self._einv = (0.0, 0.0, 0.0, 1.0, 1.0, 0.0)
        self._coef: np.ndarray | None = None

    def _angles_and_inverse(self, k: Kinematics) -> tuple[tuple[float, float, float], np.ndarray]:
        """Z-Y-X angles e₁ of the chassis and E(e₁)⁻¹, once per :meth:`Kinematics.update`."""
        key = (id(k), k.version)
        if self._cache_key != key:
            R = k.R1.tolist()
            # Z-Y-X: R[0][0] = cφ·cθ, R[1][0] = sφ·cθ, R[2][0] = −sθ, hypot(R21, R22) = cθ (> 0):
            # the sines and cosines come from the matrix, without trigonometry.
            ct, st = math.hypot(R[2][1], R[2][2]), -R[2][0]
            r = math.hypot(R[0][0], R[1][0])
            cf, sf = R[0][0] / r, R[1][0] / r
            phi = math.atan2(R[1][0], R[0][0])
            theta = math.atan2(st, ct)
            psi = math.atan2(R[2][1], R[2][2])
            a00, a01, a20, a21 = cf * st / ct, sf * st / ct, cf / ct, sf / ct
            Einv = np.array([[a00, a01, 1.0], [-sf, cf, 0.0], [a20, a21, 0.0]])
            self._einv = (a00, a01, -sf, cf, a20, a21)  # E⁻¹'s entries that are not 0 or 1
            self._cache = ((phi, theta, psi), Einv)
            self._trig = (cf, sf, ct, st)
            self._cache_key = key
        return self._cache

    def calc_residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Position (m) and wrapped angle (rad) errors."""
        out[:] = self._residual_values(k, s)

    def _residual_values(self, k: Kinematics, s: MotionSample) -> list[float]:
        e1 = self._angles_and_inverse(k)[0]
        x, y, z = k.p1.tolist()
        px, py, pz = s.position.tolist()
        f, t, p = s.euler.tolist()
        return [x - px, y - py, z - pz, _wrap(e1[0] - f), _wrap(e1[1] - t), _wrap(e1[2] - p)]

    def calc_scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """|p₁| + |p*| (m) and π + |e*| (rad; the principal e₁ is at most π), per row: the chassis
        far from the origin, and the yaw target that grows by 2π per lap of a circle."""
        np.add(np.abs(k.p1), np.abs(s.position), out=out[:3])
        np.add(np.pi, np.abs(s.euler), out=out[3:])

    def calc_jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """[J_lin; E⁻¹·J_ω]."""
        C = self._coef
        if C is None or C.shape[1] != 6 * len(k.frames):
            C = self._coef = _frame_coefficients(k, 6)
            C[:3, :3] = np.eye(3)  # the chassis' linear rows
        C[3:, 3:6] = self._angles_and_inverse(k)[1]
        np.dot(C, k.J_flat, out=out)

    def calc_phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """−(ṗ*, ė*)."""
        np.negative(s.velocity, out=out[:3])
        np.negative(s.euler_rate, out=out[3:])

    def calc_gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """(p̈* − p̈₀, ë* − E⁻¹(α₀ − Ė·ė₁))."""
        out[:] = self._gamma_values(k, s)

    def _gamma_values(self, k: Kinematics, s: MotionSample) -> list[float]:
        self._angles_and_inverse(k)
        a00, a01, a10, a11, a20, a21 = self._einv
        w0, w1, w2 = k.omega1.tolist()
        x0, x1, x2 = k.alpha1_0.tolist()
        f1 = a00 * w0 + a01 * w1 + w2  # ė₁ = E⁻¹ω₁ (Z-Y-X)
        t1 = a10 * w0 + a11 * w1
        p1 = a20 * w0 + a21 * w1
        cf, sf, ct, st = self._trig
        y0 = x0 - (-t1 * cf * f1 + p1 * (-sf * ct * f1 - cf * st * t1))  # α₀ − Ė·ė₁
        y1 = x1 - (-t1 * sf * f1 + p1 * (cf * ct * f1 - sf * st * t1))
        y2 = x2 - (-p1 * ct * t1)
        ax, ay, az = s.acceleration.tolist()
        bx, by, bz = k.p1dd0.tolist()
        f, t, p = s.euler_acceleration.tolist()
        return [ax - bx, ay - by, az - bz, f - (a00 * y0 + a01 * y1 + y2),
                t - (a10 * y0 + a11 * y1), p - (a20 * y0 + a21 * y1)]


class _StandardRows:
    """The 14 rows of :func:`standard_constraints` on a plane, each quantity in one pass.

    The same formulas as the groups (their per-configuration caches and helpers), assembled without
    the per-group calls: Φ, Φ_t and γ as one list of Python floats (plus one product for the four
    gaps), Φ_q as one product of a (14, 6·F) coefficient matrix with the stacked frame Jacobian
    :attr:`Kinematics.J_flat` (the rolling rows, constant, copied in).
    """

    def __init__(self, contact: ContactConstraint, rolling: RollingConstraint,
                 chassis: ChassisConstraint, driver: DriverConstraint) -> None:
        self.contact, self.rolling, self.chassis, self.driver = contact, rolling, chassis, driver
        self._coef: np.ndarray | None = None

    @staticmethod
    def matches(constraints: Sequence[Constraint]) -> bool:
        """The groups are exactly contact (on a plane), rolling, chassis, driver, in this order."""
        kinds = (ContactConstraint, RollingConstraint, ChassisConstraint, DriverConstraint)
        return (len(constraints) == 4
                and all(type(c) is t for c, t in zip(constraints, kinds, strict=True))
                and cast(ContactConstraint, constraints[0])._plane)

    def residual(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Φ (14,)."""
        contact = self.contact
        np.subtract(k.B @ contact._n, contact._plane_gap_offset(k), out=out[:4])
        out[4:] = (self.rolling._residual_values(k.q.tolist())
                   + self.chassis._residual_values(k, s) + self.driver._residual_values(k, s))

    def scale(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Row scales (14,): the groups' :meth:`Constraint.scale` formulas on Python floats."""
        contact = self.contact
        np.add(np.abs(k.B) @ contact._abs_n, abs(contact._plane_gap_offset(k)), out=out[:4])
        q = k.q.tolist()
        p = k.p1.tolist()
        pt = s.position.tolist()
        e = s.euler.tolist()
        w6, w8 = s.wheel_angles.tolist()
        pi = math.pi
        out[4:] = [*(abs(q[a]) + abs(q[b]) + abs(q[c]) + abs(q[d])
                     for a, b, c, d in self.rolling._terms),
                   abs(p[0]) + abs(pt[0]), abs(p[1]) + abs(pt[1]), abs(p[2]) + abs(pt[2]),
                   pi + abs(e[0]), pi + abs(e[1]), pi + abs(e[2]), pi + abs(w6), pi + abs(w8)]

    def jacobian(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Φ_q (14, nv)."""
        C = self._coef
        if C is None or C.shape[1] != 6 * len(k.frames):
            C = _frame_coefficients(k, 14)
            C[0:4] = self.contact._coefficients(k)
            C[6:9, :3] = np.eye(3)  # the chassis' linear rows
            self._coef = C
        C[0:4, 3:6] = self.contact._plane_axis_term(k)
        C[9:12, 3:6] = self.chassis._angles_and_inverse(k)[1]
        self.driver._jacobian_coefficients(k, C[12:14])
        np.dot(C, k.J_flat, out=out)
        out[4:6] = self.rolling.C

    def phi_t(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """Φ_t (14,)."""
        vx, vy, vz = s.velocity.tolist()
        f, t, p = s.euler_rate.tolist()
        w6, w8 = s.wheel_rates.tolist()
        out[:] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -vx, -vy, -vz, -f, -t, -p, -w6, -w8)

    def gamma(self, k: Kinematics, s: MotionSample, out: np.ndarray) -> None:
        """γ (14,)."""
        contact = self.contact
        np.subtract(-contact._plane_gamma_common(k), k.Bdd0 @ contact._n, out=out[:4])
        out[4:] = [0.0, 0.0, *self.chassis._gamma_values(k, s), *self.driver._gamma_values(k, s)]


class ConstraintSet:
    """Stacked constraint groups with named rows, written into preallocated buffers.

    The ``calc_*`` methods write Φ, row scales, Φ_q, Φ_t and γ into the set's own buffers, group by
    group (each group's in-place ``calc_*``), and return the buffer: it is overwritten by the next
    call of the same method (copy what you keep). :meth:`residual`, :meth:`jacobian`,
    :meth:`phi_t`, :meth:`gamma` and :meth:`scale` return fresh arrays. The standard set on a plane
    (:func:`standard_constraints`) is assembled in one pass instead (the same formulas, fewer
    calls); any other set, e.g. with new constraint classes, goes group by group.

    Args:
        constraints: The groups, stacked in order.
    """

    def __init__(self, constraints: Sequence[Constraint]) -> None:
        self.constraints = tuple(constraints)
        self.row_names = tuple(n for c in self.constraints for n in c.row_names)
        self.groups = tuple((c.name, c.size) for c in self.constraints)
        n = self.size
        self._phi, self._scale = np.zeros(n), np.zeros(n)
        self._phi_t, self._gamma = np.zeros(n), np.zeros(n)
        self._jac = np.zeros((n, 0))
        offsets = np.cumsum([0, *(c.size for c in self.constraints)]).tolist()
        self._slices = [slice(lo, hi) for lo, hi in itertools.pairwise(offsets)]
        self._views = {key: [(c, buf[sl]) for c, sl in zip(self.constraints, self._slices,
                                                            strict=True)]
                       for key, buf in (("phi", self._phi), ("scale", self._scale),
                                        ("phi_t", self._phi_t), ("gamma", self._gamma))}
        self._jac_views: list[tuple[Constraint, np.ndarray]] = []
        self._fused = (_StandardRows(*cast(tuple[ContactConstraint, RollingConstraint,
                                                 ChassisConstraint, DriverConstraint],
                                           self.constraints))
                       if _StandardRows.matches(self.constraints) else None)

    @property
    def size(self) -> int:
        """Total number of rows."""
        return len(self.row_names)

    def calc_residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Φ into the set's buffer (returned; overwritten by the next call)."""
        if self._fused is not None:
            self._fused.residual(k, s, self._phi)
            return self._phi
        for c, out in self._views["phi"]:
            c.calc_residual(k, s, out)
        return self._phi

    def calc_scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Row scales into the set's buffer (returned; overwritten by the next call)."""
        if self._fused is not None:
            self._fused.scale(k, s, self._scale)
            return self._scale
        for c, out in self._views["scale"]:
            c.calc_scale(k, s, out)
        return self._scale

    def calc_jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Φ_q into the set's (rows × nv) buffer (returned; overwritten by the next call)."""
        nv = k.model.nv
        if self._jac.shape[1] != nv:
            self._jac = np.zeros((self.size, nv))
            self._jac_views = [(c, self._jac[sl]) for c, sl in zip(self.constraints,
                                                                   self._slices, strict=True)]
        if self._fused is not None:
            self._fused.jacobian(k, s, self._jac)
            return self._jac
        for c, out in self._jac_views:
            c.calc_jacobian(k, s, out)
        return self._jac

    def calc_phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Φ_t into the set's buffer (returned; overwritten by the next call)."""
        if self._fused is not None:
            self._fused.phi_t(k, s, self._phi_t)
            return self._phi_t
        for c, out in self._views["phi_t"]:
            c.calc_phi_t(k, s, out)
        return self._phi_t

    def calc_gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """γ into the set's buffer (returned; overwritten by the next call)."""
        if self._fused is not None:
            self._fused.gamma(k, s, self._gamma)
            return self._gamma
        for c, out in self._views["gamma"]:
            c.calc_gamma(k, s, out)
        return self._gamma

    def residual(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked Φ (a new array)."""
        return self.calc_residual(k, s).copy()

    def jacobian(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked Φ_q (a new array)."""
        return self.calc_jacobian(k, s).copy()

    def phi_t(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked Φ_t (a new array)."""
        return self.calc_phi_t(k, s).copy()

    def gamma(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked γ (a new array)."""
        return self.calc_gamma(k, s).copy()

    def scale(self, k: Kinematics, s: MotionSample) -> np.ndarray:
        """Stacked row scales (see :meth:`Constraint.scale`; a new array)."""
        return self.calc_scale(k, s).copy()


def standard_constraints(robot: RobotModel, terrain: Terrain) -> ConstraintSet:
    """The 14 rows of the flat-ground driving modes: contact, rolling, chassis, drivers."""
    return ConstraintSet([ContactConstraint(robot, terrain), RollingConstraint(robot),
                          ChassisConstraint(robot), DriverConstraint(robot)])
