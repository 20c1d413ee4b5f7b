"""Skid-steer slip maps: the body velocity of P from the side wheel rates (docs/slip.md).

P is the ground point under the chassis CM; its body velocity (v_x, v_y, φ̇) has v_x forward, v_y
to the left and φ̇ counter-clockwise. The side rates are ω_R (wheel 6, right) and ω_L (wheel 8,
left), relative to the chassis (rad/s). Every map has the form

    v_x = k_R·ω_R + k_L·ω_L,   φ̇ = k_Y·(ω_R − ω_L),   v_y = −x_ICR·φ̇

with k_R = ηR(1 + ε)/2, k_L = ηR(1 − ε)/2 and k_Y = ηR/(χ·a):

- ``ideal``: χ = 1, ε = 0, x_ICR = 0, η = 1;
- ``icr`` (Martínez et al. 2005, Mandow et al. 2007): the treads' instantaneous centres of
  rotation at y_L = χ(1 + ε)a/2 and y_R = −χ(1 − ε)a/2, the chassis' at x_ICR;
- ``power``: as ``icr`` with the expansion set by the wheel-speed difference Δω = ω_R − ω_L,
  χ(Δω) = 1 + c·[(Δω² + δ²)^(p/2) − δ^p], δ = :data:`POWER_DELTA`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robotnik_pin.exceptions import InputError
from robotnik_pin.motion.modes import WheelInputs
from robotnik_pin.robot.parameters import RobotParameters

__all__ = ["POWER_DELTA", "SLIP_MODELS", "SlipMap", "odometry"]

#: The slip models (``[slip] model``).
SLIP_MODELS = ("ideal", "icr", "power")
#: δ (rad/s) of the ``power`` expansion: |Δω|^p regularised at Δω = 0 (C^∞, χ(0) = 1).
POWER_DELTA = 0.01


@dataclass(frozen=True)
class SlipMap:
    """One slip map (module docstring).

    Attributes:
        model: ``"ideal"``, ``"icr"`` or ``"power"``.
        radius: R (m); track: a (m).
        chi: χ of ``icr`` (1 otherwise); asymmetry: ε; x_icr: x_ICR (m); efficiency: η.
        power_gain, power_exponent: c and p of ``power``.
    """

    model: str
    radius: float
    track: float
    chi: float = 1.0
    asymmetry: float = 0.0
    x_icr: float = 0.0
    efficiency: float = 1.0
    power_gain: float = 0.0
    power_exponent: float = 0.5

    @classmethod
    def from_parameters(cls, p: RobotParameters) -> SlipMap:
        """The map of the parameters' ``[slip]`` table (``ideal`` ignores the numbers)."""
        if p.slip_model == "ideal":
            return cls("ideal", p.wheel_radius, p.track)
        return cls(p.slip_model, p.wheel_radius, p.track,
                   chi=p.slip_chi if p.slip_model == "icr" else 1.0,
                   asymmetry=p.slip_chi_asymmetry, x_icr=p.slip_x_icr,
                   efficiency=p.slip_efficiency, power_gain=p.slip_power_gain,
                   power_exponent=p.slip_power_exponent)

    @property
    def speed_coefficients(self) -> tuple[float, float]:
        """(k_R, k_L): v_x = k_R·ω_R + k_L·ω_L (m)."""
        r = self.efficiency * self.radius
        return 0.5 * r * (1.0 + self.asymmetry), 0.5 * r * (1.0 - self.asymmetry)

    def expansion(self, dw: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """χ(Δω) and its first two derivatives in Δω (rad/s; arrays of Δω's shape)."""
        dw = np.asarray(dw, dtype=float)
        if self.model != "power":
            return np.full(dw.shape, self.chi), np.zeros(dw.shape), np.zeros(dw.shape)
        c, p, d2 = self.power_gain, self.power_exponent, POWER_DELTA ** 2
        s = dw * dw + d2
        chi = 1.0 + c * (s ** (0.5 * p) - POWER_DELTA ** p)
        d1 = c * p * dw * s ** (0.5 * p - 1.0)
        dd = c * p * (s ** (0.5 * p - 1.0) + (p - 2.0) * dw * dw * s ** (0.5 * p - 2.0))
        return chi, d1, dd

    def yaw_coefficient(self, dw: Any, dwd: Any = 0.0,
                        dwdd: Any = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """k_Y = ηR/(χ a) at Δω and its first two time derivatives along Δω(t) (Δω̇, Δω̈)."""
        chi, c1, c2 = self.expansion(dw)
        dwd, dwdd = np.asarray(dwd, dtype=float), np.asarray(dwdd, dtype=float)
        k0 = self.efficiency * self.radius / self.track
        chid = c1 * dwd
        chidd = c2 * dwd * dwd + c1 * dwdd
        k = k0 / chi
        kd = -k0 * chid / chi ** 2
        kdd = k0 * (2.0 * chid * chid / chi ** 3 - chidd / chi ** 2)
        return k, kd, kdd

    def body_velocity(self, wR: Any, wL: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(v_x, v_y, φ̇) of P at the side rates ω_R, ω_L (rad/s)."""
        wR, wL = np.asarray(wR, dtype=float), np.asarray(wL, dtype=float)
        kR, kL = self.speed_coefficients
        yaw = self.yaw_coefficient(wR - wL)[0] * (wR - wL)
        return kR * wR + kL * wL, -self.x_icr * yaw, yaw

    def body_rates(self, D: np.ndarray) -> tuple[np.ndarray, ...]:
        """From the side rates' derivatives D (..., k ≥ 3, 2) (rows: angle, rate, acceleration, …;
        columns ω_R's wheel 6, ω_L's wheel 8): v_x, v̇_x, φ̇, φ̈, φ⃛ (each (...,)); v_y = −x_ICR·φ̇."""
        kR, kL = self.speed_coefficients
        vx = kR * D[..., 1, 0] + kL * D[..., 1, 1]
        vxd = kR * D[..., 2, 0] + kL * D[..., 2, 1]
        dw = D[..., 1, 0] - D[..., 1, 1]
        dwd = D[..., 2, 0] - D[..., 2, 1]
        dwdd = D[..., 3, 0] - D[..., 3, 1] if D.shape[-2] > 3 else np.zeros(dw.shape)
        k, kd, kdd = self.yaw_coefficient(dw, dwd, dwdd)
        yaw = k * dw
        yawd = kd * dw + k * dwd
        yawdd = kdd * dw + 2.0 * kd * dwd + k * dwdd
        return vx, vxd, yaw, yawd, yawdd

    def inverse(self, vx: Any, yaw_rate: Any, *, iterations: int = 50) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
        """The side rates (ω_R, ω_L) that give P the forward speed v_x and the yaw rate φ̇
        (constant χ: closed form; ``power``: Newton on Δω, φ̇ = k_Y(Δω)·Δω being increasing in
        Δω for p ≤ 1: d(Δω/χ)/dΔω = (χ − Δω χ')/χ² and χ − Δω χ' ≥ 1 there)."""
        vx, yaw = np.asarray(vx, dtype=float), np.asarray(yaw_rate, dtype=float)
        k0 = self.efficiency * self.radius / self.track
        dw = yaw / (k0 / self.chi)  # exact for a constant χ
        if self.model == "power":
            for _ in range(iterations):
                chi, c1, _ = self.expansion(dw)
                f = k0 * dw / chi - yaw
                df = k0 * (chi - dw * c1) / chi ** 2
                step = f / df
                dw = dw - step
                if np.all(np.abs(step) <= 1e-14 * np.maximum(1.0, np.abs(dw))):
                    break
        kR, kL = self.speed_coefficients
        wL = (vx - kR * dw) / (kR + kL)
        return wL + dw, wL


def odometry(slip: SlipMap, inputs: WheelInputs, times: Any,
             start: tuple[float, float, float] = (0.0, 0.0, 0.0), *,
             substeps: int = 4) -> np.ndarray:
    """Planar odometry of P through a slip map: the poses (x, y, φ) (n, 3) at ``times``.

    The side rates are the inputs' (θ̇₆ for the right side, θ̇₈ for the left); the body velocity
    (v_x, v_y, φ̇) of the map is integrated in the world, ẋ = v_x cos φ − v_y sin φ,
    ẏ = v_x sin φ + v_y cos φ, by classic RK4 with ``substeps`` steps per interval of ``times``
    (the rates at every stage in one vectorised call of the inputs). It is what a robot's
    odometry computes from its encoders, and what the wheel-driven mode's rolling rows impose on
    P (tests/test_slip.py checks the two against each other).

    Raises:
        InputError: ``times`` not strictly increasing and finite, or ``substeps`` < 1.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    if t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise InputError("must be finite and strictly increasing", name="times")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise InputError(f"must be a positive integer, got {substeps!r}", name="substeps")
    # every stage time: per substep τ, τ + h/2, τ + h
    edges = (t[:-1, None] + np.diff(t)[:, None] * (np.arange(substeps + 1) / substeps)[None])
    h = np.diff(edges, axis=1).reshape(-1)
    lo = edges[:, :-1].reshape(-1)
    stage = np.stack([lo, lo + 0.5 * h, lo + h], axis=1)
    D = np.asarray(inputs.derivatives_at(stage.reshape(-1)), dtype=float)
    vx, vy, yaw = slip.body_velocity(D[:, 1, 0], D[:, 1, 1])
    vx, vy, yaw = (a.reshape(-1, 3).tolist() for a in (vx, vy, yaw))
    x, y, f = (float(c) for c in start)
    out = np.empty((t.size, 3))
    out[0] = x, y, f
    cos, sin = np.cos, np.sin

    def rate(f: float, j: int, i: int) -> tuple[float, float, float]:
        c, s = float(cos(f)), float(sin(f))
        u, w = vx[j][i], vy[j][i]
        return u * c - w * s, u * s + w * c, yaw[j][i]

    hs = h.tolist()
    for k in range(t.size - 1):
        for m in range(substeps):
            j = k * substeps + m
            dt = hs[j]
            k1 = rate(f, j, 0)
            k2 = rate(f + 0.5 * dt * k1[2], j, 1)
            k3 = rate(f + 0.5 * dt * k2[2], j, 1)
            k4 = rate(f + dt * k3[2], j, 2)
            x += dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            y += dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            f += dt / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        out[k + 1] = x, y, f
    return out

