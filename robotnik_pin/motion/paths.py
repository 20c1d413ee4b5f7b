"""Planar reference paths made of lines, circular arcs and clothoids (pure geometry, no Pinocchio).

Conventions (world frame, x forward, y left):

- arc length ``s`` in metres;
- heading ``h`` in radians, measured from +x counter-clockwise, kept continuous (never wrapped);
- signed curvature ``kappa = dh/ds`` in 1/m, positive when the path turns left (counter-clockwise);
- unit tangent ``T = (cos h, sin h) = dP/ds`` and left normal ``N = (-sin h, cos h)``, so that
  ``d2P/ds2 = kappa N`` and ``d3P/ds3 = kappa' N - kappa^2 T``.

A :class:`Section` is placed in the plane by its start pose (position and heading). Clothoid
positions are evaluated in closed form with Fresnel integrals (see ``docs/paths.md``); where that
form is ill-conditioned (the vertex of the heading parabola is far from the section, or the section
barely turns) an exactly convergent Taylor series of the integrand is summed instead. Both are
accurate to a few units of round-off relative to the length, not approximations.

A :class:`CompositePath` chains sections and checks that position, heading and curvature are
continuous at every joint. :meth:`CompositePath.chain` builds one from plain specifications.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import fresnel

from robotnik_pin.exceptions import PathError
from robotnik_pin.util.validation import REAL_TYPES, check_number

__all__ = [
    "Arc",
    "Clothoid",
    "CompositePath",
    "Line",
    "PathPoint",
    "Section",
]

#: Slack tolerated outside ``[0, length]`` before refusing ``s`` (m, times ``max(1, length)``).
_S_SLACK = 1e-9

#: Largest phase excursion (rad) of the local integrand for which the Taylor series is used.
_SERIES_TURN = 1.0

#: Number of Taylor terms: with a phase excursion of at most 1 rad the tail is below 1e-18.
_SERIES_TERMS = 48

#: The Fresnel form is used while the vertex of the heading parabola lies within this many
#: evaluated lengths of the section start (its round-off grows like eps * distance to the vertex).
_FRESNEL_REACH = 16.0

#: Tolerance (1/m) used by :meth:`CompositePath.chain` to compare a spec with the running curvature.
_CHAIN_CURVATURE_TOL = 1e-9


# --------------------------------------------------------------------------------------------------
# Evaluated quantities
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PathPoint:
    """Path quantities at arc length(s) ``s``; every field is an array broadcast over ``s``.

    Attributes:
        s: Arc length along the path (m), shape ``(...)``.
        position: Position ``(x, y)`` (m), shape ``(..., 2)``.
        heading: Heading (rad), shape ``(...)``; continuous, not wrapped to ``(-pi, pi]``.
        curvature: Signed curvature ``dh/ds`` (1/m), positive to the left.
        dcurvature: ``d kappa / ds`` (1/m^2).
        ddcurvature: ``d^2 kappa / ds^2`` (1/m^3); zero for lines, arcs and clothoids.
        section: Index of the section each ``s`` falls in (int array).
    """

    s: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    dcurvature: np.ndarray
    ddcurvature: np.ndarray
    section: np.ndarray

    @property
    def tangent(self) -> np.ndarray:
        """Unit tangent ``T = (cos h, sin h) = dP/ds`` (dimensionless), shape ``(..., 2)``."""
        return np.stack([np.cos(self.heading), np.sin(self.heading)], axis=-1)

    @property
    def normal(self) -> np.ndarray:
        """Unit left normal ``N = (-sin h, cos h)``, shape ``(..., 2)``.

        ``d2P/ds2 = kappa N`` (1/m) and ``d3P/ds3 = kappa' N - kappa^2 T`` (1/m^2).
        """
        return np.stack([-np.sin(self.heading), np.cos(self.heading)], axis=-1)


# --------------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------------


def _real(
    value: Any,
    key: str,
    *,
    section: int | None = None,
    positive: bool = False,
    nonzero: bool = False,
) -> float:
    """Return ``value`` as a finite float (:func:`~robotnik_pin.util.validation.check_number`), or raise
    :class:`PathError` naming section and key."""
    return check_number(value, lambda m: PathError(m, section=section, key=key), types=REAL_TYPES,
                        positive=positive, nonzero=nonzero)


def _point(value: Any, key: str, *, section: int | None = None) -> tuple[float, float]:
    """Return ``value`` as a finite ``(x, y)`` tuple of floats, or raise :class:`PathError`."""
    try:
        items = list(value)
    except TypeError:
        raise PathError(f"must be a pair (x, y), got {value!r}", section=section, key=key) from None
    if len(items) != 2:
        raise PathError(f"must be a pair (x, y), got {value!r}", section=section, key=key)
    return (
        _real(items[0], key, section=section),
        _real(items[1], key, section=section),
    )


def _arc_lengths(s: ArrayLike, length: float, *, section: int | None = None) -> np.ndarray:
    """Convert ``s`` to a float array inside ``[0, length]`` (with a tiny slack) or raise."""
    try:
        arr = np.asarray(s, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PathError(
            f"arc length must be real numbers ({exc})", section=section, key="s"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise PathError("arc length must be finite", section=section, key="s")
    slack = _S_SLACK * max(1.0, length)
    low, high = float(np.min(arr, initial=0.0)), float(np.max(arr, initial=0.0))
    if low < -slack or high > length + slack:
        bad = low if low < -slack else high
        raise PathError(
            f"arc length {bad:.17g} m is outside [0, {length:.17g}] m", section=section, key="s"
        )
    return np.clip(arr, 0.0, length)


# --------------------------------------------------------------------------------------------------
# Local integrals  J(s) = int_0^s exp(i (k u + c u^2 / 2)) du   (complex: x + i y)
# --------------------------------------------------------------------------------------------------


def _arc_chord(k: float | np.ndarray, s: np.ndarray) -> np.ndarray:
    """``int_0^s exp(i k u) du = s sinc(k s / 2) exp(i k s / 2)``, exact for every ``k`` (0 too)."""
    half = 0.5 * k * s
    return s * np.sinc(half / np.pi) * np.exp(1j * half)


def _series_unit(big_k: np.ndarray, big_c: np.ndarray) -> np.ndarray:
    """``int_0^1 exp(i (K x + C x^2 / 2)) dx`` by its Taylor series (requires ``|K| + |C|/2 <= 1``).

    The integrand ``y = exp(i theta(x))`` obeys ``y' = i (K + C x) y``, so its Taylor coefficients
    satisfy ``a_0 = 1``, ``a_1 = i K`` and ``(m + 1) a_{m+1} = i (K a_m + C a_{m-1})``; then
    ``int_0^1 y dx = sum_m a_m / (m + 1)``. The coefficients are bounded by those of
    ``exp(|K| x + |C| x^2 / 2)``, hence the tail after 48 terms is below 1e-18.
    """
    big_k = np.asarray(big_k, dtype=float)
    big_c = np.asarray(big_c, dtype=float)
    a_prev = np.zeros(np.broadcast(big_k, big_c).shape, dtype=complex)
    a_cur = np.ones_like(a_prev)
    total = a_cur.copy()
    for m in range(_SERIES_TERMS):
        a_next = 1j * (big_k * a_cur + big_c * a_prev) / (m + 1)
        total += a_next / (m + 2)
        a_prev, a_cur = a_cur, a_next
    return total


def _series(k: np.ndarray, c: float, s: np.ndarray) -> np.ndarray:
    """``int_0^s exp(i (k u + c u^2 / 2)) du`` by the series (needs ``|k|s + |c|s^2/2 <= 1``)."""
    return s * _series_unit(k * s, c * s * s)


def _fresnel_form(k: float, c: float, s: np.ndarray) -> np.ndarray:
    """``int_0^s exp(i (k u + c u^2 / 2)) du`` in closed form with Fresnel integrals (``c != 0``).

    Completing the square, ``k u + c u^2/2 = phi + sigma (pi/2) tau(u)^2`` with
    ``sigma = sign(c)``, ``phi = -k^2 / (2 c)``, ``tau(u) = (u + k/c) sqrt(|c|/pi)``, so that
    ``J = sqrt(pi/|c|) exp(i phi) [E(tau(s)) - E(tau(0))]`` with ``E = C + i sigma S``
    (``C``, ``S``: Fresnel integrals normalised as in :func:`scipy.special.fresnel`).
    """
    sigma = 1.0 if c > 0.0 else -1.0
    scale = math.sqrt(abs(c) / math.pi)
    vertex = -k / c
    fs0, fc0 = fresnel(-vertex * scale)
    fs1, fc1 = fresnel((s - vertex) * scale)
    phase = -k * k / (2.0 * c)
    diff = (fc1 - fc0) + 1j * sigma * (fs1 - fs0)
    return math.sqrt(math.pi / abs(c)) * np.exp(1j * phase) * diff


# --------------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Section(ABC):
    """A path section placed in the plane by its start pose.

    Attributes:
        length: Arc length of the section (m), finite and positive.
        start: Start position ``(x, y)`` (m).
        heading: Start heading (rad), counter-clockwise from +x.
    """

    length: float
    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0

    kind: ClassVar[str] = "section"

    def __post_init__(self) -> None:
        """Validate and normalise the common fields (raise :class:`PathError`)."""
        object.__setattr__(self, "length", _real(self.length, "length", positive=True))
        object.__setattr__(self, "start", _point(self.start, "start"))
        object.__setattr__(self, "heading", _real(self.heading, "heading"))

    @property
    @abstractmethod
    def curvature_start(self) -> float:
        """Curvature at the start of the section (1/m)."""

    @property
    @abstractmethod
    def curvature_end(self) -> float:
        """Curvature at the end of the section (1/m)."""

    @property
    def dcurvature(self) -> float:
        """Constant rate of change of curvature ``d kappa / ds`` (1/m^2)."""
        return (self.curvature_end - self.curvature_start) / self.length

    @abstractmethod
    def _local_position(self, s: np.ndarray) -> np.ndarray:
        """``int_0^s exp(i (h(u) - h0)) du`` as complex numbers (m), ``s`` already validated."""

    def evaluate(self, s_local: ArrayLike) -> PathPoint:
        """Evaluate the section at local arc lengths.

        Args:
            s_local: Arc length(s) from the start of the section (m), in ``[0, length]``
                (values at most ``1e-9 * max(1, length)`` outside are clipped).

        Returns:
            The path quantities, broadcast over ``s_local``; ``section`` is all zeros.

        Raises:
            PathError: ``s_local`` is not finite or lies outside ``[0, length]`` (key ``"s"``).
        """
        s = _arc_lengths(s_local, self.length)
        k0 = self.curvature_start
        c = self.dcurvature
        heading = self.heading + k0 * s + 0.5 * c * s * s
        # Rotate by the start heading in real arithmetic (four products, no fused multiply-add):
        # the same bits for one arc length as for an array of them.
        rot = np.exp(1j * self.heading)
        local = self._local_position(s)
        x = rot.real * local.real - rot.imag * local.imag
        y = rot.real * local.imag + rot.imag * local.real
        position = np.stack([self.start[0] + x, self.start[1] + y], axis=-1)
        return PathPoint(
            s=s,
            position=position,
            heading=heading,
            curvature=k0 + c * s,
            dcurvature=np.full(s.shape, c),
            ddcurvature=np.zeros(s.shape),
            section=np.zeros(s.shape, dtype=int),
        )

    def end_pose(self) -> tuple[float, float, float]:
        """Pose at ``s_local = length``.

        Returns:
            ``(x, y, heading)`` in m, m, rad (heading not wrapped).
        """
        end = self.evaluate(self.length)
        return (float(end.position[0]), float(end.position[1]), float(end.heading))


@dataclass(frozen=True)
class Line(Section):
    """A straight section (``kappa = 0``)."""

    kind: ClassVar[str] = "line"

    @property
    def curvature_start(self) -> float:
        """Curvature at the start (1/m): 0."""
        return 0.0

    @property
    def curvature_end(self) -> float:
        """Curvature at the end (1/m): 0."""
        return 0.0

    @property
    def dcurvature(self) -> float:
        """``d kappa / ds`` (1/m^2): 0."""
        return 0.0

    def _local_position(self, s: np.ndarray) -> np.ndarray:
        return s + 0j


@dataclass(frozen=True)
class Arc(Section):
    """A circular arc of constant, nonzero curvature.

    Attributes:
        curvature: Signed curvature (1/m); positive turns left. Radius ``1/|curvature|``, centre at
            ``start + N / curvature``.
    """

    curvature: float = math.nan

    kind: ClassVar[str] = "arc"

    def __post_init__(self) -> None:
        """Validate the fields (raise :class:`PathError`)."""
        super().__post_init__()
        object.__setattr__(self, "curvature", _real(self.curvature, "curvature", nonzero=True))

    @property
    def curvature_start(self) -> float:
        """Curvature at the start (1/m)."""
        return self.curvature

    @property
    def curvature_end(self) -> float:
        """Curvature at the end (1/m)."""
        return self.curvature

    @property
    def dcurvature(self) -> float:
        """``d kappa / ds`` (1/m^2): 0."""
        return 0.0

    def _local_position(self, s: np.ndarray) -> np.ndarray:
        return _arc_chord(self.curvature, s)


@dataclass(frozen=True)
class Clothoid(Section):
    """A clothoid (Euler spiral): curvature linear in arc length.

    ``kappa(s) = k0 + c s`` and ``h(s) = h0 + k0 s + c s^2 / 2`` with ``c = (k1 - k0) / L``. The
    curvature may have any sign at either end (and change sign inside). ``k0 = k1`` gives an arc
    (or a line if both are 0), evaluated with the arc formula.

    Attributes:
        curvature_start: Curvature ``k0`` at ``s = 0`` (1/m).
        curvature_end: Curvature ``k1`` at ``s = L`` (1/m).
    """

    curvature_start: float = 0.0
    curvature_end: float = 0.0

    kind: ClassVar[str] = "clothoid"

    def __post_init__(self) -> None:
        """Validate the fields (raise :class:`PathError`)."""
        super().__post_init__()
        for key in ("curvature_start", "curvature_end"):
            object.__setattr__(self, key, _real(getattr(self, key), key))

    @cached_property
    def _pieces(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Uniform subdivision for the far-vertex case: piece length, start headings, integrals.

        Each piece turns by at most :data:`_SERIES_TURN` rad, so the Taylor series applies to it.
        Returns ``(step, u, cumulative)`` where ``u[j] = j * step`` and ``cumulative[j]`` is
        ``int_0^u[j] exp(i (h - h0)) du``.
        """
        k0, c, length = self.curvature_start, self.dcurvature, self.length
        k_max = max(abs(k0), abs(self.curvature_end))
        count = max(1, math.ceil((k_max * length + 0.5 * abs(c) * length**2) / _SERIES_TURN))
        step = length / count
        u = step * np.arange(count + 1)
        pieces = np.exp(1j * (k0 * u[:-1] + 0.5 * c * u[:-1] ** 2)) * _series(
            k0 + c * u[:-1], c, np.full(count, step)
        )
        cumulative = np.concatenate([[0.0 + 0.0j], np.cumsum(pieces)])
        return step, u, cumulative

    def _local_position(self, s: np.ndarray) -> np.ndarray:
        k0, c = self.curvature_start, self.dcurvature
        if c == 0.0:
            return _arc_chord(k0, s)
        out = np.empty(s.shape, dtype=complex)
        turn = abs(k0) * s + 0.5 * abs(c) * s * s
        small = turn <= _SERIES_TURN
        if np.any(small):
            out[small] = _series(np.full(np.count_nonzero(small), k0), c, s[small])
        vertex = -k0 / c
        reach = np.maximum(abs(vertex), np.abs(s - vertex))
        near = ~small & (reach <= _FRESNEL_REACH * s)
        if np.any(near):
            out[near] = _fresnel_form(k0, c, s[near])
        far = ~small & ~near
        if np.any(far):
            step, u, cumulative = self._pieces
            j = np.minimum((s[far] // step).astype(int), len(u) - 2)
            rest = s[far] - u[j]
            uj = u[j]
            out[far] = cumulative[j] + np.exp(1j * (k0 * uj + 0.5 * c * uj * uj)) * _series(
                k0 + c * uj, c, rest
            )
        return out


# --------------------------------------------------------------------------------------------------
# Composite path
# --------------------------------------------------------------------------------------------------

_SPEC_KEYS: dict[str, frozenset[str]] = {
    "line": frozenset({"kind", "length"}),
    "arc": frozenset({"kind", "length", "curvature"}),
    "clothoid": frozenset({"kind", "length", "curvature_end", "curvature_start"}),
}


class CompositePath:
    """A chain of sections, continuous in position, heading and curvature (G2).

    Joint ``j`` (``1 <= j < len(sections)``) is at ``boundaries[j]``, between sections ``j - 1`` and
    ``j``. Headings may differ there by a multiple of 2 pi: the path heading is kept continuous by
    shifting later sections by that multiple.

    Attributes:
        sections: The sections, in order.
    """

    sections: tuple[Section, ...]

    def __init__(
        self,
        sections: Sequence[Section],
        *,
        tol_position: float = 1e-9,
        tol_heading: float = 1e-9,
        tol_curvature: float = 1e-9,
    ) -> None:
        """Check and store the sections.

        Args:
            sections: At least one :class:`Section`, each starting where the previous one ends.
            tol_position: Largest accepted position jump at a joint (m).
            tol_heading: Largest accepted heading jump at a joint, modulo 2 pi (rad).
            tol_curvature: Largest accepted curvature jump at a joint (1/m).

        Raises:
            PathError: Empty chain, an item that is not a section, a bad tolerance, or a joint where
                position, heading or curvature jumps (``section`` = index of the later section,
                ``key`` = ``"position"``, ``"heading"`` or ``"curvature"``).
        """
        tols = {
            "tol_position": tol_position,
            "tol_heading": tol_heading,
            "tol_curvature": tol_curvature,
        }
        for key, value in tols.items():
            if _real(value, key) < 0.0:
                raise PathError(f"must be non-negative, got {value!r}", key=key)
        items = tuple(sections)
        if not items:
            raise PathError("a path needs at least one section", key="sections")
        for i, item in enumerate(items):
            if not isinstance(item, Section):
                raise PathError(
                    f"expected a Section, got {type(item).__name__}", section=i, key="sections"
                )
        self.sections = items
        lengths = np.array([sec.length for sec in items])
        self._boundaries = np.concatenate([[0.0], np.cumsum(lengths)])
        self._boundaries.setflags(write=False)
        self._boundaries_list = self._boundaries.tolist()
        offsets = [0.0]
        for j in range(1, len(items)):
            before, after = items[j - 1], items[j]
            x, y, h = before.end_pose()
            where = f"joint {j} (between sections {j - 1} and {j})"
            jump = math.hypot(after.start[0] - x, after.start[1] - y)
            if not jump <= float(tol_position):
                raise PathError(
                    f"{where}: position jumps by {jump:.1e} m", section=j, key="position"
                )
            turns = round((h - after.heading) / (2.0 * math.pi))
            dh = after.heading + 2.0 * math.pi * turns - h
            if not abs(dh) <= float(tol_heading):
                raise PathError(f"{where}: heading jumps by {dh:.1e} rad", section=j, key="heading")
            dk = after.curvature_start - before.curvature_end
            if not abs(dk) <= float(tol_curvature):
                raise PathError(
                    f"{where}: curvature jumps by {dk:.1e} 1/m", section=j, key="curvature"
                )
            offsets.append(offsets[-1] + 2.0 * math.pi * turns)
        self._offsets = np.array(offsets)

    @classmethod
    def chain(
        cls,
        specs: Sequence[Mapping[str, Any]],
        start: tuple[float, float] = (0.0, 0.0),
        heading: float = 0.0,
        *,
        curvature: float = 0.0,
    ) -> CompositePath:
        """Build a G2-continuous path from section specifications, each placed at the previous end.

        Specs (lengths in m, curvatures in 1/m):

        - ``{"kind": "line", "length": L}``: needs a running curvature of 0;
        - ``{"kind": "arc", "length": L, "curvature": k}``: ``k`` must equal the running curvature;
        - ``{"kind": "clothoid", "length": L, "curvature_end": k1}``: starts from the running
          curvature (an optional ``"curvature_start"`` must equal it).

        Args:
            specs: The section specifications, in order.
            start: Start position ``(x, y)`` (m).
            heading: Start heading (rad).
            curvature: Running curvature at the start (1/m); 0 unless the path starts on a curve.

        Returns:
            The composite path.

        Raises:
            PathError: Unknown kind or key, missing or invalid length, non-finite number, or a
                curvature that does not match the running curvature (with the section index and
                key).
        """
        x, y = _point(start, "start")
        h = _real(heading, "heading")
        kappa = _real(curvature, "curvature")
        if isinstance(specs, Mapping | str | bytes):
            raise PathError("specs must be a sequence of mappings", key="specs")
        sections: list[Section] = []
        for i, spec in enumerate(specs):
            if not isinstance(spec, Mapping):
                raise PathError(
                    f"spec must be a mapping, got {type(spec).__name__}", section=i, key="kind"
                )
            if "kind" not in spec:
                raise PathError("missing 'kind'", section=i, key="kind")
            kind = spec["kind"]
            if not isinstance(kind, str) or kind not in _SPEC_KEYS:
                raise PathError(
                    f"unknown kind {kind!r} (expected one of {sorted(_SPEC_KEYS)})",
                    section=i,
                    key="kind",
                )
            for key in spec:
                if key not in _SPEC_KEYS[kind]:
                    raise PathError(
                        f"unknown key {key!r} for a {kind} (allowed: {sorted(_SPEC_KEYS[kind])})",
                        section=i,
                        key=str(key),
                    )
            if "length" not in spec:
                raise PathError("missing 'length'", section=i, key="length")
            length = _real(spec["length"], "length", section=i, positive=True)
            section: Section
            if kind == "line":
                if abs(kappa) > _CHAIN_CURVATURE_TOL:
                    raise PathError(
                        f"a line needs a running curvature of 0, it is {kappa:.6g} 1/m "
                        "(insert a clothoid first)",
                        section=i,
                        key="curvature",
                    )
                section = Line(length=length, start=(x, y), heading=h)
            elif kind == "arc":
                if "curvature" not in spec:
                    raise PathError("missing 'curvature'", section=i, key="curvature")
                k = _real(spec["curvature"], "curvature", section=i, nonzero=True)
                if abs(k - kappa) > _CHAIN_CURVATURE_TOL:
                    raise PathError(
                        f"arc curvature {k:.6g} 1/m differs from the running curvature "
                        f"{kappa:.6g} 1/m (insert a clothoid first)",
                        section=i,
                        key="curvature",
                    )
                section = Arc(length=length, start=(x, y), heading=h, curvature=k)
            else:
                if "curvature_end" not in spec:
                    raise PathError("missing 'curvature_end'", section=i, key="curvature_end")
                k1 = _real(spec["curvature_end"], "curvature_end", section=i)
                if "curvature_start" in spec:
                    k0 = _real(spec["curvature_start"], "curvature_start", section=i)
                    if abs(k0 - kappa) > _CHAIN_CURVATURE_TOL:
                        raise PathError(
                            f"curvature_start {k0:.6g} 1/m differs from the running curvature "
                            f"{kappa:.6g} 1/m",
                            section=i,
                            key="curvature_start",
                        )
                section = Clothoid(
                    length=length,
                    start=(x, y),
                    heading=h,
                    curvature_start=kappa,
                    curvature_end=k1,
                )
            sections.append(section)
            x, y, h = section.end_pose()
            kappa = section.curvature_end
        if not sections:
            raise PathError("a path needs at least one section", key="specs")
        return cls(sections)

    @property
    def length(self) -> float:
        """Total arc length (m)."""
        return float(self._boundaries[-1])

    @property
    def boundaries(self) -> np.ndarray:
        """Start arc length of each section, then the total length (m), shape ``(n + 1,)``."""
        return self._boundaries

    def evaluate(self, s: ArrayLike) -> PathPoint:
        """Evaluate the path at arc lengths ``s``.

        At an exact boundary the later section is used (the path is G2, so only ``dcurvature``
        differs between the two sides).

        Args:
            s: Arc length(s) from the path start (m), in ``[0, length]`` (values at most
                ``1e-9 * max(1, length)`` outside are clipped).

        Returns:
            The path quantities, broadcast over ``s``, with the section index of each point.

        Raises:
            PathError: ``s`` is not finite or lies outside ``[0, length]`` (key ``"s"``).
        """
        arr = _arc_lengths(s, self.length)
        n = len(self.sections)
        if arr.ndim == 0:  # one point: no masks (the solvers' per-sample call)
            i = min(max(bisect.bisect_right(self._boundaries_list, float(arr)) - 1, 0), n - 1)
            sec = self.sections[i]
            point = sec.evaluate(min(max(float(arr) - self._boundaries_list[i], 0.0),
                                     sec.length))
            return PathPoint(s=arr, position=point.position,
                             heading=point.heading + self._offsets[i],
                             curvature=point.curvature, dcurvature=point.dcurvature,
                             ddcurvature=point.ddcurvature, section=np.array(i))
        flat = arr.reshape(-1)
        index = np.clip(np.searchsorted(self._boundaries, flat, side="right") - 1, 0, n - 1)
        position = np.empty((flat.size, 2))
        heading = np.empty(flat.size)
        curvature = np.empty(flat.size)
        dcurvature = np.empty(flat.size)
        for i in np.unique(index):
            mask = index == i
            sec = self.sections[i]
            local = np.clip(flat[mask] - self._boundaries[i], 0.0, sec.length)
            point = sec.evaluate(local)
            position[mask] = point.position
            heading[mask] = point.heading + self._offsets[i]
            curvature[mask] = point.curvature
            dcurvature[mask] = point.dcurvature
        shape = arr.shape
        return PathPoint(
            s=arr,
            position=position.reshape(*shape, 2),
            heading=heading.reshape(shape),
            curvature=curvature.reshape(shape),
            dcurvature=dcurvature.reshape(shape),
            ddcurvature=np.zeros(shape),
            section=index.reshape(shape),
        )

    def max_abs_curvature(self) -> float:
        """Largest ``|kappa|`` over the path (1/m); curvature is linear per section."""
        return max(max(abs(sec.curvature_start), abs(sec.curvature_end)) for sec in self.sections)

    def __len__(self) -> int:
        """Number of sections."""
        return len(self.sections)

    def __repr__(self) -> str:
        """Short description: section kinds and total length."""
        kinds = ", ".join(sec.kind for sec in self.sections)
        return f"CompositePath([{kinds}], length={self.length:.6g} m)"
