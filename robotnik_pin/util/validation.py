"""The validation rules, written once: a number, the curvature limit, a time grid.

Every loader and entry point checks its numbers with :func:`check_number` and passes its own error:
a callable that turns the message into the caller's exception, carrying the caller's context (the
parameter key and file, the scenario's section and key, the CLI option, the argument name). The
message says what is wrong and shows the value; the exception names where.

:func:`beyond_curvature_limit` is the one rule |κ| < 2/a (R_c > a/2) of the flat-ground modes, and
:func:`curvature_message` its one message; :func:`uniform_times` is the one builder of a uniform
time grid, with its two end rules (``"inclusive"``: the duration must be a whole number of steps; ``"floor"``:
the last step not after the end). The size limit of a run stays in :mod:`robotnik_pin.util.limits`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from numbers import Real
from typing import Any, Literal, Protocol, cast

import numpy as np

from robotnik_pin.exceptions import InputError
from robotnik_pin.util.limits import check_run_size

__all__ = [
    "CURVATURE_SLACK",
    "GRID_SLACK",
    "NUMBER_TYPES",
    "REAL_TYPES",
    "SCALAR_TYPES",
    "ErrorFactory",
    "Interval",
    "beyond_curvature_limit",
    "check_number",
    "curvature_message",
    "uniform_times",
]

#: What a loader of TOML or a caller of the API may give as a number: a Python int or float
#: (``bool`` is never a number here).
NUMBER_TYPES: tuple[type, ...] = (int, float)
#: Python and numpy ints and floats (the speed-profile constructors take these).
SCALAR_TYPES: tuple[type, ...] = (int, float, np.integer, np.floating)
#: Any real scalar (``numbers.Real``, numpy's included): the path constructors and the time grid.
REAL_TYPES: tuple[type, ...] = (Real, np.integer, np.floating)

#: Relative slack of the curvature limit: |κ|·a/2 ≥ 1 − 1e-12 is refused.
CURVATURE_SLACK = 1e-12
#: Relative slack of a time grid's end (s/s): the floor rule keeps a last step within 1e-9·dt of the
#: end, the inclusive rule accepts a duration within 1e-9·max(1, duration) of a multiple of dt.
GRID_SLACK = 1e-9

#: Turns a message into the caller's exception (with the caller's key, section, source, option).
ErrorFactory = Callable[[str], Exception]


class Interval(Protocol):
    """A range of accepted values: ``value in interval``; ``str(interval)`` for the message."""

    def __contains__(self, value: float) -> bool: ...


def check_number(value: Any, error: ErrorFactory, *, types: tuple[type, ...] = NUMBER_TYPES,
                 positive: bool = False, nonnegative: bool = False, nonzero: bool = False,
                 within: Interval | None = None) -> float:
    """``value`` as a finite float, or the caller's error saying what is wrong.

    The checks, in order, and their messages:

    1. a number of ``types``, not a ``bool``: "must be a number, got <type> <value>";
    2. representable as a float: "an integer of N digits is outside the range <within>" (or "is
       beyond any meaningful value" without ``within``);
    3. ``positive``: finite and > 0, "must be a positive finite number, got <value>"; otherwise
       finite: "must be finite, got <value>";
    4. ``nonnegative``: ≥ 0, "must not be negative, got <value>"; ``nonzero``: "must be nonzero";
    5. ``value in within``: "<value> is outside the range <within>".

    Args:
        value: What was given.
        error: Builds the exception from the message, e.g.
            ``lambda m: ScenarioError(m, section=2, key="length", source=path)``.
        types: Accepted types (:data:`NUMBER_TYPES`, :data:`SCALAR_TYPES` or :data:`REAL_TYPES`).
        positive: Require > 0.
        nonnegative: Require ≥ 0.
        nonzero: Require ≠ 0.
        within: Accepted range (``in`` and ``str``), e.g. a
            :class:`~robotnik_pin.robot.parameters.Range`.

    Returns:
        The value as a float (in the caller's unit).

    Raises:
        Exception: ``error(message)`` for the first check that fails.
    """
    if isinstance(value, bool) or not isinstance(value, types):
        raise error(f"must be a number, got {type(value).__name__} {value!r}")
    given = cast(Any, value)  # a real number of ``types``
    try:
        number = float(given)
    except OverflowError:  # an integer beyond the float range
        where = f"outside the range {within}" if within is not None else "beyond any meaningful value"
        raise error(f"an integer of {len(str(abs(given)))} digits is {where}") from None
    if positive and not (math.isfinite(number) and number > 0.0):
        raise error(f"must be a positive finite number, got {number!r}")
    if not math.isfinite(number):
        raise error(f"must be finite, got {number!r}")
    if nonnegative and number < 0.0:
        raise error(f"must not be negative, got {number!r}")
    if nonzero and number == 0.0:
        raise error("must be nonzero")
    if within is not None and number not in within:
        raise error(f"{number:.6g} is outside the range {within}")
    return number


def beyond_curvature_limit(curvature: float, half_track: float) -> bool:
    """Whether |κ| ≥ 2/a, i.e. R_c ≤ a/2, within :data:`CURVATURE_SLACK`.

    At |κ| = 2/a the inner wheel's path has zero radius: it would stop, and beyond it turn
    backwards, which the flat-ground modes exclude.

    Args:
        curvature: Path curvature κ of G (1/m), either sign.
        half_track: a/2 (m).
    """
    return abs(curvature) * half_track >= 1.0 - CURVATURE_SLACK


def curvature_message(curvature: float, half_track: float) -> str:
    """The one message of a curvature beyond the limit, with κ, 2/a, R_c and a/2 (1/m and m)."""
    k = abs(curvature)
    radius = f"{1.0 / k:.6g} m" if k > 0 else "∞"
    return (f"|κ| = {k:.6g} 1/m is not below 2/a = {1.0 / half_track:.6g} 1/m (curve radius "
            f"R_c = {radius} ≤ a/2 = {half_track:.6g} m): the inner wheel would stop or turn "
            "backwards")


def uniform_times(t0: float, duration: float, dt: float, *, end: Literal["inclusive", "floor"],
              error: ErrorFactory, max_configurations: int | None = None,
              size_name: str = "duration/dt") -> np.ndarray:
    """Times ``t0, t0 + dt, …`` over ``duration`` (s), under one of two end rules.

    - ``"inclusive"``: ``duration`` must be a whole number n ≥ 1 of steps (within
      :data:`GRID_SLACK`·max(1, duration)); the grid has n + 1 times and ends at t0 + n·dt.
    - ``"floor"``: the grid ends at the last multiple of dt not after the end (within
      :data:`GRID_SLACK`·dt), n = ⌊duration/dt + 1e-9⌋.

    Both compute the times as ``t0 + dt·k`` (one rounding per time, no accumulated sum). The size
    of the run is checked first, by :func:`~robotnik_pin.util.limits.check_run_size`.

    Args:
        t0: First time (s).
        duration: Length of the grid (s); the caller has checked it.
        dt: Step (s) > 0; the caller has checked it.
        end: The end rule.
        error: Builds the caller's exception when the inclusive rule fails (message only).
        max_configurations: Size limit of the run (default
            :data:`~robotnik_pin.util.limits.DEFAULT_MAX_CONFIGURATIONS`).
        size_name: What :func:`~robotnik_pin.util.limits.check_run_size` names.

    Returns:
        (N,) times (s).

    Raises:
        InputError: more configurations than the limit (named ``size_name``), or an unknown
            ``end``; ``error(message)`` for a duration that is no multiple of dt under the
            inclusive rule.
    """
    check_run_size(duration / dt + 1, max_configurations=max_configurations, name=size_name)
    if end == "inclusive":
        n = round(duration / dt)
        if n < 1 or abs(n * dt - duration) > GRID_SLACK * max(1.0, duration):
            raise error(f"duration {duration} s must be a positive multiple of dt = {dt} s")
    elif end == "floor":
        n = math.floor(duration / dt + GRID_SLACK)
    else:
        raise InputError(f"unknown end rule {end!r}; choose 'inclusive' or 'floor'", name="end")
    return t0 + dt * np.arange(n + 1)
