"""Position, velocity and acceleration solvers.

- Position: Newton–Raphson on the configuration manifold, Φ_q(q_i)·Δ = −Φ(q_i),
  q_{i+1} = ``pin.integrate``(q_i, Δ), until ‖Φ‖∞ ≤ tol (quadratic convergence).
- Velocity: Φ_q·v = −Φ_t.
- Acceleration: Φ_q·a = γ.

Each returns a small result dataclass; raising is opt-in (``raise_on_failure=True``), and the error
carries the configuration and the offending rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .constraints import ConstraintSet
from .exceptions import (
    ConvergenceError,
    GroundReachError,
    SingularJacobianError,
    SolverError,
)
from .kinematics import Kinematics
from .modes import MotionSample

__all__ = [
    "LINEAR_TOL",
    "AccelerationResult",
    "PositionResult",
    "VelocityResult",
    "largest_rows",
    "linear_converged",
    "singular_rows",
    "solve_acceleration",
    "solve_position",
    "solve_velocity",
]

_COND_LIMIT = 1e12


@dataclass
class PositionResult:
    """Outcome of the position problem.

    Attributes:
        q: Final configuration (nq,).
        converged: ‖Φ‖∞ ≤ tol reached.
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
    return bool(np.isfinite(residual)) and residual <= LINEAR_TOL * (1.0 + float(np.max(np.abs(rhs))))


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


def _fail(result: PositionResult, q: np.ndarray, t: float, kind: str,
          raise_: bool) -> PositionResult:
    """Return the failed result, or raise the error of its kind.

    ``kind`` is ``"singular"``, ``"diverged"`` or ``"unconverged"``. When the leading rows are tyre
    contacts and Newton diverged or stalled (the best ‖Φ‖ of the last five steps is not half
    that of the five before), a wheel cannot reach
    the ground: the error names it (and a singular Jacobian's message does too).
    """
    wheels = sorted({int(r.removeprefix("contact_")) - 4 for r in result.rows
                     if r.startswith("contact_")})
    h = result.history
    stalled = len(h) >= 10 and min(h[-5:]) > 0.5 * min(h[-10:-5])
    if wheels and (kind in ("singular", "diverged") or stalled):
        result.message = (f"wheel(s) {', '.join(map(str, wheels))} cannot reach the ground: "
                          f"{result.message}")
    if raise_:
        err: type[SolverError] = ConvergenceError
        if kind == "singular":
            err = SingularJacobianError
        elif wheels and (kind == "diverged" or stalled):
            err = GroundReachError
        raise err(result.message, q=q, rows=result.rows, history=result.history, time=t)
    return result


def solve_position(
    kin: Kinematics,
    constraints: ConstraintSet,
    sample: MotionSample,
    q0: np.ndarray,
    *,
    tol: float = 1e-12,
    max_iterations: int = 25,
    raise_on_failure: bool = False,
) -> PositionResult:
    """Newton–Raphson for Φ(q, t) = 0 from the guess ``q0``.

    Raises (only with ``raise_on_failure``):
        SingularJacobianError: Φ_q singular (condition number > 1e12).
        GroundReachError: the failing rows are tyre contacts (a wheel cannot reach the ground).
        ConvergenceError: no convergence in ``max_iterations``, divergence or NaN.
    """
    model = kin.model
    names = constraints.row_names
    q = np.array(q0, dtype=float)
    history: list[float] = []
    J = None
    for it in range(max_iterations + 1):
        kin.update(q)
        phi = constraints.residual(kin, sample)
        norm = float(np.max(np.abs(phi))) if phi.size else 0.0
        history.append(norm)
        J = constraints.jacobian(kin, sample)
        if not np.isfinite(norm):
            res = PositionResult(q, False, it, norm, history, J, *largest_rows(
                np.nan_to_num(phi, nan=np.inf), names, "residual is not finite"))
            return _fail(res, q, sample.t, "unconverged", raise_on_failure)
        if norm <= tol:
            return PositionResult(q, True, it, norm, history, J)
        if it == max_iterations:
            break
        if it >= 3 and norm > 1e3 * max(history[0], tol):
            res = PositionResult(q, False, it, norm, history, J,
                                 *largest_rows(phi, names, "Newton diverged"))
            return _fail(res, q, sample.t, "diverged", raise_on_failure)
        cond = np.linalg.cond(J) if it == 0 or norm > 1e-6 else 1.0
        if not np.isfinite(cond) or cond > _COND_LIMIT:
            res = PositionResult(q, False, it, norm, history, J,
                                 f"singular constraint Jacobian (condition number {cond:.3e})",
                                 singular_rows(J, names))
            return _fail(res, q, sample.t, "singular", raise_on_failure)
        dq = np.linalg.solve(J, -phi)
        q = pin.integrate(model, q, dq)
    res = PositionResult(q, False, max_iterations, history[-1], history, J, *largest_rows(
        phi, names, f"no convergence in {max_iterations} iterations "
                    f"(‖Φ‖∞ = {history[-1]:.3e} > {tol:.1e})"))
    return _fail(res, q, sample.t, "unconverged", raise_on_failure)


def solve_velocity(kin: Kinematics, constraints: ConstraintSet, sample: MotionSample,
                   jacobian: np.ndarray) -> VelocityResult:
    """Solve Φ_q·v = −Φ_t at the configuration last passed to ``kin.update``."""
    rhs = -constraints.phi_t(kin, sample)
    v = np.linalg.solve(jacobian, rhs)
    res = float(np.max(np.abs(jacobian @ v - rhs)))
    return VelocityResult(v, res, linear_converged(res, rhs))


def solve_acceleration(kin: Kinematics, constraints: ConstraintSet, sample: MotionSample,
                       jacobian: np.ndarray, v: np.ndarray) -> AccelerationResult:
    """Solve Φ_q·a = γ at (q, v); runs ``kin.update_velocity(v)``."""
    kin.update_velocity(v)
    rhs = constraints.gamma(kin, sample)
    a = np.linalg.solve(jacobian, rhs)
    res = float(np.max(np.abs(jacobian @ a - rhs)))
    return AccelerationResult(a, res, linear_converged(res, rhs))
