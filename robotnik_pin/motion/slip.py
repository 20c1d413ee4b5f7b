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

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from robotnik_pin.exceptions import InputError
from robotnik_pin.motion.modes import WheelInputs
from robotnik_pin.motion.paths import CompositePath, Section
from robotnik_pin.motion.profiles import PathInputs, SpeedProfile
from robotnik_pin.robot.parameters import RobotParameters

__all__ = ["POWER_DELTA", "SLIP_MODELS", "KnotIntegral", "SlipMap", "SlipPathInputs",
           "odometry", "odometry_of_stages", "odometry_stages"]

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

    def yaw_function(self, dw: Any) -> np.ndarray:
        """g(Δω) = k_Y(Δω)·Δω = ηRΔω/(χ(Δω)a), the yaw rate at the difference Δω, and its
        first three derivatives in Δω: (4, …) (g′ = k₀(r + Δω r′), g″ = k₀(2r′ + Δω r″),
        g‴ = k₀(3r″ + Δω r‴) with r = 1/χ, k₀ = ηR/a)."""
        dw = np.asarray(dw, dtype=float)
        chi, c1, c2 = self.expansion(dw)
        c3 = np.zeros(dw.shape)
        if self.model == "power":  # χ‴ of c·S^q, S = Δω² + δ², q = p/2
            q, S = 0.5 * self.power_exponent, dw * dw + POWER_DELTA ** 2
            c3 = self.power_gain * (12.0 * q * (q - 1.0) * dw * S ** (q - 2.0)
                                    + 8.0 * q * (q - 1.0) * (q - 2.0) * dw ** 3 * S ** (q - 3.0))
        r = 1.0 / chi
        r1 = -c1 * r * r
        r2 = 2.0 * c1 * c1 * r ** 3 - c2 * r * r
        r3 = -6.0 * c1 ** 3 * r ** 4 + 6.0 * c1 * c2 * r ** 3 - c3 * r * r
        k0 = self.efficiency * self.radius / self.track
        return k0 * np.stack([dw * r, r + dw * r1, 2.0 * r1 + dw * r2, 3.0 * r2 + dw * r3])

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
    return odometry_of_stages(slip, odometry_stages(inputs, times, substeps=substeps), start)


def odometry_stages(inputs: WheelInputs, times: Any, *, substeps: int = 4
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The side rates at every RK4 stage of :func:`odometry` (they do not depend on the map:
    a calibration evaluates them once per log): the substeps' lengths h (m,), ω_R and ω_L at
    each substep's start, middle and end (m, 3), and ``substeps``.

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
    return h, D[:, 1, 0].reshape(-1, 3), D[:, 1, 1].reshape(-1, 3), substeps


def odometry_of_stages(slip: SlipMap, stages: tuple[np.ndarray, np.ndarray, np.ndarray, int],
                       start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """:func:`odometry` from the rates at the stages (:func:`odometry_stages`)."""
    h, wR, wL, substeps = stages
    vx, vy, yaw = slip.body_velocity(wR, wL)
    # φ̇ does not depend on the pose, so RK4's yaw stages are known from the rates alone:
    # k1 = φ̇(τ), k2 = k3 = φ̇(τ + h/2), k4 = φ̇(τ + h); the yaw at each substep's start is the
    # running sum of its increments, and the position stages take the yaw at their stage
    # (φ, φ + h/2·k1, φ + h/2·k2, φ + h·k3): the loop of classic RK4, vectorised.
    x0, y0, f0 = (float(c) for c in start)
    dyaw = h / 6.0 * (yaw[:, 0] + 2.0 * yaw[:, 1] + 2.0 * yaw[:, 1] + yaw[:, 2])
    f = np.cumsum(np.concatenate([[f0], dyaw]))[:-1]
    angles = np.stack([f, f + 0.5 * h * yaw[:, 0], f + 0.5 * h * yaw[:, 1], f + h * yaw[:, 1]],
                      axis=1)
    cols = [0, 1, 1, 2]  # the stage times of k1 … k4
    c, sn = np.cos(angles), np.sin(angles)
    kx = vx[:, cols] * c - vy[:, cols] * sn
    ky = vx[:, cols] * sn + vy[:, cols] * c
    weights = np.array([1.0, 2.0, 2.0, 1.0])
    steps = np.column_stack([h / 6.0 * (kx @ weights), h / 6.0 * (ky @ weights), dyaw])
    poses = np.cumsum(np.vstack([[x0, y0, f0], steps]), axis=0)
    return np.ascontiguousarray(poses[::substeps])



_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


class KnotIntegral:
    """F(t) = ∫_{t0}^{t} f(τ) dτ of a function that is smooth between breakpoints, at any times.

    The integral is kept at knots t0 < k₁ < … (the breakpoints and a grid of ``step``, extended
    in blocks of 256 steps as later times come), and the last piece up to t is added by 8-point
    Gauss–Legendre quadrature, as is each knot interval: exact to rounding for the polynomial
    pieces of the inputs, and bounded work per time whatever the length of the run. The knots
    do not depend on which times are asked, so neither does F(t).

    Args:
        f: f(t) for an array of times (any shape), vectorised.
        t0: The lower limit (s); end: the last time f accepts (s; ``inf`` for none).
        breakpoints: Times where f is not smooth (s).
        step: The largest knot interval (s).
    """

    def __init__(self, f: Callable[[np.ndarray], np.ndarray], t0: float, end: float,
                 breakpoints: Any = (), step: float = 0.05) -> None:
        self.f, self.t0, self.end, self.step = f, float(t0), float(end), float(step)
        self.breakpoints = np.sort(np.asarray(breakpoints, dtype=float).reshape(-1))
        self.knots = np.array([self.t0])
        self.values = np.array([0.0])

    def _pieces(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        half = 0.5 * (hi - lo)
        t = (0.5 * (hi + lo))[:, None] + half[:, None] * _GL_NODES[None]
        return half * (np.asarray(self.f(t), dtype=float) @ _GL_WEIGHTS)

    def _extend(self, t_max: float) -> None:
        bps = self.breakpoints
        while self.knots[-1] < t_max and self.knots[-1] < self.end:
            lo = float(self.knots[-1])
            hi = min(lo + 256 * self.step, self.end)
            inner = bps[np.searchsorted(bps, lo, side="right"):np.searchsorted(bps, hi, "left")]
            new = np.union1d(lo + self.step * np.arange(1, 257), inner)
            new = np.append(new[new < hi], hi)
            pieces = self._pieces(np.concatenate([[lo], new[:-1]]), new)
            self.knots = np.concatenate([self.knots, new])
            self.values = np.concatenate([self.values, self.values[-1] + np.cumsum(pieces)])

    def __call__(self, times: Any) -> np.ndarray:
        """F at the times (≥ t0), of their shape."""
        times = np.asarray(times, dtype=float)
        flat = times.reshape(-1)
        if flat.size == 0:
            return np.zeros(times.shape)
        self._extend(float(flat.max()))
        j = np.clip(np.searchsorted(self.knots, flat, side="right") - 1, 0, self.knots.size - 1)
        lo = self.knots[j]
        return (self.values[j] + self._pieces(lo, np.maximum(flat, lo))).reshape(times.shape)


class SlipPathInputs(PathInputs):
    """The inverse use of a slip map: the wheel angles (θ₆, θ₈, relative to the chassis) that
    make the slipping robot follow a path with a speed profile (docs/slip.md, "Inverse use").

    The chassis point Q = P + x_ICR·u, at the longitudinal coordinate of the chassis' ICR, has
    no lateral velocity under the map (v_y + φ̇·x_ICR = 0): it moves like the axle of a
    unicycle. Q follows the path with the profile's arc length s(t) and the chassis' yaw is the
    path's heading h(s), so the map must give v_x = ṡ and φ̇ = ḣ = κṡ. Its inverse:

        Δω = g⁻¹(φ̇)  (g(Δω) = k_Y(Δω)·Δω; constant χ: Δω = φ̇/k_Y),
        ω_L = (v_x − k_R·Δω)/(k_R + k_L),  ω_R = ω_L + Δω,

    integrated from 0: Δθ = ∫Δω dt (constant χ: (h − h₀)/k_Y exactly; ``power``:
    :class:`KnotIntegral`), θ₈ = (s − k_R·Δθ)/(k_R + k_L), θ₆ = θ₈ + Δθ. The derivatives of Δω
    follow from φ̇ = g(Δω): Δω̇ = φ̈/g′, Δω̈ = (φ⃛ − g″Δω̇²)/g′,
    Δω⃛ = (φ⁗ − 3g″Δω̇Δω̈ − g‴Δω̇³)/g′. With ideal rolling these are :class:`PathInputs`.

    Drive them with :class:`~robotnik_pin.motion.wheel_driven.WheelDrivenMotion` from
    :attr:`start` (P behind the path's start by x_ICR).

    Args:
        params: Robot parameters, with the ``[slip]`` map (R, a).
        path: The path of Q; profile: the speed profile along it.
    """

    def __init__(self, params: RobotParameters, path: Section | CompositePath,
                 profile: SpeedProfile) -> None:
        super().__init__(params, path, profile)
        self.slip = SlipMap.from_parameters(params)
        kR, kL = self.slip.speed_coefficients
        self._kR, self._kLR = kR, kR + kL
        self._kY = float(self.slip.yaw_coefficient(0.0)[0])
        self._angle = (KnotIntegral(self._difference_of, profile.t0, profile.end_time,
                                    self.breakpoints())
                       if self.slip.model == "power" else None)

    @property
    def start(self) -> tuple[float, float, float]:
        """The start pose (x, y, φ) of P for the wheel-driven mode: Q at the path's start,
        P = Q − x_ICR·(cos h₀, sin h₀), the yaw h₀."""
        p0 = self.path.evaluate(0.0)
        h0 = float(p0.heading)
        x, y = (float(c) for c in np.asarray(p0.position, dtype=float))
        return (x - self.slip.x_icr * math.cos(h0), y - self.slip.x_icr * math.sin(h0), h0)

    def _difference_of(self, t: np.ndarray) -> np.ndarray:
        """Δω at times of any shape (the integrand of Δθ)."""
        return self._difference(t.reshape(-1))[0].reshape(t.shape)

    def _difference(self, times: np.ndarray) -> np.ndarray:
        """(4, n): Δω and its first three time derivatives along the path."""
        _, h_d = self.path_derivatives(times)
        if self.slip.model != "power":
            return h_d[1:] / self._kY
        yaw = h_d[1]
        dw = yaw / (self.slip.efficiency * self.slip.radius / self.slip.track)  # from χ = 1
        for _ in range(60):  # Newton on g(Δω) = φ̇, g increasing for p ≤ 1 (SlipMap.inverse)
            g = self.slip.yaw_function(dw)
            step = (g[0] - yaw) / g[1]
            dw = dw - step
            if np.all(np.abs(step) <= 1e-14 * np.maximum(1.0, np.abs(dw))):
                break
        g = self.slip.yaw_function(dw)
        d1 = h_d[2] / g[1]
        d2 = (h_d[3] - g[2] * d1 * d1) / g[1]
        d3 = (h_d[4] - 3.0 * g[2] * d1 * d2 - g[3] * d1 ** 3) / g[1]
        return np.stack([dw, d1, d2, d3])

    def derivatives_at(self, times: np.ndarray) -> np.ndarray:
        """Derivatives 0..4 of (θ₆, θ₈) at many times, (n, 5, 2) (class docstring).

        Raises:
            InputError: a time outside the profile.
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        s_d, h_d = self.path_derivatives(times)
        dth = np.empty_like(s_d)
        if self._angle is None:
            dth[:] = h_d / self._kY
        else:
            dth[0] = self._angle(times)
            dth[1:] = self._difference(times)
        left = (s_d - self._kR * dth) / self._kLR
        out = np.empty((times.size, 5, 2))
        out[:, :, 0] = (left + dth).T
        out[:, :, 1] = left.T
        return out
