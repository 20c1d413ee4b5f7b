"""Driving along a path: speed profiles and the rear-wheel inputs they give (ideal differential drive).

A :class:`SpeedProfile` is a chain of segments along the arc length of G (the chassis' reference point
on the ground, docs/kinematics.md), each driven at constant velocity (``acceleration = 0``), under
traction (``> 0``) or braking (``< 0``). Within segment i, starting at time t_i, arc length S_i and
speed v_i,

    s(t) = S_i + v_i·(t − t_i) + a_i·(t − t_i)²/2,    ṡ = v_i + a_i·(t − t_i),    s̈ = a_i,

and its duration follows exactly from its length L_i: T_i = 2·L_i/(v_i + v_i'), with the end speed
v_i' = √(v_i² + 2·a_i·L_i) (this form has no cancellation for small a_i). A braking segment whose speed
would reach zero or below is refused.

:class:`PathInputs` turns a path and a speed profile into the rear-wheel angles of an ideal
differential drive with contact track a and tyre radius R (wheel 6 rear-right, 8 rear-left):

    θ6(t) = (s + (a/2)·(h(s) − h₀))/R,    θ8(t) = (s − (a/2)·(h(s) − h₀))/R,

with h the path's heading (positive curvature turns left, so the right wheel 6 is the outer one). The
derivatives follow by the chain rule with ḣ = κṡ, ḧ = κ'ṡ² + κs̈, h⃛ = κ''ṡ³ + 3κ'ṡs̈ + κs⃛,
h⁗ = 6κ''ṡ²s̈ + κ'(3s̈² + 4ṡs⃛) + κs⁗ (κ''' = 0 for lines, arcs and clothoids). These inputs make the
yaw check of :class:`~robotnik_pin.motion.modes.PathMotion`, R·(θ6 − θ8)/a = h(s) − h₀, hold exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robotnik_pin.exceptions import InputError, ScenarioError
from robotnik_pin.motion.modes import PathMotion, WheelInputs
from robotnik_pin.motion.paths import CompositePath, Section
from robotnik_pin.robot.parameters import RobotParameters
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.validation import SCALAR_TYPES, check_number

__all__ = ["MOTIONS", "PathInputs", "SpeedProfile", "SpeedSegment", "drive"]

#: Motion names of the scenario format and the sign of their acceleration.
MOTIONS = {"traction": 1.0, "constant": 0.0, "braking": -1.0}

#: Slack (s) tolerated outside the profile's time span before refusing a time.
_T_SLACK = 1e-9


def _finite(value: float, key: str, section: int | None, *, positive: bool = False) -> float:
    """``value`` as a finite (``positive``: and > 0) float
    (:func:`~robotnik_pin.util.validation.check_number`), or a ScenarioError naming the section and key."""
    return check_number(value, lambda m: ScenarioError(m, section=section, key=key),
                        types=SCALAR_TYPES, positive=positive)


@dataclass(frozen=True)
class SpeedSegment:
    """One segment of a speed profile.

    Attributes:
        length: Arc length of G covered by the segment (m), positive.
        acceleration: Signed longitudinal acceleration s̈ (m/s²): > 0 traction, 0 constant velocity,
            < 0 braking.
    """

    length: float
    acceleration: float = 0.0

    @property
    def motion(self) -> str:
        """``"traction"``, ``"constant"`` or ``"braking"``."""
        if self.acceleration > 0.0:
            return "traction"
        return "braking" if self.acceleration < 0.0 else "constant"


class SpeedProfile:
    """Piecewise-quadratic arc length s(t) of G: a chain of constant-acceleration segments.

    Args:
        segments: The segments, in order (at least one).
        speed: Speed ṡ at the start of the first segment (m/s). It may be 0 only if the first
            segment is a traction segment (the robot starts from rest).
        t0: Start time (s).

    Raises:
        ScenarioError: non-finite or non-positive length, a start speed that is negative (or zero
            without traction), or a braking segment whose speed reaches zero or below (``section`` =
            segment index, ``key`` = ``"acceleration"``).

    Attributes:
        segments: The segments.
        speeds: (n + 1,) speed at each segment start, then the final speed (m/s).
        times: (n + 1,) start time of each segment, then the end time (s).
        boundaries: (n + 1,) arc length at each segment start, then the total length (m).
    """

    def __init__(self, segments: Sequence[SpeedSegment], speed: float, t0: float = 0.0) -> None:
        items = tuple(segments)
        if not items:
            raise ScenarioError("a speed profile needs at least one segment", key="section")
        v = _finite(speed, "speed", 0)
        t = _finite(t0, "t0", None)
        if v < 0.0 or (v == 0.0 and items[0].acceleration <= 0.0):
            raise ScenarioError(
                f"the start speed must be positive (or 0 with traction), got {v!r} m/s",
                section=0, key="speed")
        speeds, times, bounds = [v], [t], [0.0]
        for i, seg in enumerate(items):
            if not isinstance(seg, SpeedSegment):
                raise ScenarioError(f"expected a SpeedSegment, got {type(seg).__name__}",
                                    section=i, key="section")
            length = _finite(seg.length, "length", i, positive=True)
            acc = _finite(seg.acceleration, "acceleration", i)
            square = v * v + 2.0 * acc * length
            if (square <= 0.0 or math.sqrt(square) <= 0.0) and acc >= 0.0:
                raise ScenarioError(
                    f"the speed {v:.6g} m/s is too small to drive the section (its square "
                    "underflows)", section=i, key="speed")
            if square <= 0.0 or math.sqrt(square) <= 0.0:
                stop = v * v / (2.0 * -acc)
                raise ScenarioError(
                    f"braking at {-acc:.6g} m/s² from {v:.6g} m/s stops the robot after "
                    f"{stop:.6g} m, before the end of the section ({length:.6g} m); the speed must "
                    "stay positive (brake less, or shorten the section)",
                    section=i, key="acceleration")
            v_end = math.sqrt(square)
            t += 2.0 * length / (v + v_end)
            speeds.append(v_end)
            times.append(t)
            bounds.append(bounds[-1] + length)
            v = v_end
        self.segments = items
        self.speeds = np.array(speeds)
        self.times = np.array(times)
        self.boundaries = np.array(bounds)
        self._acc = np.array([seg.acceleration for seg in items], dtype=float)
        for arr in (self.speeds, self.times, self.boundaries, self._acc):
            arr.setflags(write=False)

    @property
    def t0(self) -> float:
        """Start time (s)."""
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        """End time (s)."""
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return float(self.times[-1] - self.times[0])

    @property
    def length(self) -> float:
        """Total arc length (m)."""
        return float(self.boundaries[-1])

    @property
    def accelerations(self) -> np.ndarray:
        """(n,) signed acceleration of each segment (m/s²)."""
        return self._acc

    def segment_index(self, t: ArrayLike) -> np.ndarray:
        """Index of the segment at time(s) ``t``; at a joint, the later segment.

        Raises:
            InputError: a time outside [t0, end_time] (beyond a 1e-9 s slack) or not finite.
        """
        arr = np.asarray(t, dtype=float)
        lo, hi = (float(arr.min()), float(arr.max())) if arr.size else (self.t0, self.t0)
        if not (self.t0 - _T_SLACK <= lo and hi <= self.end_time + _T_SLACK):  # NaN fails too
            bad = lo if not self.t0 - _T_SLACK <= lo else hi
            raise InputError(f"time {bad:.9g} s is outside the speed profile "
                             f"[{self.t0:.9g}, {self.end_time:.9g}] s", name="t")
        i = np.searchsorted(self.times, arr, side="right") - 1
        return np.minimum(np.maximum(i, 0), len(self.segments) - 1)

    def evaluate(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length, speed and acceleration of G at time(s) ``t``.

        Returns:
            ``(s, ṡ, s̈)`` in m, m/s, m/s², broadcast over ``t``; s clipped to [0, length].
        """
        arr = np.asarray(t, dtype=float)
        i = self.segment_index(arr)
        tau = np.maximum(arr - self.times[i], 0.0)
        acc = self._acc[i]
        s = np.minimum(self.boundaries[i] + self.speeds[i] * tau + 0.5 * acc * tau * tau,
                       self.length)
        return np.maximum(s, 0.0), self.speeds[i] + acc * tau, acc

    def time_at(self, s: ArrayLike) -> np.ndarray:
        """Time(s) at which G reaches arc length(s) ``s`` (inverse of s(t)), in s.

        Raises:
            InputError: ``s`` outside [0, length] (beyond a 1e-9 m slack) or not finite.
        """
        arr = np.asarray(s, dtype=float)
        if not np.all(np.isfinite(arr)) or (arr.size and (
                arr.min() < -1e-9 or arr.max() > self.length + 1e-9 * max(1.0, self.length))):
            raise InputError(f"arc length must lie in [0, {self.length:.9g}] m", name="s")
        arr = np.clip(arr, 0.0, self.length)
        n = len(self.segments)
        i = np.clip(np.searchsorted(self.boundaries, arr, side="right") - 1, 0, n - 1)
        ds = arr - self.boundaries[i]
        v = self.speeds[i]
        root = np.sqrt(np.maximum(v * v + 2.0 * self._acc[i] * ds, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            dt = np.where(ds > 0.0, 2.0 * ds / (v + root), 0.0)
        return self.times[i] + dt


class PathInputs(WheelInputs):
    """Rear-wheel angles of an ideal differential drive following a path with a speed profile.

    θ6 = (s + (a/2)(h(s) − h₀))/R and θ8 = (s − (a/2)(h(s) − h₀))/R (rad), with s(t) from the
    profile; see the module docstring for the derivatives. Both angles are 0 at the profile's start.

    Args:
        params: Robot parameters (tyre radius R, track a).
        path: The path of G; the profile may cover all of it or a first part of it.
        profile: The speed profile; its start time is the time at which G is at the path start.

    Raises:
        ScenarioError: the profile is longer than the path.
    """

    def __init__(self, params: RobotParameters, path: Section | CompositePath,
                 profile: SpeedProfile) -> None:
        self.params = params
        self.path = path if isinstance(path, CompositePath) else CompositePath([path])
        self.profile = profile
        length = self.path.length
        if profile.length > length * (1.0 + 1e-12) + 1e-12:
            raise ScenarioError(f"the speed profile covers {profile.length:.9g} m but the path is "
                                f"only {length:.9g} m long", key="length")
        secs = self.path.sections
        self._start = np.asarray(self.path.boundaries, dtype=float)
        self._len = np.array([sec.length for sec in secs])
        self._k0 = np.array([sec.curvature_start for sec in secs])
        self._dk = np.array([sec.dcurvature for sec in secs])
        # Start heading of each section, continuous along the path (2π shifts included).
        self._h = np.asarray(self.path.evaluate(self._start[:-1]).heading, dtype=float)
        self._h0 = float(self._h[0])
        joints = self._start[1:-1]
        joints = joints[joints < profile.length]
        times = np.concatenate([profile.times[1:-1], profile.time_at(joints)])
        times = np.unique(times)
        if times.size > 1:  # merge coincident joints (a path joint at a profile joint)
            keep = np.concatenate([[True], np.diff(times) > 1e-12])
            times = times[keep]
        self._breaks = times
        self._breaks.setflags(write=False)

    @property
    def t0(self) -> float:
        """Start time (s)."""
        return self.profile.t0

    @property
    def end_time(self) -> float:
        """End time (s)."""
        return self.profile.end_time

    @property
    def t_start(self) -> float:
        """The first time the inputs accept (s; the profile's start, as a wheel log's)."""
        return self.profile.t0

    @property
    def t_end(self) -> float:
        """The last time the inputs accept (s; the profile's end, as a wheel log's)."""
        return self.profile.end_time

    def breakpoints(self) -> np.ndarray:
        """Times (s) of the profile's joints and of G crossing the path's joints, sorted."""
        return self._breaks

    def derivatives(self, t: float) -> np.ndarray:
        """Derivatives 0..4 of (θ6, θ8) at ``t`` (rad, rad/s, …), shape (5, 2)."""
        return self.derivatives_at(np.array([t]))[0]

    def derivatives_at(self, times: np.ndarray) -> np.ndarray:
        """Derivatives 0..4 of (θ6, θ8) at many times, (n, 5, 2).

        Raises:
            InputError: a time outside the profile.
        """
        s_d, h_d = self.path_derivatives(times)
        h_d *= 0.5 * self.params.track
        out = np.empty((s_d.shape[1], 5, 2))
        inv_r = 1.0 / self.params.wheel_radius
        out[:, :, 0] = ((s_d + h_d) * inv_r).T
        out[:, :, 1] = ((s_d - h_d) * inv_r).T
        return out

    def path_derivatives(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(5, n) each: the arc length s(t) of G and the heading change h(s(t)) − h₀ (rad),
        with their time derivatives 1..4 (module docstring).

        Raises:
            InputError: a time outside the profile.
        """
        s, v, acc = self.profile.evaluate(np.asarray(times, dtype=float).reshape(-1))
        i = np.searchsorted(self._start, s, side="right") - 1
        np.minimum(i, self._k0.size - 1, out=i)
        np.maximum(i, 0, out=i)
        ds = np.minimum(np.maximum(s - self._start[i], 0.0), self._len[i])
        k0, dk = self._k0[i], self._dk[i]
        kappa = k0 + dk * ds
        # Heading change h − h₀ and its derivatives (s⃛ = s⁗ = 0 within a segment, κ'' = 0).
        h_d = np.empty((5, s.size))
        h_d[0] = (self._h[i] - self._h0) + k0 * ds + 0.5 * dk * ds * ds
        h_d[1] = kappa * v
        h_d[2] = dk * v * v + kappa * acc
        h_d[3] = 3.0 * dk * v * acc
        h_d[4] = 3.0 * dk * acc * acc
        s_d = np.zeros((5, s.size))
        s_d[0], s_d[1], s_d[2] = s, v, acc
        return s_d, h_d


def drive(params: RobotParameters, path: Section | CompositePath, profile: SpeedProfile, *,
          mode: str | None = None, terrain: Terrain | None = None,
          suspension: str | None = None) -> PathMotion:
    """The driving-mode closure of a path driven with a speed profile.

    Args:
        params: Robot parameters.
        path: The path of G, in the horizontal plane.
        profile: The speed profile; its start time is the motion's t0.
        mode: Optional declared mode code (every sample must then be in it).
        terrain: The ground (default flat horizontal ground).
        suspension: ``"paper"`` or ``"springs"`` (default: the paper's on flat ground, else the
            springs, :class:`~robotnik_pin.motion.modes.PathMotion`).

    Returns:
        A :class:`~robotnik_pin.motion.modes.PathMotion` with :class:`PathInputs`.

    Raises:
        ScenarioError: profile longer than the path; ModeError: |κ| ≥ 2/a somewhere.
    """
    return PathMotion(params, path, PathInputs(params, path, profile), mode=mode, t0=profile.t0,
                      terrain=terrain, suspension=suspension)
