"""Rear-wheel inputs θ6(t), θ8(t) of the wheel-driven mode: from functions, from samples, from CSV.

Each angle is the wheel's rotation relative to the chassis, as an encoder measures it (rad); the
rates are in rad/s. Every class here implements :class:`robotnik_pin.motion.modes.WheelInputs`:
``derivatives(t)`` is the (5, 2) array whose row k is the k-th time derivative of (θ6, θ8).

- :class:`FunctionInputs`: three callables (angles, rates, accelerations), and optionally the
  jerks and snaps; when these are missing they come from central differences (steps below).
- :class:`SplineInputs`: a C² cubic spline (``scipy.interpolate.CubicSpline``, not-a-knot ends)
  of sampled angles, or of sampled rates integrated exactly (``antiderivative``). Derivatives 0..4
  are exact from the piecewise polynomials; the knots are the breakpoints; no extrapolation.
- :func:`load_wheel_log` / :func:`write_wheel_log`: the CSV wheel log (docs/wheel-driven.md,
  "Wheel inputs"), with typed errors naming the file, the column and the line
  (:class:`~robotnik_pin.exceptions.WheelInputError`).
"""

from __future__ import annotations

import csv
import io
import itertools
import re
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from scipy.interpolate import CubicSpline, PPoly

from robotnik_pin.exceptions import InputError, OutputError, WheelInputError
from robotnik_pin.motion.modes import WheelInputs
from robotnik_pin.util.io import atomic_write_text
from robotnik_pin.util.validation import REAL_TYPES, check_number

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "ANGLE_COLUMNS",
    "MAX_WHEEL_RATE",
    "RATE_COLUMNS",
    "FunctionInputs",
    "SplineInputs",
    "load_wheel_log",
    "wheel_log_text",
    "write_wheel_log",
]

#: Largest accepted wheel rate |θ̇| (rad/s) of a wheel log or a spline: 100 rad/s, about 11 m/s on
#: the shipped 0.11 m tyres (R·θ̇), several times anything the robot can drive. Checked on the rate
#: samples of a rate log, and on the interpolant of both kinds (exactly: the largest |θ̇| of every
#: polynomial piece, see :meth:`SplineInputs.rate_excess`).
MAX_WHEEL_RATE = 100.0
#: The columns of an angle log (s, rad, rad) and of a rate log (s, rad/s, rad/s).
ANGLE_COLUMNS = ("t", "theta_6", "theta_8")
RATE_COLUMNS = ("t", "omega_6", "omega_8")
#: Fewest samples of a spline (a not-a-knot cubic needs four to be a true cubic).
MIN_SAMPLES = 4
#: Relative slack on the spline's time range: t may exceed it by 1e-9·max(1, |t|).
TIME_SLACK = 1e-9
#: Steps (s) of the central differences of :class:`FunctionInputs`: ε^(1/3) ≈ 6.1e-6 s for a first
#: difference (jerk from accelerations, snap from jerks), ε^(1/4) ≈ 1.2e-4 s for the second
#: difference (snap from accelerations), the steps that balance truncation and rounding for
#: values of order one; at least 2²⁰ ulps of t (t·2⁻³², which takes over beyond |t| ≈ 2.6e4 s for
#: the jerk step), and the differences divide
#: by the steps actually taken, (t + h) − t and t − (t − h).
JERK_STEP = float(np.finfo(float).eps ** (1.0 / 3.0))
SNAP_STEP = float(np.finfo(float).eps ** (1.0 / 4.0))

WheelFunction = Callable[[Any], Any]


def _steps(times: np.ndarray, step: float) -> tuple[np.ndarray, ...]:
    """t ± h and the steps actually taken, (n, 1) each: h = max(step, 2²⁰ ulps of t) s."""
    h = np.maximum(step, 2.0**20 * np.spacing(np.abs(times)))
    tp, tm = times + h, times - h
    return tp, tm, (tp - times)[:, None], (times - tm)[:, None]


def _check_time(t: Any) -> float:
    """A time (s): the project's number rule (:func:`~robotnik_pin.util.validation.check_number`)."""
    return float(check_number(t, _time_error, types=REAL_TYPES))


def _time_error(message: str) -> InputError:
    return InputError(message, name="t")


def _check_times(times: Any) -> np.ndarray:
    try:
        arr = np.asarray(times, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"must be numbers, got {times!r}", name="t") from None
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise InputError(f"must be finite, got {float(arr[bad[0]])!r} at index {int(bad[0])}", name="t")
    return arr


class FunctionInputs(WheelInputs):
    """(θ6, θ8)(t) and its derivatives from callables of the time t (s).

    Each callable maps a time to the two values (θ6, θ8) of its derivative (rad, rad/s, rad/s²,
    rad/s³, rad/s⁴). It may also accept an array of n times and return (n, 2) values: then
    :meth:`derivatives_at` calls it once (checked against single calls at the first and last
    times); if the array call raises or gives another shape or other values, the times are taken
    one at a time.

    Rows 3 and 4 (jerk and snap): ``jerks`` and ``snaps`` when given. Otherwise the jerk is the
    central difference (a(t + h) − a(t − h))/(2h) of ``accelerations`` with h = :data:`JERK_STEP`
    (about 6e-6 s; truncation h²/6·|θ⁽⁵⁾| ≈ 6e-12·|θ⁽⁵⁾|, rounding about 2e-11·|θ̈| per s), and the
    snap the central difference of ``jerks`` (same step) or, without them, the second difference
    (a(t + h) − 2a(t) + a(t − h))/h² with h = :data:`SNAP_STEP` (about 1.2e-4 s; truncation
    h²/12·|θ⁽⁶⁾| ≈ 1.2e-9·|θ⁽⁶⁾|, rounding about 1e-8·|θ̈| per s²). The callables are then also
    evaluated at t ± h, so they must be defined (and smooth) there. Only rows 0–2 enter the
    solvers.

    Args:
        angles: t ↦ (θ6, θ8) (rad).
        rates: t ↦ (θ̇6, θ̇8) (rad/s).
        accelerations: t ↦ (θ̈6, θ̈8) (rad/s²).
        jerks: Optional t ↦ (θ⃛6, θ⃛8) (rad/s³).
        snaps: Optional t ↦ fourth derivatives (rad/s⁴).
        breakpoints: Times (s) where the accelerations may jump (the functions are smooth between
            them); the roll/pitch quadrature is split there.

    Raises:
        InputError: a callable is not callable, or a breakpoint is not finite. At evaluation, a
            callable returning other than two finite values (naming the input and the time).
    """

    def __init__(self, angles: WheelFunction, rates: WheelFunction, accelerations: WheelFunction,
                 jerks: WheelFunction | None = None, snaps: WheelFunction | None = None,
                 breakpoints: Sequence[float] = ()) -> None:
        given = {"angles": angles, "rates": rates, "accelerations": accelerations, "jerks": jerks,
                 "snaps": snaps}
        for name, fn in given.items():
            if fn is not None and not callable(fn):
                raise InputError(f"must be a callable of t, got {type(fn).__name__}", name=name)
        self.angles = angles
        self.rates = rates
        self.accelerations = accelerations
        self.jerks = jerks
        self.snaps = snaps
        try:
            bps = np.asarray(breakpoints, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"must be a sequence of times, got {breakpoints!r}",
                             name="breakpoints") from None
        if not np.all(np.isfinite(bps)):
            raise InputError(f"must be finite, got {bps.tolist()}", name="breakpoints")
        self._breakpoints = np.unique(bps)

    def breakpoints(self) -> np.ndarray:
        """The breakpoints given (sorted, unique), s."""
        return self._breakpoints.copy()

    @staticmethod
    def _value(fn: WheelFunction, name: str, t: float) -> np.ndarray:
        """fn(t) as two floats (possibly non-finite)."""
        try:
            value = np.asarray(fn(t), dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InputError(f"at t = {t!r} s: must return two numbers (θ6, θ8), got an error "
                             f"({exc})", name=name) from None
        if value.shape != (2,):
            raise InputError(f"at t = {t!r} s: must return two values (θ6, θ8), got shape "
                             f"{value.shape}", name=name)
        return value

    def _many(self, fn: WheelFunction, name: str, times: np.ndarray) -> np.ndarray:
        """(n, 2) finite values of ``fn`` at ``times``: one array call if it works, else a loop."""
        n = times.size
        out = None
        if n >= 3:
            try:
                vec = np.asarray(fn(times), dtype=float)
            except Exception:  # not vectorised: one time at a time below
                vec = None
            if vec is not None and vec.shape == (n, 2):
                ends = np.stack([self._value(fn, name, float(times[0])),
                                 self._value(fn, name, float(times[-1]))])
                finite = np.abs(ends[np.isfinite(ends)])
                atol = 1e-12 * max(1.0, float(np.max(finite)) if finite.size else 1.0)
                if np.allclose(vec[[0, -1]], ends, rtol=1e-12, atol=atol, equal_nan=True):
                    out = vec
        if out is None:
            out = np.array([self._value(fn, name, float(t)) for t in times]).reshape(n, 2)
        bad = np.flatnonzero(~np.all(np.isfinite(out), axis=1))
        if bad.size:
            t = float(times[bad[0]])
            raise InputError(f"at t = {t!r} s: non-finite value {out[bad[0]].tolist()}",
                             name=name)
        return out

    def _rows(self, times: np.ndarray) -> np.ndarray:
        """(n, 5, 2) derivatives at ``times`` (finite)."""
        n = times.size
        out = np.empty((n, 5, 2))
        out[:, 0] = self._many(self.angles, "angles", times)
        out[:, 1] = self._many(self.rates, "rates", times)
        out[:, 2] = self._many(self.accelerations, "accelerations", times)
        acc = self.accelerations
        if self.jerks is not None:
            out[:, 3] = self._many(self.jerks, "jerks", times)
        else:
            out[:, 3] = self._first_difference(acc, "accelerations", times, JERK_STEP)
        if self.snaps is not None:
            out[:, 4] = self._many(self.snaps, "snaps", times)
        elif self.jerks is not None:
            out[:, 4] = self._first_difference(self.jerks, "jerks", times, JERK_STEP)
        else:
            tp, tm, hp, hm = _steps(times, SNAP_STEP)
            plus = self._many(acc, "accelerations", tp)
            minus = self._many(acc, "accelerations", tm)
            out[:, 4] = (2.0 * ((plus - out[:, 2]) / hp - (out[:, 2] - minus) / hm)
                         / (hp + hm))
        return out

    def _first_difference(self, fn: WheelFunction, name: str, times: np.ndarray,
                          step: float) -> np.ndarray:
        tp, tm, hp, hm = _steps(times, step)
        return (self._many(fn, name, tp) - self._many(fn, name, tm)) / (hp + hm)

    def derivatives(self, t: float) -> np.ndarray:
        """(5, 2): derivatives 0..4 of (θ6, θ8) at t (s)."""
        return self._rows(np.array([_check_time(t)]))[0]

    def derivatives_at(self, times: np.ndarray) -> np.ndarray:
        """(n, 5, 2): derivatives 0..4 of (θ6, θ8) at many times (s)."""
        return self._rows(_check_times(times))


class SplineInputs(WheelInputs):
    """(θ6, θ8)(t) as a C² piecewise polynomial through sampled data, on [t_start, t_end] only.

    Made by :meth:`from_angles` (a cubic spline of the angles: θ is C², θ⃛ jumps at the knots) or
    :meth:`from_rates` (a cubic spline of the rates integrated exactly: θ is quartic per
    interval and C³). Both splines are ``scipy.interpolate.CubicSpline`` with the not-a-knot end
    condition (θ⃛, resp. ω⃛, continuous at the second and the last-but-one knot), which reproduces
    cubics (resp. cubic rates) exactly. Derivatives 0..4 are those of the polynomial pieces, exact.

    Args:
        ppoly: The piecewise polynomial of (θ6, θ8) over t (s): values of shape (2,), at least
            one interval, finite coefficients; its knots are the sample times.
        kind: ``"angles"`` or ``"rates"``: what was sampled.

    Attributes:
        kind: ``"angles"`` or ``"rates"``.

    Raises:
        InputError: ``ppoly`` is not such a piecewise polynomial, or ``kind`` is unknown; at
            evaluation, a time outside [t_start, t_end] (beyond 1e-9·max(1, |t|)).
    """

    def __init__(self, ppoly: PPoly, kind: Literal["angles", "rates"]) -> None:
        if not isinstance(ppoly, PPoly) or ppoly.c.ndim != 3 or ppoly.c.shape[2] != 2:
            raise InputError("must be a scipy PPoly of (θ6, θ8), coefficients of shape "
                             "(degree + 1, intervals, 2)", name="ppoly")
        if not (np.all(np.isfinite(ppoly.c)) and np.all(np.isfinite(ppoly.x))):
            raise InputError("non-finite coefficients or knots", name="ppoly")
        if kind not in ("angles", "rates"):
            raise InputError(f"must be 'angles' or 'rates', got {kind!r}", name="kind")
        self._ppoly = ppoly
        self.kind = kind
        self._derivs = [ppoly] + [ppoly.derivative(k) for k in range(1, 5)]

    @staticmethod
    def _samples(t: Any, values: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
        try:
            tt = np.asarray(t, dtype=float)
            vv = np.asarray(values, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise InputError("must be arrays of numbers", name=name) from None
        if tt.ndim != 1 or tt.size < MIN_SAMPLES:
            raise InputError(f"t must be a 1-D array of at least {MIN_SAMPLES} times, got shape "
                             f"{tt.shape}", name="t")
        if vv.shape != (tt.size, 2):
            raise InputError(f"must have shape ({tt.size}, 2) (θ6, θ8 at each time), got "
                             f"{vv.shape}", name=name)
        for label, arr in (("t", tt), (name, vv)):
            bad = np.flatnonzero(~np.isfinite(arr.reshape(tt.size, -1)).all(axis=1))
            if bad.size:
                raise InputError(f"non-finite value at sample {int(bad[0])}", name=label)
        steps = np.diff(tt)
        bad = np.flatnonzero(~(steps > 0.0))
        if bad.size:
            k = int(bad[0]) + 1
            raise InputError(f"must be strictly increasing: sample {k} (t = {float(tt[k])!r} s) "
                             f"follows t = {float(tt[k - 1])!r} s", name="t")
        return tt, vv

    @staticmethod
    def _cuts(t: np.ndarray, breaks: Any) -> list[int]:
        """Indices of the samples at the ``breaks`` (s): interior, ≥ 4 samples per segment."""
        try:
            given = np.asarray(breaks, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"must be a sequence of times, got {breaks!r}", name="breaks") from None
        cuts: list[int] = []
        for value in np.unique(given):
            k = int(np.argmin(np.abs(t - value))) if np.isfinite(value) else -1
            if k < 0 or abs(t[k] - value) > TIME_SLACK * max(1.0, abs(float(value))):
                raise InputError(f"{float(value)!r} s is not one of the sample times",
                                 name="breaks")
            if not 0 < k < t.size - 1:
                raise InputError(f"{float(value)!r} s is the first or the last sample time",
                                 name="breaks")
            cuts.append(k)
        edges = [0, *cuts, t.size - 1]
        for lo, hi in itertools.pairwise(edges):
            if hi - lo + 1 < MIN_SAMPLES:
                raise InputError(f"the segment from t = {float(t[lo])!r} to {float(t[hi])!r} s "
                                 f"has {hi - lo + 1} samples; each needs at least {MIN_SAMPLES}",
                                 name="breaks")
        return cuts

    @classmethod
    def _build(cls, t: np.ndarray, values: np.ndarray, kind: Literal["angles", "rates"],
               theta0: np.ndarray, cuts: Sequence[int] = ()) -> SplineInputs:
        """The spline through checked samples (no rate check); non-finite pieces raise.

        With ``cuts`` (sample indices), one not-a-knot spline per segment between them: angle
        splines then join continuously in θ, rate splines in θ and θ̇ (θ̈ jumps at the cuts).
        """
        edges = [0, *cuts, t.size - 1]
        pieces: list[PPoly] = []
        start = theta0
        try:
            with np.errstate(all="ignore"):
                for lo, hi in itertools.pairwise(edges):
                    spline = CubicSpline(t[lo:hi + 1], values[lo:hi + 1], axis=0,
                                         bc_type="not-a-knot")
                    piece: PPoly = spline
                    if kind == "rates":
                        piece = spline.antiderivative()
                        piece.c[-1] += start  # the antiderivative is 0 at the segment's start
                        start = piece(t[hi])
                    pieces.append(piece)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise InputError(f"no cubic spline through the samples ({exc}; sample times too "
                             f"unevenly spaced?)", name=kind) from None
        ppoly = pieces[0] if len(pieces) == 1 else PPoly(
            np.concatenate([p.c for p in pieces], axis=1),
            np.concatenate([pieces[0].x] + [p.x[1:] for p in pieces[1:]]))
        if not np.all(np.isfinite(ppoly.c)):
            raise InputError("the interpolating polynomials overflow (samples too close in time "
                             "or values too large)", name=kind)
        return cls(ppoly, kind)

    @classmethod
    def from_angles(cls, t: Any, theta: Any, breaks: Any = ()) -> SplineInputs:
        """Cubic spline (not-a-knot) of sampled angles.

        Args:
            t: (n,) strictly increasing times (s), n ≥ 4.
            theta: (n, 2) angles (θ6, θ8) (rad).
            breaks: Optional sample times (s) where θ̈ is known to jump (e.g. the start of a
                braking phase): the data are then fitted by one spline per segment between them
                (each of at least 4 samples, not-a-knot at both ends), joined continuously in θ
                only. Without them the spline is C² everywhere and smooths such jumps over a few
                samples.

        Raises:
            InputError: wrong shapes, non-finite values, t not strictly increasing, fewer than 4
                samples (per segment), a break that is not an interior sample time, or an
                interpolated rate beyond :data:`MAX_WHEEL_RATE`.
        """
        tt, vv = cls._samples(t, theta, "theta")
        out = cls._build(tt, vv, "angles", np.zeros(2), cls._cuts(tt, breaks))
        out._check_rates("theta")
        return out

    @classmethod
    def from_rates(cls, t: Any, omega: Any, theta0: Any = (0.0, 0.0),
                   breaks: Any = ()) -> SplineInputs:
        """Cubic spline (not-a-knot) of sampled rates, integrated exactly from ``theta0``.

        Args:
            t: (n,) strictly increasing times (s), n ≥ 4.
            omega: (n, 2) rates (θ̇6, θ̇8) (rad/s), each at most :data:`MAX_WHEEL_RATE` in size.
            theta0: (θ6, θ8) at t[0] (rad).
            breaks: Optional sample times (s) where θ̈ jumps, as in :meth:`from_angles`; the
                segments join continuously in θ and θ̇.

        Raises:
            InputError: as :meth:`from_angles`, a sampled rate beyond the limit, or a non-finite
                ``theta0``.
        """
        tt, vv = cls._samples(t, omega, "omega")
        try:
            start = np.asarray(theta0, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"must be two numbers, got {theta0!r}", name="theta0") from None
        if start.shape != (2,) or not np.all(np.isfinite(start)):
            raise InputError(f"must be two finite numbers, got {theta0!r}", name="theta0")
        big = np.flatnonzero(np.any(np.abs(vv) > MAX_WHEEL_RATE, axis=1))
        if big.size:
            k = int(big[0])
            raise InputError(f"sample {k} (t = {float(tt[k])!r} s): rate {vv[k].tolist()} rad/s "
                             f"beyond MAX_WHEEL_RATE = {MAX_WHEEL_RATE:g} rad/s", name="omega")
        out = cls._build(tt, vv, "rates", start, cls._cuts(tt, breaks))
        out._check_rates("omega")
        return out

    def rate_excess(self) -> tuple[int, int, float, float] | None:
        """The first interval where the interpolated rate exceeds :data:`MAX_WHEEL_RATE`, if any.

        Exact: the largest |θ̇| of a polynomial piece is at an end of the interval or where θ̈
        vanishes inside it (``PPoly.roots`` of θ̈), and |θ̇| is evaluated at all of those.

        Returns:
            ``None``, or ``(interval, wheel, t, rate)``: the first interval (between knots
            ``interval`` and ``interval + 1``) with an excess, the wheel (0 for θ6, 1 for θ8) and
            the time (s) and value (rad/s) of its largest |θ̇| there.
        """
        x = self._ppoly.x
        m = x.size - 1
        found: list[tuple[int, float, int, float, float]] = []
        for wheel in range(2):
            piece = PPoly(self._ppoly.c[:, :, wheel], x)
            rate = piece.derivative(1)
            with np.errstate(all="ignore"):
                roots = np.asarray(piece.derivative(2).roots(discontinuity=False,
                                                             extrapolate=False), dtype=float)
            roots = roots[np.isfinite(roots)]
            times = np.concatenate([x[:-1], x[1:], roots])
            where = np.concatenate([np.arange(m), np.arange(m),
                                    np.clip(np.searchsorted(x, roots, side="right") - 1, 0, m - 1)])
            with np.errstate(all="ignore"):
                values = np.asarray(rate(times), dtype=float)
            bad = ~(np.abs(values) <= MAX_WHEEL_RATE)
            if not bad.any():
                continue
            first = int(np.min(where[bad]))
            mine = np.flatnonzero(where == first)
            k = int(mine[np.argmax(np.nan_to_num(np.abs(values[mine]), nan=np.inf))])
            found.append((first, -abs(float(values[k])), wheel, float(times[k]),
                          float(values[k])))
        if not found:
            return None
        interval, _, wheel, t, value = min(found)
        return interval, wheel, t, value

    def _check_rates(self, name: str) -> None:
        found = self.rate_excess()
        if found is not None:
            k, wheel, t, rate = found
            x = self._ppoly.x
            raise InputError(f"the interpolated rate of wheel {6 + 2 * wheel} reaches {rate:.6g} "
                             f"rad/s at t = {t:.6g} s, between samples {k} and {k + 1} (t = "
                             f"{float(x[k])!r} to {float(x[k + 1])!r} s), beyond MAX_WHEEL_RATE = "
                             f"{MAX_WHEEL_RATE:g} rad/s", name=name)

    @property
    def ppoly(self) -> PPoly:
        """The piecewise polynomial of (θ6, θ8) (rad) over t (s); do not modify it."""
        return self._ppoly

    @property
    def t_start(self) -> float:
        """First sample time (s)."""
        return float(self._ppoly.x[0])

    @property
    def t_end(self) -> float:
        """Last sample time (s)."""
        return float(self._ppoly.x[-1])

    def breakpoints(self) -> np.ndarray:
        """The knots (sample times, s), where θ⃛ (angle splines) or θ⁗ (rate splines) jump."""
        return np.array(self._ppoly.x, dtype=float)

    def _in_range(self, times: np.ndarray) -> None:
        slack = TIME_SLACK * np.maximum(1.0, np.abs(times))
        bad = np.flatnonzero((times < self.t_start - slack) | (times > self.t_end + slack))
        if bad.size:
            t = float(times[bad[0]])
            raise InputError(f"t = {t!r} s is outside the range of the wheel inputs "
                             f"[{self.t_start!r}, {self.t_end!r}] s (no extrapolation)", name="t")

    def derivatives(self, t: float) -> np.ndarray:
        """(5, 2): derivatives 0..4 of (θ6, θ8) at t (s)."""
        return self.derivatives_at(np.array([_check_time(t)]))[0]

    def derivatives_at(self, times: np.ndarray) -> np.ndarray:
        """(n, 5, 2): derivatives 0..4 of (θ6, θ8) at many times (s)."""
        tt = _check_times(times)
        self._in_range(tt)
        return np.stack([p(tt) for p in self._derivs], axis=1)


# --------------------------------------------------------------------------- the CSV wheel log

_KNOWN = frozenset(ANGLE_COLUMNS + RATE_COLUMNS)
_LINE_SPLIT = re.compile(r"\r\n|\r|\n")
_NAN_WORDS = frozenset({"nan", "+nan", "-nan"})


def _accepted() -> str:
    return f"accepted: {', '.join(ANGLE_COLUMNS)} (rad) or {', '.join(RATE_COLUMNS)} (rad/s)"


def _read_lines(path: Path) -> list[tuple[int, str]]:
    """The header and data lines of the file, with their line numbers (1-based)."""
    def fail(message: str, row: int | None = None) -> WheelInputError:
        return WheelInputError(message, path=path, row=row)

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise fail("file not found") from None
    except IsADirectoryError:
        raise fail("is a directory, not a wheel log") from None
    except OSError as exc:
        raise fail(f"cannot read file ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8-sig")  # a UTF-8 byte-order mark is accepted
    except UnicodeDecodeError as exc:
        row = data[: exc.start].count(b"\n") + 1
        raise fail(f"not CSV: not UTF-8 text ({exc.reason})", row) from None
    if "\0" in text:
        raise fail("not CSV: binary data (NUL byte)", text[: text.index("\0")].count("\n") + 1)
    lines = [(k + 1, line) for k, line in enumerate(_LINE_SPLIT.split(text))
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise fail(f"empty file: no header; {_accepted()}")
    return lines


def _fast_numbers(lines: list[tuple[int, str]]) -> np.ndarray | None:
    """Every cell of the data lines as finite floats (n, columns), by numpy's C reader: the
    common case of a clean log, in a few bytes per cell. ``None`` when anything is unusual (a
    cell that is not a finite number, a ragged line, a quote, fewer than one data line): the
    exact parse (:func:`_parse`, :func:`_numbers`) then names the culprit."""
    if len(lines) < 2 or any('"' in line for _, line in lines):
        return None
    text = "\n".join(line for _, line in lines[1:])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            values = np.loadtxt(io.StringIO(text), delimiter=",", dtype=float, ndmin=2,
                                comments=None)
    except ValueError:
        return None
    if values.shape[0] != len(lines) - 1 or not np.isfinite(values).all():
        return None
    return values


def _parse(path: Path, lines: list[tuple[int, str]]) -> pd.DataFrame:
    """The cells of every line (header first, one row per line), as strings."""
    import pandas as pd  # imported when a log is read or written: it costs ~60 MB

    text = "\n".join(line for _, line in lines)
    try:
        frame = pd.read_csv(io.StringIO(text), header=None, dtype=str, keep_default_na=False,
                            na_filter=False, skip_blank_lines=False, index_col=False)
    except pd.errors.ParserError as exc:
        message = str(exc).strip()
        fields = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", message)
        quote = re.search(r"EOF inside string starting at row (\d+)", message)
        if fields:
            k: int | None = int(fields[2]) - 1
            detail = f"{fields[3]} cells where the header has {fields[1]}"
        elif quote:
            k = int(quote[1])
            detail = "a quote that is never closed"
        else:
            k, detail = None, message.split("C error: ")[-1]
        row = lines[k][0] if k is not None and 0 <= k < len(lines) else None
        raise WheelInputError(f"not CSV: {detail}", path=path, row=row) from None
    except (ValueError, UnicodeError) as exc:
        raise WheelInputError(f"not CSV ({exc})", path=path) from None
    cells = frame.fillna("").astype(str)
    spans = np.flatnonzero(cells.apply(lambda col: col.str.contains("\n", regex=False))
                           .to_numpy().any(axis=1))
    if spans.size:
        raise WheelInputError("not CSV: a quoted cell spans several lines", path=path,
                              row=lines[int(spans[0])][0])
    if len(cells) != len(lines):  # pragma: no cover - a cell over several lines is caught above
        raise WheelInputError("not CSV: the lines and the records do not match", path=path)
    return cells


def _columns(path: Path, header: list[str], row: int) -> tuple[Literal["angles", "rates"], list[int]]:
    """The kind of log and the indices of its columns (t, wheel 6, wheel 8) in the header."""
    names = [name.strip() for name in header]
    if len(names) == 1 and any(sep in names[0] for sep in ";\t|"):
        raise WheelInputError(f"not CSV: the header {names[0]!r} has no commas (the separator "
                              f"must be ','); {_accepted()}", path=path, row=row)
    for k, name in enumerate(names):
        if name in names[:k]:
            raise WheelInputError(f"column {name!r} appears twice in the header", path=path,
                                  column=name, row=row)
    unknown = [name for name in names if name not in _KNOWN]
    if unknown:
        raise WheelInputError(f"unknown column(s) {', '.join(repr(n) for n in unknown)}; "
                              f"{_accepted()}", path=path, column=unknown[0], row=row)
    angles = [n for n in names if n in ANGLE_COLUMNS[1:]]
    rates = [n for n in names if n in RATE_COLUMNS[1:]]
    if angles and rates:
        raise WheelInputError(f"ambiguous: both angle columns ({', '.join(angles)}) and rate "
                              f"columns ({', '.join(rates)}); give one set, {_accepted()}",
                              path=path, column=rates[0], row=row)
    kind: Literal["angles", "rates"] = "rates" if rates else "angles"
    wanted = RATE_COLUMNS if rates else ANGLE_COLUMNS
    missing = [n for n in wanted if n not in names]
    if missing:
        which = " or ".join(", ".join(c) for c in (ANGLE_COLUMNS[1:], RATE_COLUMNS[1:])) \
            if not (angles or rates) else ", ".join(missing)
        raise WheelInputError(f"missing column(s): {which}; {_accepted()}", path=path,
                              column=missing[0], row=row)
    return kind, [names.index(n) for n in wanted]


def _numbers(path: Path, rows: list[int], cells: pd.DataFrame, names: Sequence[str],
             index: list[int]) -> np.ndarray:
    """(n, 3) finite floats of the columns ``index`` (named ``names``) of the data lines."""
    import pandas as pd  # imported when a log is read or written: it costs ~60 MB

    raw = cells.iloc[:, index].apply(lambda col: col.str.strip())
    with np.errstate(all="ignore"):
        values = raw.apply(lambda col: pd.to_numeric(col, errors="coerce")).to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        k, c = (int(i) for i in np.argwhere(bad)[0])
        cell = raw.iat[k, c]
        if cell == "":
            what = "empty cell"
        elif cell.lower() in _NAN_WORDS:
            what = f"NaN ({cell!r}) is not a valid value"
        elif np.isnan(values[k, c]):
            what = f"not a number: {cell!r}"
        else:
            what = f"not finite: {cell!r} is {float(values[k, c])!r}"
        raise WheelInputError(what, path=path, column=names[c], row=rows[k])
    return values


def load_wheel_log(path: str | Path, *, breaks: Sequence[float] = ()) -> SplineInputs:
    """Read a CSV wheel log and interpolate it (docs/wheel-driven.md, "Wheel inputs").

    Columns (names exact, surrounding spaces ignored, any order): ``t`` (s) with ``theta_6`` and
    ``theta_8`` (rad, encoder angles relative to the chassis), or ``t`` with ``omega_6`` and
    ``omega_8`` (rad/s, integrated from 0 at the first time). Lines starting with ``#`` and blank
    lines are skipped; a UTF-8 byte-order mark is accepted. Angles give
    :meth:`SplineInputs.from_angles`, rates :meth:`SplineInputs.from_rates`. The file is only read.

    Args:
        path: The CSV file.
        breaks: Optional sample times (s) where θ̈ is known to jump (see
            :meth:`SplineInputs.from_angles`); by default one C² spline through all samples.

    Returns:
        The inputs, ready for the wheel-driven mode.

    Raises:
        WheelInputError: naming the file, the column and the line: file missing, unreadable,
            empty or not CSV; missing, unknown or duplicate columns; angle and rate columns
            together; an empty, non-numeric or non-finite cell; t not strictly increasing; fewer
            than 4 samples; a sampled rate beyond :data:`MAX_WHEEL_RATE`, or an interpolated one
            (between which lines).
        InputError: ``breaks`` are not interior sample times of the file, or leave a segment of
            fewer than 4 samples (the message says which).
    """
    try:
        path = Path(path)
    except TypeError:
        raise WheelInputError(f"not a file path: {path!r}") from None
    lines = _read_lines(path)
    header_row = lines[0][0]
    values = _fast_numbers(lines)
    if values is None:  # something to name: the exact parse finds it, with its line and column
        cells = _parse(path, lines)
        header = [str(c) for c in cells.iloc[0]]
    else:
        header = next(csv.reader([lines[0][1]]))
    kind, index = _columns(path, header, header_row)
    names = RATE_COLUMNS if kind == "rates" else ANGLE_COLUMNS
    rows = [row for row, _ in lines[1:]]
    if len(rows) < MIN_SAMPLES:
        raise WheelInputError(f"{len(rows)} sample(s): at least {MIN_SAMPLES} are needed for a "
                              f"cubic spline", path=path, row=rows[-1] if rows else header_row)
    if values is not None and values.shape[1] == len(header):
        values = values[:, index]
    else:
        cells = _parse(path, lines)
        values = _numbers(path, rows, cells.iloc[1:], names, index)
    t = values[:, 0]
    wheels = values[:, 1:]
    steps = np.diff(t)
    bad = np.flatnonzero(~(steps > 0.0))
    if bad.size:
        k = int(bad[0]) + 1
        raise WheelInputError(f"t is not strictly increasing: t = {float(t[k])!r} s here, after t = "
                              f"{float(t[k - 1])!r} s on line {rows[k - 1]}", path=path, column="t",
                              row=rows[k])
    if kind == "rates":
        big = np.argwhere(np.abs(wheels) > MAX_WHEEL_RATE)
        if big.size:
            k, w = (int(i) for i in big[0])
            raise WheelInputError(f"rate {float(wheels[k, w])!r} rad/s beyond MAX_WHEEL_RATE = "
                                  f"{MAX_WHEEL_RATE:g} rad/s", path=path, column=names[1 + w],
                                  row=rows[k])
    cuts = SplineInputs._cuts(t, breaks)
    try:
        out = SplineInputs._build(t, wheels, kind, np.zeros(2), cuts)
    except InputError as exc:
        raise WheelInputError(f"{exc}", path=path) from None
    found = out.rate_excess()
    if found is not None:
        k, w, tk, rate = found
        raise WheelInputError(f"the interpolated rate reaches {rate:.6g} rad/s at t = {tk:.6g} s, "
                              f"between line {rows[k]} and line {rows[k + 1]}, beyond "
                              f"MAX_WHEEL_RATE = {MAX_WHEEL_RATE:g} rad/s", path=path,
                              column=names[1 + w], row=rows[k])
    return out


def wheel_log_text(t: Any, theta: Any) -> str:
    """The text of an angle log ``t,theta_6,theta_8`` (s, rad, rad) at full precision
    (``%.17g``: :func:`load_wheel_log` reads back the very same floats), the data checked as
    :meth:`SplineInputs.from_angles` checks them (:func:`write_wheel_log` writes it).

    Raises:
        InputError: invalid data (as :meth:`SplineInputs.from_angles`).
    """
    SplineInputs.from_angles(t, theta)
    rows = np.column_stack([np.asarray(t, dtype=float), np.asarray(theta, dtype=float)])
    return "t,theta_6,theta_8\n" + "".join(f"{a:.17g},{b:.17g},{c:.17g}\n"
                                          for a, b, c in rows.tolist())


def write_wheel_log(path: str | Path, t: Any, theta: Any) -> Path:
    """Write an angle log ``t,theta_6,theta_8`` (s, rad, rad), atomically, at full precision.

    The values are written with ``%.17g``, so :func:`load_wheel_log` reads back the very same
    floats. The data are checked as :meth:`SplineInputs.from_angles` checks them, so the file
    written is one that loads.

    Args:
        path: The CSV file (its folder is created if missing).
        t: (n,) strictly increasing times (s), n ≥ 4.
        theta: (n, 2) wheel angles (θ6, θ8) relative to the chassis (rad).

    Returns:
        ``path``.

    Raises:
        InputError: invalid data (as :meth:`SplineInputs.from_angles`).
        OutputError: the file cannot be written (nothing is left behind).
    """
    text = wheel_log_text(t, theta)
    target = Path(path)
    try:
        atomic_write_text(target, text)
    except OSError as exc:
        raise OutputError(f"cannot write the wheel log ({exc.strerror or exc})",
                          path=target) from None
    return target
