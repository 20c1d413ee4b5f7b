"""Position, velocity and acceleration solvers.

- Position: Newton–Raphson on the configuration manifold, Φ_q(q_i)·Δ = −Φ(q_i),
  q_{i+1} = ``pin.integrate``(q_i, Δ), until |Φ_i| ≤ tol + c·ε·scale_i for every row
  (quadratic convergence; the scale term keeps the test meaningful at any distance).
- Velocity: Φ_q·v = −Φ_t.
- Acceleration: Φ_q·a = γ.

Each returns a small result dataclass; raising is opt-in (``raise_on_failure=True``), and the error
carries the configuration, the offending rows and the real reason: a stall at the round-off level,
a wheel that cannot reach the ground (with the evidence), a singular Jacobian, or plain
non-convergence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from robotnik_pin.core.constraints import ChassisConstraint, ConstraintSet, ContactConstraint
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.exceptions import (
    ConvergenceError,
    GroundReachError,
    SingularJacobianError,
    SolverError,
)
from robotnik_pin.motion.modes import MotionSample
from robotnik_pin.util.rotations import matrix_from_angles

__all__ = [
    "EPS",
    "LINEAR_TOL",
    "ROUNDOFF",
    "ROUNDOFF_LEVEL",
    "AccelerationResult",
    "LUFactors",
    "PositionResult",
    "VelocityResult",
    "diagnose",
    "factor_jacobian",
    "largest_rows",
    "linear_converged",
    "roundoff_level",
    "row_tolerance",
    "singular_rows",
    "solve_acceleration",
    "solve_position",
    "solve_velocity",
    "unreachable_wheels",
]

_COND_LIMIT = 1e12
_integrate = pin.integrate  # a module-level name: a lookup on pinocchio costs ~0.15 µs
#: LU pivots spread by more than this factor make Newton check the condition number of Φ_q.
_SUSPICIOUS = 1e8
#: Machine epsilon of float64, 2.22e-16.
EPS = float(np.finfo(float).eps)
#: c in the row tolerance tol + c·ε·scale_i. A row that subtracts numbers of size X cannot be
#: resolved below about half an ulp of X (≤ ε·X/2); the floors measured on long drives are
#: ≤ 0.5·ε·scale_i, so c = 4 leaves a margin of 8 and still bounds every row to a few ulps of its
#: terms (docs/kinematics.md, "Tolerances").
ROUNDOFF = 4.0
#: A failed row is "at its round-off level" when |Φ_i| ≤ ROUNDOFF_LEVEL·ε·max(scale_i, 1).
ROUNDOFF_LEVEL = 100.0


@dataclass
class PositionResult:
    """Outcome of the position problem.

    Attributes:
        q: Final configuration (nq,).
        converged: |Φ_i| ≤ tol + c·ε·scale_i reached for every row.
        iterations: Newton steps taken.
        residual_norm: Final ‖Φ‖∞.
        history: ‖Φ‖∞ before each step and at the end.
        jacobian: Φ_q at ``q`` (rows × nv), for the velocity and acceleration problems.
        message: Why it stopped, when it did not converge.
        rows: Offending row names (largest residual, or the singular direction).
    """

    q: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    history: list[float] = field(default_factory=list)
    jacobian: np.ndarray | None = None
    message: str = ""
    rows: list[str] = field(default_factory=list)

    @property
    def value(self) -> np.ndarray:
        """The solution, ``q``."""
        return self.q


#: A linear solve counts as converged when its residual is below this, relative to 1 + ‖rhs‖∞.
LINEAR_TOL = 1e-9


@dataclass
class VelocityResult:
    """Outcome of the velocity problem Φ_q·v = −Φ_t (one direct solve).

    Attributes:
        v: Velocity (nv,).
        residual_norm: ‖Φ_q·v + Φ_t‖∞.
        converged: The residual is finite and ≤ LINEAR_TOL·(1 + ‖Φ_t‖∞).
        iterations: Always 1 (a direct LU solve).
    """

    v: np.ndarray
    residual_norm: float
    converged: bool = True
    iterations: int = 1

    @property
    def value(self) -> np.ndarray:
        """The solution, ``v``."""
        return self.v


@dataclass
class AccelerationResult:
    """Outcome of the acceleration problem Φ_q·a = γ (one direct solve).

    Attributes:
        a: Acceleration (nv,).
        residual_norm: ‖Φ_q·a − γ‖∞.
        converged: The residual is finite and ≤ LINEAR_TOL·(1 + ‖γ‖∞).
        iterations: Always 1 (a direct LU solve).
    """

    a: np.ndarray
    residual_norm: float
    converged: bool = True
    iterations: int = 1

    @property
    def value(self) -> np.ndarray:
        """The solution, ``a``."""
        return self.a


def linear_converged(residual: float, rhs: np.ndarray) -> bool:
    """A linear solve's residual is finite and ≤ LINEAR_TOL·(1 + ‖rhs‖∞)."""
    return bool(np.isfinite(residual)) and residual <= LINEAR_TOL * (1.0 + float(np.abs(rhs).max()))


def singular_rows(J: np.ndarray, names: tuple[str, ...], k: int = 3) -> list[str]:
    """Rows that take part in the left null direction of J."""
    U, _, _ = np.linalg.svd(J)
    u = np.abs(U[:, -1])
    return [names[i] for i in np.argsort(u)[::-1][:k] if u[i] > 1e-3]


def largest_rows(phi: np.ndarray, names: tuple[str, ...], message: str,
                  k: int = 3) -> tuple[str, list[str]]:
    """The message with the k largest residual rows and their values appended, and their names."""
    order = np.argsort(np.abs(phi))[::-1][:k]
    values = ", ".join(f"{names[i]} = {phi[i]:.3e}" for i in order)
    return f"{message}; largest rows {values}", [names[i] for i in order]


def row_tolerance(scale: np.ndarray, tol: float, roundoff: float = ROUNDOFF) -> np.ndarray:
    """Per-row Newton tolerance tol + c·ε·scale_i (units of each row).

    Args:
        scale: Magnitude of the quantities each row subtracts (:meth:`ConstraintSet.scale`).
        tol: Absolute floor, the same for every row.
        roundoff: c; 0 leaves the absolute test alone.
    """
    return tol + roundoff * EPS * np.asarray(scale, dtype=float)


def roundoff_level(scale: np.ndarray) -> np.ndarray:
    """ROUNDOFF_LEVEL·ε·max(scale_i, 1): below this a row is at the round-off of its terms."""
    return ROUNDOFF_LEVEL * EPS * np.maximum(np.asarray(scale, dtype=float), 1.0)


def diagnose(phi: np.ndarray, scale: np.ndarray, tol: float, names: tuple[str, ...],
             reason: str, *, roundoff: float = ROUNDOFF, k: int = 3) -> tuple[str, list[str], bool]:
    """Why Newton stopped, in words, from the final residual and the row scales.

    The rows named are those furthest above their own tolerance (|Φ_i| / tolerance_i). When every
    row above its tolerance is within :data:`ROUNDOFF_LEVEL`·ε·max(scale_i, 1), Newton stalled at the
    round-off level: no step can improve Φ in double precision, so the message says so.

    Args:
        phi: Final residual Φ.
        scale: Row scales at the final iterate.
        tol: Absolute tolerance.
        names: Row names.
        reason: What stopped Newton (e.g. "no convergence in 25 iterations").
        roundoff: c of :func:`row_tolerance`.
        k: Number of rows named.

    Returns:
        (message, row names, stalled at round-off).
    """
    mag = np.nan_to_num(np.abs(phi), nan=np.inf)
    tau = row_tolerance(scale, tol, roundoff)
    ratio = mag / tau
    over = np.nonzero(ratio > 1.0)[0]
    if over.size == 0:
        over = np.arange(mag.size)
    order = over[np.argsort(ratio[over])[::-1]][:k]
    rows = [names[i] for i in order]
    level = roundoff_level(scale)
    at_roundoff = bool(np.all(np.isfinite(mag)) and np.all(mag[over] <= level[over]))
    values = ", ".join(f"{names[i]} = {phi[i]:.3e} (tolerance {tau[i]:.2e}, ε·scale "
                       f"{EPS * scale[i]:.2e})" for i in order)
    if at_roundoff:
        msg = (f"{reason}: stalled at the round-off level of rows {', '.join(rows)}: "
               f"|Φ| = {mag[order].max():.3e} vs tolerance {tau[order].min():.2e}; double "
               f"precision resolves these rows no further ({values})")
    else:
        msg = f"{reason}; rows furthest above their tolerance: {values}"
    return msg, rows, at_roundoff


def unreachable_wheels(kin: Kinematics, constraints: ConstraintSet, sample: MotionSample,
                       samples: int = 721) -> dict[int, tuple[float, float]]:
    """Wheels whose tyre cannot touch the ground at the mode's chassis pose, with their gap range.

    The chassis rows fix the whole chassis pose (p*, e*) of ``sample``; a wheel's contact then
    depends on its rocker angle only. Each rocker is scanned over its joint range (``samples``
    angles; ±π when unbounded) and a wheel is unreachable when its gap keeps one sign over the whole
    range: that is the evidence behind a :class:`GroundReachError`. Needs a
    :class:`ChassisConstraint` and a :class:`ContactConstraint` in ``constraints`` (else ``{}``).

    Returns:
        {wheel (6..9): (smallest, largest gap over the range, m)} for the unreachable wheels.
    """
    groups = constraints.constraints
    contact = next((c for c in groups if isinstance(c, ContactConstraint)), None)
    if contact is None or not any(isinstance(c, ChassisConstraint) for c in groups):
        return {}
    robot = kin.robot
    model = robot.model
    data = model.createData()
    R1 = matrix_from_angles(np.asarray(sample.euler, dtype=float), "zyx")
    chassis = pin.SE3(R1, np.asarray(sample.position, dtype=float))  # point 1 at the mode's pose
    root = chassis * model.frames[robot.chassis_frame].placement.inverse()
    q = robot.rest_configuration()
    q[:3] = root.translation
    q[3:7] = pin.Quaternion(root.rotation).coeffs()
    lower, upper = robot.joint_limits()
    angles = []
    for c in robot.corners:
        lo, hi = lower[c.rocker_q], upper[c.rocker_q]
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo > 2 * np.pi:
            lo, hi = -np.pi, np.pi
        angles.append(np.linspace(lo, hi, samples))
    B = np.empty((samples, len(robot.corners), 3))
    for j in range(samples):
        for c, beta in zip(robot.corners, angles, strict=True):
            q[c.rocker_q] = beta[j]
        pin.framesForwardKinematics(model, data, q)
        B[j] = [data.oMf[c.wheel_frame].translation for c in robot.corners]
    axis = np.broadcast_to(R1[:, 1], (B.size // 3, 3))  # the wheel axes: the chassis y axis
    gap = contact.terrain.disc_contact(B.reshape(-1, 3), axis, contact.radius).gap
    gap = gap.reshape(samples, -1)
    out = {}
    for i, c in enumerate(robot.corners):
        lo_gap, hi_gap = float(gap[:, i].min()), float(gap[:, i].max())
        if lo_gap > 0 or hi_gap < 0:
            out[c.corner.wheel] = (lo_gap, hi_gap)
    return out


def _ground_message(wheels: dict[int, tuple[float, float]]) -> str:
    parts = []
    for w, (lo, hi) in wheels.items():
        where = "above" if lo > 0 else "into"
        parts.append(f"tyre {w} stays {min(abs(lo), abs(hi)):.3e} to {max(abs(lo), abs(hi)):.3e} m "
                     f"{where} the ground")
    return (f"wheel(s) {', '.join(map(str, wheels))} cannot reach the ground: with the chassis at "
            f"the mode's pose and each rocker over its whole range, {'; '.join(parts)}")


def _fail(result: PositionResult, kin: Kinematics, constraints: ConstraintSet,
          sample: MotionSample, kind: str, reason: str, *, tol: float, roundoff: float,
          raise_: bool) -> PositionResult:
    """Diagnose a failed solve (``kin`` at its final iterate); return it, or raise its error.

    ``kind`` is ``"singular"``, ``"diverged"`` or ``"unconverged"``. In order:

    1. every row above its tolerance is at its round-off level: ConvergenceError saying so;
    2. :func:`unreachable_wheels` finds a wheel whose tyre cannot touch the ground anywhere in its
       rocker's range: GroundReachError naming the wheel, its gap and the rows;
    3. otherwise SingularJacobianError (``"singular"``, rows of the left null vector) or
       ConvergenceError (the rows furthest above their tolerance).
    """
    names = constraints.row_names
    phi = constraints.residual(kin, sample)
    scale = constraints.scale(kin, sample)
    msg, rows, at_roundoff = diagnose(phi, scale, tol, names, reason, roundoff=roundoff)
    err: type[SolverError] = ConvergenceError
    if kind == "singular" and not at_roundoff:
        err, rows = SingularJacobianError, result.rows
    wheels = {} if at_roundoff else unreachable_wheels(kin, constraints, sample)
    if wheels:
        err = GroundReachError
        contact = [f"contact_{c.corner.contact}" for c in kin.robot.corners
                   if c.corner.wheel in wheels]
        msg = f"{_ground_message(wheels)} ({msg})"
        rows = contact + [r for r in rows if r not in contact]
    result.message, result.rows = msg, rows
    if raise_:
        raise err(msg, q=result.q, rows=rows, history=result.history, time=sample.t)
    return result


def solve_position(
    kin: Kinematics,
    constraints: ConstraintSet,
    sample: MotionSample,
    q0: np.ndarray,
    *,
    tol: float = 1e-12,
    roundoff: float = ROUNDOFF,
    max_iterations: int = 25,
    raise_on_failure: bool = False,
) -> PositionResult:
    """Newton–Raphson for Φ(q, t) = 0 from the guess ``q0``.

    Converged when every row satisfies |Φ_i| ≤ tol + c·ε·scale_i (:func:`row_tolerance`, c =
    ``roundoff``, scale from :meth:`ConstraintSet.scale`): ``tol`` is the absolute floor, the second
    term the round-off of rows whose terms grow along a run (wheel spins, the chassis far from the
    origin, the yaw on a circle). See docs/kinematics.md, "Tolerances".

    Each step factors Φ_q once (LAPACK ``getrf``/``getrs``). The 2-norm condition number (an SVD)
    is computed only when the factors look suspicious (a zero pivot, or pivots spread by more than
    1e8) and when the solve fails; above 1e12 Φ_q counts as singular.

    Raises (only with ``raise_on_failure``):
        SingularJacobianError: Φ_q singular (condition number > 1e12).
        GroundReachError: a wheel's tyre cannot touch the ground anywhere in its rocker's range at
            the mode's chassis pose (:func:`unreachable_wheels`).
        ConvergenceError: no convergence in ``max_iterations``, divergence, NaN, or a stall at the
            round-off level (the message says which, and names the rows).
    """
    model = kin.model
    q = np.array(q0, dtype=float)
    history: list[float] = []
    J = None

    def fail(res: PositionResult, kind: str, reason: str) -> PositionResult:
        if kind != "singular" and res.jacobian is not None and np.isfinite(res.residual_norm):
            # a singular Φ_q behind the failure?
            cond = _condition(res.jacobian)
            if not np.isfinite(cond) or cond > _COND_LIMIT:
                res.rows = singular_rows(res.jacobian, constraints.row_names)
                kind, reason = "singular", (f"{reason}; singular constraint Jacobian (condition "
                                            f"number {cond:.3e}, rows {', '.join(res.rows)})")
        return _fail(res, kin, constraints, sample, kind, reason, tol=tol, roundoff=roundoff,
                     raise_=raise_on_failure)

    for it in range(max_iterations + 1):
        kin.update(q)
        phi = constraints.calc_residual(kin, sample)
        norm = _max_abs(phi)
        history.append(norm)
        J = constraints.calc_jacobian(kin, sample)
        if not math.isfinite(norm):
            res = PositionResult(q, False, it, norm, history, J.copy())
            return fail(res, "unconverged", "residual is not finite")
        if norm <= tol or _within(phi, constraints.calc_scale(kin, sample), tol, roundoff):
            return PositionResult(q, True, it, norm, history, J.copy())
        if it == max_iterations:
            break
        if it >= 3 and norm > 1e3 * max(history[0], tol):
            res = PositionResult(q, False, it, norm, history, J.copy())
            return fail(res, "diverged",
                        f"Newton diverged (‖Φ‖∞ grew from {history[0]:.3e} to {norm:.3e})")
        lu, piv, info = lapack.dgetrf(J)
        # The condition number (an SVD, ~20 µs) only when LU looks suspicious: an exact zero pivot
        # or pivots spread over more than _SUSPICIOUS orders of magnitude.
        pivots = np.abs(lu.diagonal())
        if info != 0 or not pivots.min() * _SUSPICIOUS > pivots.max():
            cond = _condition(J)
            if not np.isfinite(cond) or cond > _COND_LIMIT:
                res = PositionResult(q, False, it, norm, history, J.copy(),
                                     rows=singular_rows(J, constraints.row_names))
                return fail(res, "singular", f"singular constraint Jacobian (condition number "
                                             f"{cond:.3e}, rows {', '.join(res.rows)})")
        dq, _ = lapack.dgetrs(lu, piv, -phi)
        q = _integrate(model, q, dq)
    res = PositionResult(q, False, max_iterations, history[-1], history,
                         None if J is None else J.copy())
    return fail(res, "unconverged",
                f"no convergence in {max_iterations} iterations (‖Φ‖∞ = {history[-1]:.3e})")


def _within(phi: np.ndarray, scale: np.ndarray, tol: float, roundoff: float) -> bool:
    """Every |Φ_i| ≤ tol + c·ε·scale_i (:func:`row_tolerance`), on Python floats."""
    ce = roundoff * EPS
    return all(abs(p) <= tol + ce * sc for p, sc in zip(phi.tolist(), scale.tolist(),
                                                        strict=True))


def _condition(J: np.ndarray) -> float:
    """2-norm condition number of Φ_q (inf when it is not finite)."""
    if not np.all(np.isfinite(J)):
        return float("inf")
    return float(np.linalg.cond(J))


#: LU factors of Φ_q from :func:`factor_jacobian`: (packed L and U, pivots); ``None`` when singular.
LUFactors = tuple[np.ndarray, np.ndarray] | None


def factor_jacobian(jacobian: np.ndarray) -> LUFactors:
    """LU factors of the square Φ_q (LAPACK ``getrf``), to solve for v and a with one factoring.

    Returns ``None`` when ``getrf`` reports an exact zero pivot; the solves then fall back to
    ``np.linalg.solve`` and raise its error, as before.
    """
    lu, piv, info = lapack.dgetrf(jacobian)
    return (lu, piv) if info == 0 else None


def _lu_solve(jacobian: np.ndarray, factors: LUFactors, rhs: np.ndarray) -> np.ndarray:
    if factors is None:
        return np.linalg.solve(jacobian, rhs)
    x, info = lapack.dgetrs(factors[0], factors[1], rhs)
    if info != 0:  # pragma: no cover - getrs only fails on bad arguments
        return np.linalg.solve(jacobian, rhs)
    return x


def _linear_residual(jacobian: np.ndarray, x: np.ndarray, rhs: np.ndarray) -> tuple[float, bool]:
    """‖Φ_q·x − rhs‖∞ and :func:`linear_converged` of it, with few temporaries."""
    r = jacobian @ x
    r -= rhs
    res = _max_abs(r)
    return res, math.isfinite(res) and res <= LINEAR_TOL * (1.0 + _max_abs(rhs))


def _max_abs(x: np.ndarray) -> float:
    """‖x‖∞ of a short vector, on Python floats (NaN if any entry is NaN; 0 if empty)."""
    values = x.tolist()
    if not values:
        return 0.0
    m = max(map(abs, values))
    if math.isnan(sum(values)) and any(map(math.isnan, values)):  # max() may skip a NaN
        return math.nan
    return m


def solve_velocity(kin: Kinematics, constraints: ConstraintSet, sample: MotionSample,
                   jacobian: np.ndarray, *, factors: LUFactors = None) -> VelocityResult:
    """Solve Φ_q·v = −Φ_t at the configuration last passed to ``kin.update``.

    Args:
        factors: LU factors of ``jacobian`` (:func:`factor_jacobian`), shared with
            :func:`solve_acceleration` so that Φ_q is factored once per configuration; default:
            a fresh ``np.linalg.solve``.
    """
    rhs = -constraints.calc_phi_t(kin, sample)
    v = _lu_solve(jacobian, factors, rhs)
    res, ok = _linear_residual(jacobian, v, rhs)
    return VelocityResult(v, res, ok)


def solve_acceleration(kin: Kinematics, constraints: ConstraintSet, sample: MotionSample,
                       jacobian: np.ndarray, v: np.ndarray, *,
                       factors: LUFactors = None) -> AccelerationResult:
    """Solve Φ_q·a = γ at (q, v); runs ``kin.update_velocity(v)``.

    Args:
        factors: LU factors of ``jacobian`` (:func:`factor_jacobian`); default: a fresh
            ``np.linalg.solve``.
    """
    kin.update_velocity(v)
    rhs = constraints.calc_gamma(kin, sample)
    a = _lu_solve(jacobian, factors, rhs)
    res, ok = _linear_residual(jacobian, a, rhs)
    return AccelerationResult(a, res, ok)
