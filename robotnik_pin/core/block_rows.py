"""The 14 standard rows on a plane, vectorised over a block of configurations.

The batched counterpart of ``constraints._StandardRows`` (contact on a plane, rolling, chassis,
driver; docs/kinematics.md): the same formulas, written once more with a leading axis k, for the
block methods of the Pinocchio formulation. Its inputs are the frames of
:class:`~robotnik_pin.core.kinematics.BlockKinematics` (frame 0 the chassis, 1–4 the wheels
6..9) and a :class:`~robotnik_pin.motion.modes.MotionGrid` of the block's samples; the
single-configuration classes stay the reference (tests/test_block_rows.py checks the two against
each other and against finite differences).

Row order: contact_10 … contact_13, rolling_7, rolling_9, chassis_x … chassis_psi, driver_6,
driver_8.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotnik_pin.core.constraints import ConstraintSet
from robotnik_pin.exceptions import InputError
from robotnik_pin.motion.modes import MotionGrid
from robotnik_pin.util.rotations import cross

__all__ = ["BlockGeometry", "StandardBlockRows"]

_TWO_PI = 2.0 * np.pi
#: The wheels 6 and 8 (the drivers) among the block's frames (chassis, wheels 6, 7, 8, 9).
_DRIVEN = (1, 3)


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles wrapped to (−π, π], as ``constraints._wrap`` on each entry."""
    return -np.mod(-x + np.pi, _TWO_PI) + np.pi


class BlockGeometry:
    """What every row reads of a block's frames, once per update (:meth:`StandardBlockRows.geometry`):
    the wheel axis a (k, 3), s = n·a, c = √(1 − s²), the chassis' Z-Y-X angles with their sines
    and cosines (φ, θ, ψ, cφ, sφ, cθ, sθ; (k,) each) and the Z-X-Y angles of wheels 6 and 8
    (θ, cφ, sφ, cψ, sψ; (k, 2) each)."""

    __slots__ = ("a", "c", "chassis", "s", "wheels")

    def __init__(self, a: np.ndarray, s: np.ndarray, c: np.ndarray,
                 chassis: tuple[np.ndarray, ...], wheels: tuple[np.ndarray, ...]) -> None:
        self.a, self.s, self.c, self.chassis, self.wheels = a, s, c, chassis, wheels


class StandardBlockRows:
    """Φ, row scales, Φ_q, Φ_t and γ of the standard set on a plane, for k configurations at once.

    The targets ``g`` are the block's grid rows (Φ and the scales read only its ``position``,
    ``euler`` and ``wheel_angles``).

    Args:
        constraints: The standard set (:func:`~robotnik_pin.core.constraints.standard_constraints`
            on a :class:`~robotnik_pin.terrain.planes.PlaneTerrain`), whose constants are read.

    Raises:
        InputError: ``constraints`` is not that set.
    """

    def __init__(self, constraints: ConstraintSet) -> None:
        fused = constraints._fused
        if fused is None:
            raise InputError("the block rows are those of the standard set on a plane",
                             name="constraints")
        self.row_names = constraints.row_names
        contact, rolling = fused.contact, fused.rolling
        self.n = contact._n.copy()
        self.abs_n = np.abs(self.n)
        self.d = float(contact._d)
        self.radius = float(contact.radius)
        self.qsel = rolling._qsel.copy()  # (2, nq)
        self.abs_qsel = np.abs(self.qsel)
        self.rolling_C = rolling.C.copy()  # (2, nv)

    # -- the shared per-configuration quantities ------------------------------------------------
    def _plane(self, H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, s, c): the wheel axis a (the chassis y axis, (k, 3)), s = n·a and c = √(1 − s²)."""
        a = H[:, 0, :3, 1]
        s = a @ self.n
        return a, s, np.sqrt(1.0 - s * s)

    @staticmethod
    def _chassis_angles(H: np.ndarray) -> tuple[np.ndarray, ...]:
        """Z-Y-X angles of the chassis and the sines and cosines (k,): φ, θ, ψ, cφ, sφ, cθ, sθ."""
        R = H[:, 0, :3, :3]
        ct, st = np.hypot(R[:, 2, 1], R[:, 2, 2]), -R[:, 2, 0]
        r = np.hypot(R[:, 0, 0], R[:, 1, 0])
        return (np.arctan2(R[:, 1, 0], R[:, 0, 0]), np.arctan2(st, ct),
                np.arctan2(R[:, 2, 1], R[:, 2, 2]), R[:, 0, 0] / r, R[:, 1, 0] / r, ct, st)

    @staticmethod
    def _wheel_angles(H: np.ndarray) -> tuple[np.ndarray, ...]:
        """Z-X-Y angles of wheels 6 and 8 ((k, 2) each): θ, cφ, sφ, cψ, sψ."""
        R = H[:, _DRIVEN, :3, :3]
        cp = np.hypot(R[..., 2, 0], R[..., 2, 2])
        r = np.hypot(R[..., 0, 1], R[..., 1, 1])
        return (np.arctan2(-R[..., 2, 0], R[..., 2, 2]), R[..., 1, 1] / r, -R[..., 0, 1] / r,
                cp, R[..., 2, 1])

    def geometry(self, H: np.ndarray) -> BlockGeometry:
        """The :class:`BlockGeometry` of the frames H (k, 5, 4, 4)."""
        a, s, c = self._plane(H)
        return BlockGeometry(a, s, c, self._chassis_angles(H), self._wheel_angles(H))

    # -- the rows -----------------------------------------------------------------------------
    def residual(self, H: np.ndarray, Q: np.ndarray, g: MotionGrid | Any,
                 geo: BlockGeometry | None = None) -> np.ndarray:
        """Φ (k, 14): the gaps (m), the rolling rows and the chassis' angle errors (rad), its
        position errors (m), the drivers' wrapped angle errors (rad)."""
        geo = self.geometry(H) if geo is None else geo
        k = H.shape[0]
        out = np.empty((k, 14))
        out[:, :4] = H[:, 1:, :3, 3] @ self.n - (self.d + self.radius * geo.c)[:, None]
        out[:, 4:6] = Q @ self.qsel.T
        phi, theta, psi = geo.chassis[:3]
        out[:, 6:9] = H[:, 0, :3, 3] - g.position
        out[:, 9] = _wrap(phi - g.euler[:, 0])
        out[:, 10] = _wrap(theta - g.euler[:, 1])
        out[:, 11] = _wrap(psi - g.euler[:, 2])
        out[:, 12:] = _wrap(geo.wheels[0] - g.wheel_angles)
        return out

    def scale(self, H: np.ndarray, Q: np.ndarray, g: MotionGrid | Any,
              geo: BlockGeometry | None = None) -> np.ndarray:
        """Row scales (k, 14): the magnitudes each row subtracts (``Constraint.calc_scale``)."""
        geo = self.geometry(H) if geo is None else geo
        k = H.shape[0]
        out = np.empty((k, 14))
        offset = np.abs(self.d + self.radius * geo.c)[:, None]
        out[:, :4] = np.abs(H[:, 1:, :3, 3]) @ self.abs_n + offset
        out[:, 4:6] = np.abs(Q) @ self.abs_qsel.T
        out[:, 6:9] = np.abs(H[:, 0, :3, 3]) + np.abs(g.position)
        out[:, 9:12] = np.pi + np.abs(g.euler)
        out[:, 12:] = np.pi + np.abs(g.wheel_angles)
        return out

    def jacobian(self, H: np.ndarray, J: np.ndarray,
                 geo: BlockGeometry | None = None) -> np.ndarray:
        """Φ_q (k, 14, nv)."""
        geo = self.geometry(H) if geo is None else geo
        k, nv = J.shape[0], J.shape[-1]
        out = np.empty((k, 14, nv))
        a, s, c = geo.a, geo.s, geo.c
        Jw1 = J[:, 0, 3:]  # the chassis' angular rows (k, 3, nv)
        axis_term = (self.radius * s / c)[:, None] * cross(a, self.n)  # a × g_a (k, 3)
        out[:, :4] = (np.einsum("i,kwin->kwn", self.n, J[:, 1:, :3])
                      + np.einsum("ki,kin->kn", axis_term, Jw1)[:, None])
        out[:, 4:6] = self.rolling_C
        out[:, 6:9] = J[:, 0, :3]
        _, _, _, cf, sf, ct, st = geo.chassis
        Einv = np.zeros((k, 3, 3))
        Einv[:, 0, 0], Einv[:, 0, 1], Einv[:, 0, 2] = cf * st / ct, sf * st / ct, 1.0
        Einv[:, 1, 0], Einv[:, 1, 1] = -sf, cf
        Einv[:, 2, 0], Einv[:, 2, 1] = cf / ct, sf / ct
        out[:, 9:12] = Einv @ Jw1
        _, wcf, wsf, wcp, _ = geo.wheels
        Jww = J[:, _DRIVEN, 3:]  # (k, 2, 3, nv)
        out[:, 12:] = (-wsf / wcp)[..., None] * Jww[:, :, 0] + (wcf / wcp)[..., None] * Jww[:, :, 1]
        return out

    @staticmethod
    def phi_t(g: MotionGrid) -> np.ndarray:
        """Φ_t (k, 14): −(ṗ*, ė*, θ̇*) on the chassis and driver rows, 0 elsewhere."""
        out = np.zeros((g.t.size, 14))
        out[:, 6:9] = -g.velocity
        out[:, 9:12] = -g.euler_rate
        out[:, 12:] = -g.wheel_rates
        return out

    def gamma(self, H: np.ndarray, V: np.ndarray, A0: np.ndarray, g: MotionGrid,
              geo: BlockGeometry | None = None) -> np.ndarray:
        """γ (k, 14) at (q, v): V (k, 5, 6) the frames' velocities J·v, A0 their drifts."""
        geo = self.geometry(H) if geo is None else geo
        k = H.shape[0]
        out = np.zeros((k, 14))
        n, radius = self.n, self.radius
        a, s, c = geo.a, geo.s, geo.c
        w1, x1 = V[:, 0, 3:], A0[:, 0, 3:]
        ad = cross(w1, a)  # ȧ = ω₁ × a
        add0 = cross(x1, a) + cross(w1, ad)  # ä₀ = α₀ × a + ω₁ × ȧ
        nad = ad @ n
        common = (radius * s / c) * (add0 @ n) + (radius / c ** 3) * nad * nad
        out[:, :4] = -common[:, None] - A0[:, 1:, :3] @ n
        # chassis: ë* − E⁻¹(α₀ − Ė·ė₁), p̈* − p̈₀
        _, _, _, cf, sf, ct, st = geo.chassis
        a00, a01, a20, a21 = cf * st / ct, sf * st / ct, cf / ct, sf / ct
        w0, w1_, w2 = w1[:, 0], w1[:, 1], w1[:, 2]
        f1 = a00 * w0 + a01 * w1_ + w2
        t1 = -sf * w0 + cf * w1_
        p1 = a20 * w0 + a21 * w1_
        y0 = x1[:, 0] - (-t1 * cf * f1 + p1 * (-sf * ct * f1 - cf * st * t1))
        y1 = x1[:, 1] - (-t1 * sf * f1 + p1 * (cf * ct * f1 - sf * st * t1))
        y2 = x1[:, 2] - (-p1 * ct * t1)
        out[:, 6:9] = g.acceleration - A0[:, 0, :3]
        out[:, 9] = g.euler_acceleration[:, 0] - (a00 * y0 + a01 * y1 + y2)
        out[:, 10] = g.euler_acceleration[:, 1] - (-sf * y0 + cf * y1)
        out[:, 11] = g.euler_acceleration[:, 2] - (a20 * y0 + a21 * y1)
        # drivers: θ̈* − [E⁻¹(α_w,0 − Ė·ė_w)]_θ (Z-X-Y)
        _, wcf, wsf, wcp, wsp = geo.wheels
        ww, xw = V[:, _DRIVEN, 3:], A0[:, _DRIVEN, 3:]
        u0, u1, u2 = ww[..., 0], ww[..., 1], ww[..., 2]
        g1 = (wsf * wsp / wcp) * u0 + (-wcf * wsp / wcp) * u1 + u2
        h1 = (-wsf / wcp) * u0 + (wcf / wcp) * u1
        e1 = wcf * u0 + wsf * u1
        r0 = h1 * (-wcf * wcp * g1 + wsf * wsp * e1) - e1 * wsf * g1
        r1 = h1 * (-wsf * wcp * g1 - wcf * wsp * e1) + e1 * wcf * g1
        out[:, 12:] = g.wheel_accelerations - ((-wsf / wcp) * (xw[..., 0] - r0)
                                               + (wcf / wcp) * (xw[..., 1] - r1))
        return out
