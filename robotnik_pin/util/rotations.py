"""Euler angles of the paper's table, their rates, and continuity along a trajectory.

Two sequences, both giving the triple ``(φ, θ, ψ)`` = (yaw, pitch/spin, roll/camber):

- ``"zyx"``: R = RotZ(φ)·RotY(θ)·RotX(ψ), the paper's convention, used for the chassis, the rockers and
  the ground points. Singular at θ = ±π/2, which these bodies never reach.
- ``"zxy"``: R = RotZ(φ)·RotX(ψ)·RotY(θ), used for the wheels and the tyre contact points. A wheel spins
  about its own y axis, so its ZYX pitch passes ±π/2 twice per turn: whenever the wheel cambers
  (ψ ≠ 0, e.g. the chassis rolls in a curve) the ZYX angles swing by π there, with unbounded rates.
  In ZXY the spin is θ, regular for every spin angle; it equals the ZYX triple exactly when ψ = 0
  (all straight-line modes). See docs/paper-notes.md.

World angular velocity ω = E(e)·ė, so ė = E⁻¹ω and ë = E⁻¹(α − Ė·ė).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "AngleUnwrapper",
    "angle_rates",
    "angles_from_matrix",
    "cross",
    "matrix_from_angles",
    "omega_from_rates",
    "rate_matrix",
    "rate_matrix_dot_rates",
    "rate_matrix_inverse",
    "unwrap_angles",
    "wrap_to_pi",
]

_TWO_PI = 2.0 * np.pi
#: 2π − float(2π) (2.449e-16): with it, n·2π is exact to about one ulp for any number of turns n.
_TWO_PI_LOW = 2.4492935982947064e-16


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of 3-vectors along the last axis, broadcast; ~10× faster than ``np.cross``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:  # Python floats: the same IEEE products, without numpy scalars
        a0, a1, a2 = a.tolist()
        b0, b1, b2 = b.tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def wrap_to_pi(x: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (-π, π]."""
    return -(np.mod(-np.asarray(x) + np.pi, _TWO_PI) - np.pi)


def angles_from_matrix(R: np.ndarray, seq: str = "zyx") -> np.ndarray:
    """Principal (φ, θ, ψ) of rotation matrices ``R`` (..., 3, 3)."""
    R = np.asarray(R)
    if R.ndim == 2:
        if seq == "zyx":
            return np.array([math.atan2(R[1, 0], R[0, 0]),
                             math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
                             math.atan2(R[2, 1], R[2, 2])])
        if seq == "zxy":
            return np.array([math.atan2(-R[0, 1], R[1, 1]), math.atan2(-R[2, 0], R[2, 2]),
                             math.atan2(R[2, 1], math.hypot(R[2, 0], R[2, 2]))])
    if seq == "zyx":
        phi = np.arctan2(R[..., 1, 0], R[..., 0, 0])
        theta = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 2, 1], R[..., 2, 2]))
        psi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    elif seq == "zxy":
        phi = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
        theta = np.arctan2(-R[..., 2, 0], R[..., 2, 2])
        psi = np.arctan2(R[..., 2, 1], np.hypot(R[..., 2, 0], R[..., 2, 2]))
    else:
        raise ValueError(f"unknown sequence {seq!r}")
    return np.stack([phi, theta, psi], axis=-1)


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def matrix_from_angles(e: np.ndarray, seq: str = "zyx") -> np.ndarray:
    """Rotation matrices (..., 3, 3) from angles (..., 3) = (φ, θ, ψ)."""
    e = np.asarray(e, dtype=float)
    if e.ndim == 1 and seq in ("zyx", "zxy"):
        cf, sf = math.cos(e[0]), math.sin(e[0])
        ct, st = math.cos(e[1]), math.sin(e[1])
        cp, sp = math.cos(e[2]), math.sin(e[2])
        if seq == "zyx":
            return np.array([
                [cf * ct, cf * st * sp - sf * cp, cf * st * cp + sf * sp],
                [sf * ct, sf * st * sp + cf * cp, sf * st * cp - cf * sp],
                [-st, ct * sp, ct * cp]])
        return np.array([
            [cf * ct - sf * sp * st, -sf * cp, cf * st + sf * sp * ct],
            [sf * ct + cf * sp * st, cf * cp, sf * st - cf * sp * ct],
            [-cp * st, sp, cp * ct]])
    phi, theta, psi = e[..., 0], e[..., 1], e[..., 2]
    if seq == "zyx":
        return _rz(phi) @ _ry(theta) @ _rx(psi)
    if seq == "zxy":
        return _rz(phi) @ _rx(psi) @ _ry(theta)
    raise ValueError(f"unknown sequence {seq!r}")


def rate_matrix(e: np.ndarray, seq: str) -> np.ndarray:
    """E(e) with ω = E·ė, shape (..., 3, 3); columns multiply (φ̇, θ̇, ψ̇)."""
    if e.ndim == 1:
        cf, sf = math.cos(e[0]), math.sin(e[0])
        if seq == "zyx":
            ct, st = math.cos(e[1]), math.sin(e[1])
            return np.array([[0.0, -sf, cf * ct], [0.0, cf, sf * ct], [1.0, 0.0, -st]])
        cp, sp = math.cos(e[2]), math.sin(e[2])
        return np.array([[0.0, -sf * cp, cf], [0.0, cf * cp, sf], [1.0, sp, 0.0]])
    phi, theta, psi = e[..., 0], e[..., 1], e[..., 2]
    cf, sf = np.cos(phi), np.sin(phi)
    z, o = np.zeros_like(phi), np.ones_like(phi)
    if seq == "zyx":
        ct, st = np.cos(theta), np.sin(theta)
        cols = (np.stack([z, z, o], -1), np.stack([-sf, cf, z], -1),
                np.stack([cf * ct, sf * ct, -st], -1))
    else:
        cp, sp = np.cos(psi), np.sin(psi)
        cols = (np.stack([z, z, o], -1), np.stack([-sf * cp, cf * cp, sp], -1),
                np.stack([cf, sf, z], -1))
    return np.stack(cols, -1)


def rate_matrix_inverse(e: np.ndarray, seq: str) -> np.ndarray:
    """E(e)⁻¹ in closed form, shape (..., 3, 3): ė = E⁻¹·ω.

    Z-Y-X: rows (φ̇, θ̇, ψ̇) = [[cφ tθ, sφ tθ, 1], [−sφ, cφ, 0], [cφ/cθ, sφ/cθ, 0]];
    Z-X-Y: [[sφ tψ, −cφ tψ, 1], [−sφ/cψ, cφ/cψ, 0], [cφ, sφ, 0]].
    """
    e = np.asarray(e, float)
    if e.ndim == 1:
        cf, sf = math.cos(e[0]), math.sin(e[0])
        if seq == "zyx":
            ct, st = math.cos(e[1]), math.sin(e[1])
            return np.array([[cf * st / ct, sf * st / ct, 1.0], [-sf, cf, 0.0],
                             [cf / ct, sf / ct, 0.0]])
        cp, sp = math.cos(e[2]), math.sin(e[2])
        return np.array([[sf * sp / cp, -cf * sp / cp, 1.0], [-sf / cp, cf / cp, 0.0],
                         [cf, sf, 0.0]])
    cf, sf = np.cos(e[..., 0]), np.sin(e[..., 0])
    out = np.zeros((*e.shape[:-1], 3, 3))
    if seq == "zyx":
        ct, st = np.cos(e[..., 1]), np.sin(e[..., 1])
        out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = cf * st / ct, sf * st / ct, 1.0
        out[..., 1, 0], out[..., 1, 1] = -sf, cf
        out[..., 2, 0], out[..., 2, 1] = cf / ct, sf / ct
    else:
        cp, sp = np.cos(e[..., 2]), np.sin(e[..., 2])
        out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = sf * sp / cp, -cf * sp / cp, 1.0
        out[..., 1, 0], out[..., 1, 1] = -sf / cp, cf / cp
        out[..., 2, 0], out[..., 2, 1] = cf, sf
    return out


def rate_matrix_dot_rates(e: np.ndarray, ed: np.ndarray, seq: str) -> np.ndarray:
    """Ė(e, ė)·ė, shape (..., 3)."""
    if e.ndim == 1:
        cf, sf = math.cos(e[0]), math.sin(e[0])
        f1, t1, p1 = float(ed[0]), float(ed[1]), float(ed[2])
        if seq == "zyx":
            ct, st = math.cos(e[1]), math.sin(e[1])
            return np.array([
                -t1 * cf * f1 + p1 * (-sf * ct * f1 - cf * st * t1),
                -t1 * sf * f1 + p1 * (cf * ct * f1 - sf * st * t1),
                -p1 * ct * t1])
        cp, sp = math.cos(e[2]), math.sin(e[2])
        return np.array([
            t1 * (-cf * cp * f1 + sf * sp * p1) - p1 * sf * f1,
            t1 * (-sf * cp * f1 - cf * sp * p1) + p1 * cf * f1,
            t1 * cp * p1])
    phi, theta, psi = e[..., 0], e[..., 1], e[..., 2]
    fd, td, pd = ed[..., 0], ed[..., 1], ed[..., 2]
    cf, sf = np.cos(phi), np.sin(phi)
    out = np.empty(np.broadcast_shapes(e.shape, np.shape(ed)))
    # θ̇·(∂E/∂θ-column terms) + ψ̇·(…), column by column; the zero entries are kept as products
    # (x·0) so that every value is the one of the stacked (θ̇·d₂ + ψ̇·d₃) form, to the bit.
    if seq == "zyx":
        ct, st = np.cos(theta), np.sin(theta)
        out[..., 0] = td * (-cf * fd) + pd * (-sf * ct * fd - cf * st * td)
        out[..., 1] = td * (-sf * fd) + pd * (cf * ct * fd - sf * st * td)
        out[..., 2] = td * 0.0 + pd * (-ct * td)
        return out
    cp, sp = np.cos(psi), np.sin(psi)
    out[..., 0] = td * (-cf * cp * fd + sf * sp * pd) + pd * (-sf * fd)
    out[..., 1] = td * (-sf * cp * fd - cf * sp * pd) + pd * (cf * fd)
    out[..., 2] = td * (cp * pd) + pd * 0.0
    return out


def angle_rates(
    e: np.ndarray, omega: np.ndarray, alpha: np.ndarray | None = None, seq: str = "zyx", *,
    inverse: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Angle rates ė and accelerations ë from world angular velocity and acceleration.

    Args:
        e: Angles (..., 3).
        omega: World angular velocity (..., 3), rad/s.
        alpha: World angular acceleration (..., 3), rad/s², or ``None``.
        seq: ``"zyx"`` or ``"zxy"``.
        inverse: ``rate_matrix_inverse(e, seq)`` when the caller has it already.

    Returns:
        ``(ė, ë)``; ``ë`` is ``None`` when ``alpha`` is.
    """
    e = np.asarray(e, float)
    Einv = rate_matrix_inverse(e, seq) if inverse is None else inverse
    ed = (Einv @ np.asarray(omega, float)[..., None])[..., 0]
    if alpha is None:
        return ed, None
    rhs = np.asarray(alpha, float) - rate_matrix_dot_rates(e, ed, seq)
    edd = (Einv @ rhs[..., None])[..., 0]
    return ed, edd


def omega_from_rates(
    e: np.ndarray, ed: np.ndarray, edd: np.ndarray | None = None, seq: str = "zyx"
) -> tuple[np.ndarray, np.ndarray | None]:
    """World angular velocity ω = E·ė and acceleration α = E·ë + Ė·ė from angles and their rates."""
    e = np.asarray(e, float)
    ed = np.asarray(ed, float)
    E = rate_matrix(e, seq)
    omega = (E @ ed[..., None])[..., 0]
    if edd is None:
        return omega, None
    alpha = (E @ np.asarray(edd, float)[..., None])[..., 0] + rate_matrix_dot_rates(
        e, ed, seq
    )
    return omega, alpha


class AngleUnwrapper:
    """Makes angles continuous in time by adding multiples of 2π, chunk by chunk.

    Each sample is shifted by the multiple of 2π that brings it nearest to the previous sample
    advanced by the trapezoidal increment of its rate, so that a wheel turning faster than π per step
    still unwraps correctly. The turns are counted as integers (exact) and multiplied once by 2π,
    split in float(2π) and its remainder, so that the result stays within about one ulp of the exact
    angle after any number of turns (a running sum of float(2π) drifts by ~ulp per turn). The last
    principal angle and rate of a chunk and the integer turn count are carried to the next chunk, so
    any chunking gives the same bits as one call on the whole series.

    Args:
        dt: Sampling step (s).
    """

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # principal angles, rates
        self._turns: np.ndarray | None = None  # turns added to the last sample (integers)

    def __call__(self, angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
        """The next chunk, unwrapped.

        Args:
            angles: (n, ...) principal angles of the chunk, time along axis 0 (rad).
            rates: (n, ...) their time derivatives (rad/s).
        """
        angles = np.asarray(angles, float)
        rates = np.asarray(rates, float)
        out = angles.copy()
        if angles.shape[0] == 0:
            return out
        if self._last is None:
            ext_a, ext_r, rows = angles, rates, slice(1, None)
        else:
            ext_a = np.concatenate([self._last[0][None], angles])
            ext_r = np.concatenate([self._last[1][None], rates])
            rows = slice(0, None)
        measured = np.diff(ext_a, axis=0)
        expected = 0.5 * self.dt * (ext_r[1:] + ext_r[:-1])
        steps = np.round((expected - measured) / _TWO_PI)  # integers, exact in float64
        if steps.shape[0]:
            if self._turns is not None:
                steps[0] += self._turns
            turns = np.cumsum(steps, axis=0)
            out[rows] += turns * _TWO_PI + turns * _TWO_PI_LOW
            self._turns = turns[-1].copy()
        self._last = angles[-1].copy(), rates[-1].copy()
        return out


def unwrap_angles(angles: np.ndarray, rates: np.ndarray, dt: float) -> np.ndarray:
    """Make a whole series of angles continuous in time (:class:`AngleUnwrapper` in one call).

    Args:
        angles: (N, ...) principal angles, time along axis 0.
        rates: (N, ...) their time derivatives.
        dt: Sampling step (s).
    """
    return AngleUnwrapper(dt)(angles, rates)
