"""Driving modes (the paper's table) and the chassis motion they prescribe.

A driving mode = surface × trajectory × motion, coded as in the paper:

- surface ``a`` smooth flat, ``b`` smooth curved, ``c`` flat rough, ``d`` rough curved. The paper's
  surface a is horizontal or sloping; this package implements the horizontal plane only (a sloping
  plane is refused with :class:`~robotnik_pin.exceptions.ModeError`), so the descriptions here say
  "horizontal";
- trajectory ``1`` straight — ``1.1`` X = cte, ``1.2`` Y = cte, ``1.3`` bX + cY = cte — or ``2`` curve;
- motion ``1`` traction (positive acceleration), ``2`` constant velocity, ``3`` braking.

Straight codes have four fields (``a.1.2.2``), curve codes three (``a.2.2``).

:class:`PathMotion` is the kinematic closure of the flat-ground modes (docs/kinematics.md): from the
rear-wheel inputs θ6(t), θ8(t) it computes the arc length travelled s = R·(θ6 + θ8)/2, the point G(s)
of the path on the ground, and the chassis target

    p₁* = G(s) + h·R₁(e*)·e_z,   e* = (φ*, θ*, ψ*) = (heading(s), −K_pitch·s̈_f, K_bal·a_lat,f),

with every time derivative up to the second, exactly. Roll and pitch are the load-transfer response
with a lag: a_lat = ṡ²κ(s) and s̈ filtered by the C¹-compact kernel
k(σ) = (30/τ)·x²(1 − x)², x = σ/τ ∈ [0, 1] (τ = ``driving.response_time``),

    f_f(t) = ∫₀^τ f(t − σ) k(σ) dσ,   ḟ_f = ∫₀^τ f(t − σ) k'(σ) dσ,   f̈_f = ∫₀^τ f(t − σ) k''(σ) dσ,

so that roll and pitch are C² even where a_lat or s̈ jump. Before ``t0`` the history is the steady
state (the values at ``t0`` held), so steady motions keep ψ₁ = K_bal·v²·κ and θ₁ = −K_pitch·s̈
exactly. The integrals are Gauss–Legendre sums split at the inputs' breakpoints
(:meth:`WheelInputs.breakpoints`), exact for the piecewise-polynomial integrands of path-driven
inputs.

It checks the inputs against the mode: the differential-drive yaw R·(θ6 − θ8)/a must equal the path's
heading change (so θ6 = θ8 on a straight line), the acceleration must have the mode's sign, and
|κ| < 2/a (R_c > a/2).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from robotnik_pin.exceptions import InputError, ModeError, RobotnikError
from robotnik_pin.motion.paths import CompositePath, Section
from robotnik_pin.robot.parameters import RobotParameters
from robotnik_pin.terrain.planes import FlatTerrain, Terrain
from robotnik_pin.util.rotations import cross, matrix_from_angles, omega_from_rates
from robotnik_pin.util.validation import REAL_TYPES, beyond_curvature_limit, check_number, curvature_message

__all__ = [
    "CHASSIS_COORDINATES",
    "MODES",
    "PATH_PLAN",
    "SPRING_PLAN",
    "SUSPENSIONS",
    "ChassisPlan",
    "DrivingMode",
    "MotionGrid",
    "MotionSample",
    "PathMotion",
    "PolynomialInputs",
    "WheelInputs",
    "lag_response_grid",
    "mode_code",
]

_SURFACES = {
    "a": "smooth flat surface (horizontal or sloping)",
    "b": "smooth curved surface Z = F(X, Y)",
    "c": "flat rough and/or uneven surface (horizontal or sloping)",
    "d": "rough and/or irregular curved surface",
}
_LINES = {"1": "straight, X = cte", "2": "straight, Y = cte", "3": "straight, bX + cY = cte"}
_MOTIONS = {"1": "traction (positive acceleration)", "2": "constant velocity",
            "3": "braking (negative acceleration)"}
#: Modes this package solves.
IMPLEMENTED_SURFACES = ("a", "b", "c", "d")


@dataclass(frozen=True)
class DrivingMode:
    """A driving mode of the paper's table.

    Attributes:
        surface: ``a``, ``b``, ``c`` or ``d``.
        trajectory: ``1`` (straight) or ``2`` (curve).
        line: For straight modes, ``1`` (X = cte), ``2`` (Y = cte) or ``3`` (bX + cY = cte).
        motion: ``1`` traction, ``2`` constant velocity, ``3`` braking.
    """

    surface: str
    trajectory: str
    line: str | None
    motion: str

    @property
    def code(self) -> str:
        """The paper's code, e.g. ``a.1.2.2`` or ``a.2.2``."""
        if self.trajectory == "1":
            return f"{self.surface}.1.{self.line}.{self.motion}"
        return f"{self.surface}.2.{self.motion}"

    @property
    def straight(self) -> bool:
        """True for straight-line modes."""
        return self.trajectory == "1"

    @property
    def implemented(self) -> bool:
        """True when this package solves the mode."""
        return self.surface in IMPLEMENTED_SURFACES

    @property
    def description(self) -> str:
        """Human-readable description."""
        traj = _LINES[str(self.line)] if self.straight else "curve F(X, Y) = 0"
        return f"{_SURFACES[self.surface]}; {traj}; {_MOTIONS[self.motion]}"

    @classmethod
    def parse(cls, code: str) -> DrivingMode:
        """Parse a code such as ``a.1.2.2`` or ``a.2.2``.

        Raises:
            ModeError: unknown code.
        """
        parts = str(code).strip().split(".")
        ok = (len(parts) in (3, 4) and parts[0] in _SURFACES
              and ((parts[1] == "1" and len(parts) == 4 and parts[2] in _LINES
                    and parts[3] in _MOTIONS)
                   or (parts[1] == "2" and len(parts) == 3 and parts[2] in _MOTIONS)))
        if not ok:
            raise ModeError(f"unknown driving-mode code {code!r}; known codes: "
                            + ", ".join(m.code for m in MODES))
        if parts[1] == "1":
            return cls(parts[0], "1", parts[2], parts[3])
        return cls(parts[0], "2", None, parts[2])


MODES: tuple[DrivingMode, ...] = tuple(
    [DrivingMode(s, "1", ln, m) for s in _SURFACES for ln in _LINES for m in _MOTIONS]
    + [DrivingMode(s, "2", None, m) for s in _SURFACES for m in _MOTIONS]
)

_ACC_TOL = 1e-9  # m/s², |s̈| below this is "constant velocity"
_HEADING_TOL = 1e-12
#: Gauss–Legendre nodes per smooth piece of the response integrals: exact for polynomial
#: integrands up to degree 15 (path-driven a_lat·k is of degree 8 at most).
_GL_NODES = 8
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_NODES)


#: The chassis coordinates a mode may prescribe (Z-Y-X angles φ, θ, ψ).
CHASSIS_COORDINATES = ("x", "y", "z", "phi", "theta", "psi")
#: The suspension closures: the paper's imposed height, roll and pitch, or the springs.
SUSPENSIONS = ("paper", "springs")
#: What the springs closure decides.
_SPRUNG = ("z", "theta", "psi")


@dataclass(frozen=True)
class ChassisPlan:
    """What a driving mode prescribes, and so which rows the constraint set holds (DESIGN §3).

    Attributes:
        prescribed: The chassis coordinates (of :data:`CHASSIS_COORDINATES`) the mode prescribes
            as functions of time (rows ``chassis_<c>``).
        planar: ``None``, or ``"rolling"``: x, y and φ of the chassis come from the three
            velocity-level rolling rows (``rolling_speed``, ``rolling_lateral``, ``rolling_yaw``),
            integrated on the manifold.
        drivers: ``"ground"``: the rear wheels' Z-X-Y spin angles θ_w (the paper's DOF, rows
            ``driver_6``, ``driver_8``); ``"encoder"``: their rotations relative to the chassis
            (rows ``encoder_6``, ``encoder_8``).
        suspension: ``"paper"``: what the plan does not prescribe comes from rows of the
            kinematics; ``"springs"``: z, θ and ψ of the chassis (and the rockers) come from the
            quasi-static equilibrium on the contacts and the springs (docs/suspension.md).
        free_front: ``None``: the front wheels turn with the rear wheel of their side (rows
            ``rolling_7``, ``rolling_9``: ideal rolling, or the ``awd`` drive's pairs);
            ``(θ₆⁰, θ₈⁰, φ⁰)``, the start's rear angles and yaw: the free front wheels of a
            ``rear`` drive under a slip map roll at their own ground speed (rows ``free_7``,
            ``free_9``, :class:`~robotnik_pin.core.wheel_rows.FreeFrontConstraint`;
            docs/slip.md, "Drive configurations").
    """

    prescribed: tuple[str, ...]
    planar: str | None
    drivers: str
    suspension: str = "paper"
    free_front: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        unknown = [c for c in self.prescribed if c not in CHASSIS_COORDINATES]
        if unknown:
            raise ModeError(f"unknown chassis coordinate(s) {unknown}; known: "
                            f"{', '.join(CHASSIS_COORDINATES)}")
        if self.planar not in (None, "rolling"):
            raise ModeError(f"planar must be None or 'rolling', got {self.planar!r}")
        if self.drivers not in ("ground", "encoder"):
            raise ModeError(f"drivers must be 'ground' or 'encoder', got {self.drivers!r}")
        free = [c for c in CHASSIS_COORDINATES if c not in self.prescribed]
        if self.suspension not in SUSPENSIONS:
            raise ModeError(f"suspension must be one of {', '.join(SUSPENSIONS)}, got "
                            f"{self.suspension!r}")
        sprung = [c for c in free if c in _SPRUNG]
        if self.suspension == "springs" and sorted(sprung) != sorted(_SPRUNG):
            raise ModeError("the springs decide exactly z, theta and psi; the plan prescribes "
                            f"{', '.join(self.prescribed)}")
        if self.suspension == "springs":
            free = [c for c in free if c not in _SPRUNG]
        if self.planar == "rolling" and sorted(free) != sorted(("x", "y", "phi")):
            raise ModeError("the rolling rows decide exactly x, y and phi; the plan prescribes "
                            f"{', '.join(self.prescribed) or 'nothing'}")
        if self.planar is None and free:
            raise ModeError(f"nothing decides {', '.join(free)}: prescribe them or use rolling")
        if self.free_front is not None and self.planar is None:
            raise ModeError("free front wheels are for the wheel-driven mode (a rear drive under "
                            "a slip map)")


#: The path-driven modes of the paper: the whole chassis pose from the path, the paper's DOF.
PATH_PLAN = ChassisPlan(prescribed=CHASSIS_COORDINATES, planar=None, drivers="ground")
#: The path-driven modes with the springs closure: x, y and φ from the path, z, θ and ψ from the
#: equilibrium on the contacts and the springs (any terrain).
SPRING_PLAN = ChassisPlan(prescribed=("x", "y", "phi"), planar=None, drivers="ground",
                          suspension="springs")


def mode_code(straight: bool, heading: float, acceleration: float, surface: str = "a") -> str:
    """The code of the mode for a path section and a longitudinal acceleration."""
    motion = "1" if acceleration > _ACC_TOL else "3" if acceleration < -_ACC_TOL else "2"
    if not straight:
        return f"{surface}.2.{motion}"
    if abs(math.sin(heading)) < _HEADING_TOL:
        line = "2"
    elif abs(math.cos(heading)) < _HEADING_TOL:
        line = "1"
    else:
        line = "3"
    return f"{surface}.1.{line}.{motion}"


class WheelInputs(ABC):
    """Prescribed rear-wheel angles θ6(t), θ8(t) (rad) and their derivatives."""

    @abstractmethod
    def derivatives(self, t: float) -> np.ndarray:
        """(5, 2): row k is the k-th time derivative of (θ6, θ8), k = 0..4."""

    def derivatives_at(self, times: np.ndarray) -> np.ndarray:
        """Derivatives at many times: (n, 5, 2), ``[j, k]`` the k-th derivative at ``times[j]``.

        Subclasses should override this with a vectorised version (it is evaluated at the
        quadrature nodes of the roll/pitch response at every sample).
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        if times.size == 0:
            return np.zeros((0, 5, 2))
        return np.stack([self.derivatives(float(t)) for t in times])

    def breakpoints(self) -> np.ndarray:
        """Sorted times (s) where the inputs' second derivatives may jump (section joints).

        Between consecutive breakpoints the inputs must be smooth; the roll/pitch quadrature is
        split there. Smooth inputs (e.g. polynomials) have none.
        """
        return np.empty(0)


class PolynomialInputs(WheelInputs):
    """θ6(t), θ8(t) as polynomials in t, coefficients in ascending powers.

    Example: case B, ``PolynomialInputs([0, 0, 0.14], [0, 0, 0.14])`` for θ = 0.14·t².
    """

    def __init__(self, theta6: list[float], theta8: list[float]) -> None:
        polys = []
        for name, given in (("theta6", theta6), ("theta8", theta8)):
            arr = np.asarray(given, dtype=float)
            if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
                raise InputError(f"coefficients must be a non-empty list of finite numbers, "
                                 f"got {given!r}", name=name)
            polys.append(np.polynomial.Polynomial(arr))
        derivs = [[p.deriv(k).coef for p in polys] for k in range(5)]
        m = max(c.size for row in derivs for c in row)
        # (m, 5, 2): coefficient of t**j of the k-th derivative of (θ6, θ8), evaluated by Horner.
        self._coef = np.zeros((m, 5, 2))
        for k, row in enumerate(derivs):
            for w, c in enumerate(row):
                self._coef[: c.size, k, w] = c

    def derivatives(self, t: float) -> np.ndarray:
        """Derivatives 0..4 of (θ6, θ8) at t."""
        out = self._coef[-1].copy()
        for c in self._coef[-2::-1]:
            out = out * t + c
        return out

    def derivatives_at(self, times: np.ndarray) -> np.ndarray:
        """Derivatives 0..4 of (θ6, θ8) at many times, (n, 5, 2)."""
        t = np.asarray(times, dtype=float).reshape(-1, 1, 1)
        out = np.broadcast_to(self._coef[-1], (t.shape[0], 5, 2)).copy()
        for c in self._coef[-2::-1]:
            out = out * t + c
        return out


@dataclass(frozen=True)
class MotionSample:
    """Everything the constraints need at one instant.

    Attributes:
        t: Time (s).
        mode: Code of the driving mode at t, e.g. ``a.2.2``.
        section: Index of the path section.
        s: Arc length travelled by G (m); ``s_derivs`` holds (s, ṡ, s̈, s⃛, s⁗).
        curvature: Path curvature at s (1/m).
        wheel_angles, wheel_rates, wheel_accelerations: (θ6, θ8) and derivatives.
        position, velocity, acceleration: Chassis CM target p₁* and derivatives (3,), world.
        euler, euler_rate, euler_acceleration: Target (φ*, θ*, ψ*) Z-Y-X and derivatives.
        felt_acceleration: (3, 2) the accelerations the suspension feels, lag-filtered over the
            response time (:func:`lag_response_grid`): row j the j-th time derivative of
            (a_lat, a_lon) in the heading's frame (m/s², …); the paper's roll and pitch law and
            the springs closure's inertia loads (docs/suspension.md) read them.
        heading: (3,) (φ, φ̇, φ̈) of the heading the felt accelerations are expressed in (rad,
            rad/s, rad/s²): the path's heading, or the wheel-driven mode's yaw of the rear
            wheels' differential drive (a function of time, where the chassis' own yaw is
            integrated).
        felt_yaw_rate: (3,) the yaw rate lag-filtered like the accelerations, and its first two
            time derivatives (rad/s, …): the springs closure's friction law reads the treads'
            slip from it (docs/dynamics.md §4).
    """

    t: float
    mode: str
    section: int
    s_derivs: np.ndarray
    curvature: float
    wheel_angles: np.ndarray
    wheel_rates: np.ndarray
    wheel_accelerations: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    euler: np.ndarray
    euler_rate: np.ndarray
    euler_acceleration: np.ndarray
    felt_acceleration: np.ndarray
    heading: np.ndarray
    felt_yaw_rate: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def s(self) -> float:
        """Arc length (m)."""
        return float(self.s_derivs[0])

    @property
    def speed(self) -> float:
        """ṡ (m/s)."""
        return float(self.s_derivs[1])


@dataclass(frozen=True)
class MotionGrid:
    """:class:`MotionSample` fields on a time grid, with a leading time axis (n rows).

    Made by :meth:`PathMotion.sample_grid`; row k equals ``PathMotion.sample(t[k])`` bit for bit.
    Only the rows that the per-time sample accepts are here: ``valid`` ≤ ``len(times)`` rows
    (the grid stops before the first time that :meth:`PathMotion.sample` might refuse, which then
    raises the error from the per-time call).

    Attributes:
        t: (n,) times (s).
        mode: (n,) mode codes (object array of str).
        section: (n,) path-section indices.
        s_derivs: (n, 5) (s, ṡ, s̈, s⃛, s⁗) of G (m, m/s, …).
        curvature: (n,) path curvature (1/m).
        wheel_angles, wheel_rates, wheel_accelerations: (n, 2) (θ6, θ8) and derivatives.
        position, velocity, acceleration: (n, 3) chassis CM target and derivatives, world.
        euler, euler_rate, euler_acceleration: (n, 3) target Z-Y-X angles and derivatives.
        felt_acceleration: (n, 3, 2) the filtered accelerations and derivatives (MotionSample).
        heading: (n, 3) (φ, φ̇, φ̈) of the felt accelerations' heading.
        felt_yaw_rate: (n, 3) the filtered yaw rate and its derivatives (MotionSample).
    """

    t: np.ndarray
    mode: np.ndarray
    section: np.ndarray
    s_derivs: np.ndarray
    curvature: np.ndarray
    wheel_angles: np.ndarray
    wheel_rates: np.ndarray
    wheel_accelerations: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    euler: np.ndarray
    euler_rate: np.ndarray
    euler_acceleration: np.ndarray
    felt_acceleration: np.ndarray
    heading: np.ndarray
    felt_yaw_rate: np.ndarray | None = None

    @property
    def valid(self) -> int:
        """Number of rows (times from the start of the grid that were sampled)."""
        return int(self.t.size)

    def row(self, k: int) -> MotionSample:
        """Row ``k`` as a :class:`MotionSample` (its arrays are views of the grid's)."""
        return MotionSample(
            t=float(self.t[k]), mode=self.mode[k], section=int(self.section[k]),
            s_derivs=self.s_derivs[k], curvature=float(self.curvature[k]),
            wheel_angles=self.wheel_angles[k], wheel_rates=self.wheel_rates[k],
            wheel_accelerations=self.wheel_accelerations[k], position=self.position[k],
            velocity=self.velocity[k], acceleration=self.acceleration[k], euler=self.euler[k],
            euler_rate=self.euler_rate[k], euler_acceleration=self.euler_acceleration[k],
            felt_acceleration=self.felt_acceleration[k], heading=self.heading[k],
            felt_yaw_rate=(np.zeros(3) if self.felt_yaw_rate is None
                           else self.felt_yaw_rate[k]))


def _math_map(fn, x: np.ndarray) -> np.ndarray:
    """``fn`` (a ``math`` function) element by element: the per-time code's scalar libm values."""
    return np.array([fn(v) for v in x.tolist()], dtype=float).reshape(x.shape)


def lag_response_grid(times: np.ndarray, t0: float, tau: float, breaks: np.ndarray,
                      history: np.ndarray,
                      accelerations: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The load-transfer response (module docstring) of a few signals at many times (the
    accelerations; the springs closure's friction law also reads the filtered yaw rate).

    f_f(t) = ∫₀^τ f(t − σ)·k(σ) dσ and its first two time derivatives (∫ f·k', ∫ f·k''), with
    the kernel k(σ) = (30/τ)·x²(1 − x)², x = σ/τ; before ``t0`` the history is ``history`` (the
    values at t0 held). Gauss–Legendre sums on every smooth piece of the window [t − τ, t] between
    ``breaks``: exact when f is a polynomial of degree ≤ 11 on each piece. Times are grouped by
    the number of pieces of their window, so that each group's quadrature has the shapes of the
    per-time evaluation (:meth:`PathMotion.response`).

    Args:
        times: (n,) times (s).
        t0: Start of the motion (s).
        tau: Kernel width τ (s).
        breaks: Sorted times after t0 where f may jump or stops being one polynomial (s).
        history: (w,) the signals held before t0.
        accelerations: f: times (m, p) → (m, p, w), the signals (m/s², rad/s).

    Returns:
        (n, 3, w): [:, j] the j-th time derivative of the filtered signals.
    """
    hist = history
    br = breaks
    width = int(np.asarray(hist).size)
    out = np.zeros((times.size, 3, width))
    steady = times <= t0
    out[steady, 0] = hist
    moving = np.nonzero(~steady)[0]
    if moving.size == 0:
        return out
    t_all = times[moving]
    lo_all = np.maximum(t_all - tau, t0)
    first = np.searchsorted(br, lo_all, side="right")
    pieces = np.searchsorted(br, t_all, side="left") - first + 1
    for n_pieces in np.unique(pieces):
        sel = np.nonzero(pieces == n_pieces)[0]
        t, m = t_all[sel], sel.size
        edges = np.empty((m, int(n_pieces) + 1))
        edges[:, 0] = lo_all[sel]
        edges[:, 1:-1] = br[first[sel, None] + np.arange(int(n_pieces) - 1)]
        edges[:, -1] = t
        mid = 0.5 * (edges[:, 1:] + edges[:, :-1])
        half = 0.5 * (edges[:, 1:] - edges[:, :-1])
        nodes = (mid[:, :, None] + half[:, :, None] * _GL_X).reshape(m, -1)
        u = np.concatenate([nodes, t[:, None]], axis=1)
        w = (half[:, :, None] * _GL_W).reshape(m, -1)
        x = (t[:, None] - u[:, :-1]) / tau
        xm = 1.0 - x
        kern = np.stack([
            (30.0 / tau) * x * x * xm * xm,
            (60.0 / tau**2) * x * xm * (1.0 - 2.0 * x),
            (60.0 / tau**3) * (1.0 - 6.0 * x + 6.0 * x * x),
        ], axis=1) * w[:, None, :]
        f = accelerations(u)
        ref = f[:, -1]
        o = np.zeros((m, 3, width))
        o[:, 0] = ref
        o += kern @ (f[:, :-1] - ref[:, None, :])
        x_h = (t - t0) / tau
        near = np.nonzero(x_h < 1.0)[0]
        if near.size:  # the history f(t0) fills σ ∈ [t − t0, τ]
            xh = x_h[near]
            xm_h = 1.0 - xh
            tail = np.stack([
                1.0 - _math_map(lambda z: z**3, xh) * (10.0 - 15.0 * xh + 6.0 * xh * xh),
                -(30.0 / tau) * xh * xh * xm_h * xm_h,
                -(60.0 / tau**2) * xh * xm_h * (1.0 - 2.0 * xh),
            ], axis=1)
            o[near] += tail[:, :, None] * (hist - ref[near])[:, None, :]
        out[moving[sel]] = o
    return out


class PathMotion:
    """Flat-ground driving along a path, closed by the driving modes (see module docstring).

    Args:
        params: Robot parameters (R, a, h, K_bal, K_pitch, response time τ).
        path: A path section or a composite path, starting where G is at t = ``t0``.
        inputs: Rear-wheel angles; their :meth:`WheelInputs.breakpoints` split the roll/pitch
            quadrature (path-driven inputs: :class:`robotnik_pin.motion.profiles.PathInputs`).
        terrain: The ground (default flat horizontal ground at z = 0).
        mode: Optional declared mode code; every sample must then be in this mode.
        t0: Time at which G is at the start of the path.
        suspension: ``"paper"`` (the chassis' height, roll and pitch imposed: flat horizontal
            ground only) or ``"springs"`` (z, θ, ψ from the equilibrium on the contacts and the
            springs, docs/suspension.md); default ``"paper"`` on flat horizontal ground, else
            ``"springs"``.

    Raises:
        ModeError: unknown or unimplemented mode, R_c ≤ a/2, inputs contradicting the mode, the
            paper's closure on a terrain other than flat horizontal ground.
    """

    def __init__(self, params: RobotParameters, path: Section | CompositePath,
                 inputs: WheelInputs,
                 terrain: Terrain | None = None, mode: str | None = None,
                 t0: float = 0.0, suspension: str | None = None) -> None:
        self.params = params
        self.path = path if isinstance(path, CompositePath) else CompositePath([path])
        path = self.path
        self.inputs = inputs
        ground = terrain if terrain is not None else FlatTerrain()
        flat = isinstance(ground, FlatTerrain)
        closure = suspension if suspension is not None else ("paper" if flat else "springs")
        if closure not in SUSPENSIONS:
            raise ModeError(f"suspension must be one of {', '.join(SUSPENSIONS)}, got "
                            f"{closure!r}")
        if closure == "paper" and not flat:
            raise ModeError("the paper's closure (imposed height, roll and pitch) is for flat "
                            "horizontal ground; use suspension = 'springs' on this terrain")
        self.terrain: Terrain = ground
        self.suspension = closure
        #: What the mode prescribes: the whole chassis pose (the paper's closure), or x, y and φ
        #: (the springs closure).
        self.plan = PATH_PLAN if closure == "paper" else SPRING_PLAN
        #: The ground height of the paper closure's z target (flat ground); the springs closure
        #: does not read the z target.
        self._zg = ground.ground_height if isinstance(ground, FlatTerrain) else 0.0
        #: The surface letter of the mode codes (a: planes; b, c, d: docs/terrain.md).
        self._surface = getattr(ground, "paper_surface", "a")
        self._mode = mode
        self.declared = DrivingMode.parse(mode) if mode is not None else None
        if self.declared is not None and not self.declared.implemented:
            raise ModeError(f"surface '{self.declared.surface}' "
                            f"({_SURFACES[self.declared.surface]}) is not implemented",
                            mode=self.declared.code)
        kmax = float(path.max_abs_curvature())
        if beyond_curvature_limit(kmax, params.half_track):
            raise ModeError(curvature_message(kmax, params.half_track),
                            mode=self.declared.code if self.declared else None)
        self.t0 = check_number(t0, lambda m: InputError(m, name="t0"), types=REAL_TYPES)
        d0 = inputs.derivatives(self.t0)
        self._check_finite(d0, self.t0)
        R = params.wheel_radius
        self._s_offset = R * (d0[0, 0] + d0[0, 1]) / 2
        self._yaw_offset = R * (d0[0, 0] - d0[0, 1]) / params.track
        p0 = path.evaluate(0.0)
        self._h0 = float(p0.heading)
        # Load-transfer response (roll and pitch with a lag): kernel width, breakpoints after t0,
        # per-section curvature data for the vectorised κ(s), and the steady history before t0.
        self._tau = float(params.response_time)
        bps = np.sort(np.asarray(inputs.breakpoints(), dtype=float).reshape(-1))
        if not np.all(np.isfinite(bps)):
            raise InputError("breakpoints must be finite times", name="inputs")
        self._breaks = bps[bps > self.t0]
        self._sec_start = np.asarray(path.boundaries, dtype=float)
        self._sec_k0 = np.array([sec.curvature_start for sec in path.sections])
        self._sec_dk = np.array([sec.dcurvature for sec in path.sections])
        self._sec_len = np.array([sec.length for sec in path.sections])
        v0 = R * (d0[1, 0] + d0[1, 1]) / 2
        acc0 = R * (d0[2, 0] + d0[2, 1]) / 2
        self._history = np.array([v0 * v0 * float(p0.curvature), acc0, v0 * float(p0.curvature)])

    def _curvature(self, s: np.ndarray) -> np.ndarray:
        """κ(s) (1/m), vectorised; every section's curvature is linear in its arc length."""
        s = np.clip(s, 0.0, self.path.length)
        idx = np.clip(np.searchsorted(self._sec_start, s, side="right") - 1, 0,
                      self._sec_k0.size - 1)
        local = np.clip(s - self._sec_start[idx], 0.0, self._sec_len[idx])
        return self._sec_k0[idx] + self._sec_dk[idx] * local

    def response(self, t: float) -> np.ndarray:
        """The filtered lateral and longitudinal accelerations and their rates at ``t``.

        Returns:
            (3, 3): rows (value, first, second time derivative); columns a_lat,f = (ṡ²κ)_f (m/s²),
            s̈_f (m/s²) and the yaw rate (ṡκ)_f (rad/s). Roll ψ* = K_bal·[0, 0], pitch
            θ* = −K_pitch·[0, 1], likewise the rates.
        """
        tau = self._tau
        hist = self._history
        out = np.zeros((3, 3))
        if t <= self.t0:  # the whole window lies in the steady history
            out[0] = hist
            return out
        # Integrate f − f(t) and add f(t)·(∫k, ∫k', ∫k'') = f(t)·(1, 0, 0): wherever f is
        # constant over the window (steady motion, a long section) the result has no round-off.
        lo = max(t - tau, self.t0)
        br = self._breaks
        inner = br[np.searchsorted(br, lo, side="right"):np.searchsorted(br, t, side="left")]
        edges = np.concatenate(([lo], inner, [t]))
        mid = 0.5 * (edges[1:] + edges[:-1])
        half = 0.5 * (edges[1:] - edges[:-1])
        u = np.append((mid[:, None] + half[:, None] * _GL_X).reshape(-1), t)
        w = (half[:, None] * _GL_W).reshape(-1)
        x = (t - u[:-1]) / tau
        xm = 1.0 - x
        kern = np.stack([
            (30.0 / tau) * x * x * xm * xm,
            (60.0 / tau**2) * x * xm * (1.0 - 2.0 * x),
            (60.0 / tau**3) * (1.0 - 6.0 * x + 6.0 * x * x),
        ]) * w
        D = self.inputs.derivatives_at(u)
        R = self.params.wheel_radius
        s = R * (D[:, 0, 0] + D[:, 0, 1]) / 2 - self._s_offset
        v = R * (D[:, 1, 0] + D[:, 1, 1]) / 2
        acc = R * (D[:, 2, 0] + D[:, 2, 1]) / 2
        kap = self._curvature(s)
        f = np.stack([v * v * kap, acc, v * kap], axis=1)
        ref = f[-1]
        out[0] = ref
        out += kern @ (f[:-1] - ref)
        x_h = (t - self.t0) / tau
        if x_h < 1.0:  # the history f(t0) fills σ ∈ [t − t0, τ]
            xm_h = 1.0 - x_h
            tail = np.array([
                1.0 - x_h**3 * (10.0 - 15.0 * x_h + 6.0 * x_h * x_h),  # ∫ k  = 1 − K(x_h)
                -(30.0 / tau) * x_h * x_h * xm_h * xm_h,                # ∫ k' = −k(σ_h)
                -(60.0 / tau**2) * x_h * xm_h * (1.0 - 2.0 * x_h),      # ∫ k'' = −k'(σ_h)
            ])
            out += tail[:, None] * (hist - ref)[None, :]
        return out

    @staticmethod
    def _check_finite(d: np.ndarray, t: float) -> None:
        if not np.all(np.isfinite(d)):
            raise InputError(f"wheel inputs are not finite at t = {t:.6g} s: {d[0]}",
                             name="theta6/theta8")

    def sample(self, t: float) -> MotionSample:
        """Targets and checks at time ``t``.

        Raises:
            InputError: non-finite input or time.
            ModeError: inputs contradict the mode, or drive off the path.
        """
        if not math.isfinite(t):
            raise InputError(f"must be finite, got {t}", name="t")
        p = self.params
        R, a, h = p.wheel_radius, p.track, p.cm_height
        D = self.inputs.derivatives(t)
        self._check_finite(D, t)
        sd = R * (D[:, 0] + D[:, 1]) / 2
        sd[0] -= self._s_offset
        s, v, acc = sd[0], sd[1], sd[2]
        length = float(self.path.length)
        if s < -1e-9 or s > length + 1e-9:
            raise ModeError(f"the wheel inputs drive G to s = {s:.6g} m, outside the path "
                            f"[0, {length:.6g}] m", time=t)
        P = self.path.evaluate(min(max(s, 0.0), length))
        sec = int(np.asarray(P.section))
        kind = self._kind(sec)
        kappa = float(P.curvature)
        dk = float(P.dcurvature)
        heading = float(P.heading)
        T = np.asarray(P.tangent, float)
        N = np.asarray(P.normal, float)
        code = mode_code(kind == "line", heading, acc, self._surface)
        if self.declared is not None and code != self.declared.code:
            raise ModeError(self._mismatch(code, D, acc), mode=self.declared.code, time=t)
        # Differential-drive consistency: yaw from the wheels equals the path's heading change.
        yaw_w = R * (D[0, 0] - D[0, 1]) / a - self._yaw_offset
        rate_w = R * (D[1, 0] - D[1, 1]) / a
        tol = 1e-9 * (1.0 + abs(heading - self._h0))
        if abs(yaw_w - (heading - self._h0)) > tol or abs(rate_w - kappa * v) > 1e-9 * (
                1.0 + abs(kappa * v)):
            what = ("θ6 ≠ θ8 in a straight mode" if kind == "line" else
                    "the wheel inputs do not turn with the path's curvature")
            raise ModeError(
                f"{what}: R·(θ6 − θ8)/a = {yaw_w:.9g} rad (rate {rate_w:.9g} rad/s) but the "
                f"path turns by {heading - self._h0:.9g} rad (rate {kappa * v:.9g} rad/s); "
                f"θ6 = {D[0, 0]:.9g}, θ8 = {D[0, 1]:.9g} rad",
                mode=self.declared.code if self.declared else code, time=t)

        kb, kp = p.roll_gain, p.pitch_gain
        f = self.response(float(t))
        e = np.array([heading, -kp * f[0, 1], kb * f[0, 0]])
        ed = np.array([kappa * v, -kp * f[1, 1], kb * f[1, 0]])
        edd = np.array([dk * v * v + kappa * acc, -kp * f[2, 1], kb * f[2, 0]])
        zg = self._zg
        G = np.array([P.position[0], P.position[1], zg], dtype=float)
        Gd = np.array([T[0], T[1], 0.0]) * v
        Gdd = np.array([T[0], T[1], 0.0]) * acc + np.array([N[0], N[1], 0.0]) * kappa * v * v
        c = matrix_from_angles(e, "zyx")[:, 2]
        w, al = omega_from_rates(e, ed, edd, "zyx")
        al = cast(np.ndarray, al)  # not None: edd was given
        cd = cross(w, c)
        cdd = cross(al, c) + cross(w, cd)
        return MotionSample(
            t=float(t), mode=code, section=sec, s_derivs=np.array(sd), curvature=kappa,
            wheel_angles=D[0].copy(), wheel_rates=D[1].copy(), wheel_accelerations=D[2].copy(),
            position=G + h * c, velocity=Gd + h * cd, acceleration=Gdd + h * cdd,
            euler=e, euler_rate=ed, euler_acceleration=edd, felt_acceleration=f[:, :2].copy(),
            heading=np.array([e[0], ed[0], edd[0]]), felt_yaw_rate=f[:, 2].copy(),
        )

    def _response_grid(self, times: np.ndarray) -> np.ndarray:
        """:meth:`response` at many times, (n, 3, 2), row k bit for bit ``response(times[k])``
        (:func:`lag_response_grid` with this motion's a_lat = ṡ²κ(s) and s̈)."""
        R = self.params.wheel_radius

        def accelerations(u: np.ndarray) -> np.ndarray:
            D = self.inputs.derivatives_at(u.reshape(-1)).reshape(*u.shape, 5, 2)
            s = R * (D[..., 0, 0] + D[..., 0, 1]) / 2 - self._s_offset
            v = R * (D[..., 1, 0] + D[..., 1, 1]) / 2
            acc = R * (D[..., 2, 0] + D[..., 2, 1]) / 2
            kap = self._curvature(s)
            return np.stack([v * v * kap, acc, v * kap], axis=-1)

        return lag_response_grid(times, self.t0, self._tau, self._breaks, self._history,
                                 accelerations)

    def sample_grid(self, times: np.ndarray) -> MotionGrid:
        """:meth:`sample` at every time of ``times``, vectorised: row k equals ``sample(times[k])``
        bit for bit.

        The grid stops before the first time that :meth:`sample` might refuse (non-finite time or
        input, G off the path, a mode mismatch, inputs that do not turn with the path; also any
        error of the batched input evaluation): call :meth:`sample` there for its error.

        Args:
            times: (n,) times (s).
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        n = times.size
        p = self.params
        R, a, h = p.wheel_radius, p.track, p.cm_height
        length = float(self.path.length)
        finite = np.isfinite(times)
        n = int(np.argmin(finite)) if not finite.all() else n
        try:
            D = self.inputs.derivatives_at(times[:n]).reshape(n, 5, 2)
        except RobotnikError:
            n = 0
            D = np.zeros((0, 5, 2))
        sd = R * (D[:, :, 0] + D[:, :, 1]) / 2
        sd[:, 0] -= self._s_offset
        ok = np.all(np.isfinite(D), axis=(1, 2)) & (sd[:, 0] >= -1e-9) & (sd[:, 0] <= length + 1e-9)
        n = int(np.argmin(ok)) if not ok.all() else n
        times, D, sd = times[:n], D[:n], sd[:n]
        s, v, acc = sd[:, 0], sd[:, 1], sd[:, 2]
        P = self.path.evaluate(np.minimum(np.maximum(s, 0.0), length))
        sec = np.asarray(P.section, dtype=int).reshape(n)
        kappa = np.asarray(P.curvature, dtype=float).reshape(n)
        dk = np.asarray(P.dcurvature, dtype=float).reshape(n)
        heading = np.asarray(P.heading, dtype=float).reshape(n)
        T = np.asarray(P.tangent, float).reshape(n, 2)
        N = np.asarray(P.normal, float).reshape(n, 2)
        line = [self._kind(i) == "line" for i in sec.tolist()]
        codes = np.array([mode_code(ln, hd, ac, self._surface) for ln, hd, ac in
                          zip(line, heading.tolist(), acc.tolist(), strict=True)], dtype=object)
        yaw_w = R * (D[:, 0, 0] - D[:, 0, 1]) / a - self._yaw_offset
        rate_w = R * (D[:, 1, 0] - D[:, 1, 1]) / a
        tol = 1e-9 * (1.0 + np.abs(heading - self._h0))
        ok = ((np.abs(yaw_w - (heading - self._h0)) <= tol)
              & (np.abs(rate_w - kappa * v) <= 1e-9 * (1.0 + np.abs(kappa * v))))
        if self.declared is not None:
            ok &= codes == self.declared.code
        if not ok.all():
            n = int(np.argmin(ok))
        rows = slice(0, n)
        times, D, sd, s, v, acc = times[rows], D[rows], sd[rows], s[rows], v[rows], acc[rows]
        sec, kappa, dk, heading, T, N, codes = (sec[rows], kappa[rows], dk[rows], heading[rows],
                                                T[rows], N[rows], codes[rows])
        P_pos = np.asarray(P.position, float).reshape(-1, 2)[rows]

        kb, kp = p.roll_gain, p.pitch_gain
        f = self._response_grid(times)
        e = np.stack([heading, -kp * f[:, 0, 1], kb * f[:, 0, 0]], axis=1)
        ed = np.stack([kappa * v, -kp * f[:, 1, 1], kb * f[:, 1, 0]], axis=1)
        edd = np.stack([dk * v * v + kappa * acc, -kp * f[:, 2, 1], kb * f[:, 2, 0]], axis=1)
        zg = self._zg
        zero = np.zeros(n)
        G = np.stack([P_pos[:, 0], P_pos[:, 1], np.full(n, float(zg))], axis=1)
        Tz = np.stack([T[:, 0], T[:, 1], zero], axis=1)
        Nz = np.stack([N[:, 0], N[:, 1], zero], axis=1)
        Gd = Tz * v[:, None]
        Gdd = Tz * acc[:, None] + Nz * kappa[:, None] * v[:, None] * v[:, None]
        # The chassis z axis, ω and α as matrix_from_angles / omega_from_rates on one time
        # (Z-Y-X; scalar libm trigonometry, the same products, the same 3×3 BLAS calls).
        cf, sf = _math_map(math.cos, e[:, 0]), _math_map(math.sin, e[:, 0])
        ct, st = _math_map(math.cos, e[:, 1]), _math_map(math.sin, e[:, 1])
        cp, sp = _math_map(math.cos, e[:, 2]), _math_map(math.sin, e[:, 2])
        c = np.stack([cf * st * cp + sf * sp, sf * st * cp - cf * sp, ct * cp], axis=1)
        E = np.zeros((n, 3, 3))
        E[:, 0, 1], E[:, 0, 2] = -sf, cf * ct
        E[:, 1, 1], E[:, 1, 2] = cf, sf * ct
        E[:, 2, 0], E[:, 2, 2] = 1.0, -st
        w = (E @ ed[:, :, None])[:, :, 0]
        f1, t1, p1 = ed[:, 0], ed[:, 1], ed[:, 2]
        Edot_ed = np.stack([
            -t1 * cf * f1 + p1 * (-sf * ct * f1 - cf * st * t1),
            -t1 * sf * f1 + p1 * (cf * ct * f1 - sf * st * t1),
            -p1 * ct * t1], axis=1)
        al = (E @ edd[:, :, None])[:, :, 0] + Edot_ed
        cd = cross(w, c)
        cdd = cross(al, c) + cross(w, cd)
        return MotionGrid(
            t=times, mode=codes, section=sec, s_derivs=sd, curvature=kappa,
            wheel_angles=D[:, 0], wheel_rates=D[:, 1], wheel_accelerations=D[:, 2],
            position=G + h * c, velocity=Gd + h * cd, acceleration=Gdd + h * cdd,
            euler=e, euler_rate=ed, euler_acceleration=edd,
            felt_acceleration=f[:, :, :2].copy(),
            heading=np.stack([e[:, 0], ed[:, 0], edd[:, 0]], axis=1),
            felt_yaw_rate=f[:, :, 2].copy())

    def with_suspension(self, suspension: str) -> PathMotion:
        """The same path, inputs and terrain with another closure (``"paper"`` or
        ``"springs"``), e.g. to compare what the springs predict in the paper's cases."""
        return PathMotion(self.params, self.path, self.inputs, terrain=self.terrain,
                          mode=self._mode, t0=self.t0, suspension=suspension)

    def _kind(self, sec: int) -> str:
        return self.path.sections[sec].kind

    @staticmethod
    def _mismatch(code: str, D: np.ndarray, acc: float) -> str:
        return (f"the inputs give mode {code} (θ̈6, θ̈8 = {D[2, 0]:.6g}, {D[2, 1]:.6g} rad/s², "
                f"longitudinal acceleration {acc:.6g} m/s²)")
