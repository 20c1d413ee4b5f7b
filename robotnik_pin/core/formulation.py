"""One solver for every formulation: the interface, one Newton, one velocity and acceleration step.

A **formulation** maps (q, t) to the rows Φ, Φ_q, Φ_t and γ of a square system, written into the
preallocated buffers of its :class:`FormulationData` (as crocoddyl's ``calc(data, …)`` and
``createData()``: one update at a configuration, every row reads from it), and provides its own
``integrate`` and ``difference``:

- the Pinocchio formulation (:class:`PinocchioFormulation`): q ∈ R^15 (free-flyer + 8 joints),
  v ∈ R^14 in the tangent space, ``pin.integrate``; its rows are chosen by the mode's
  :class:`~robotnik_pin.motion.modes.ChassisPlan` (:func:`~robotnik_pin.core.wheel_rows.constraint_sets`);
- the paper's 102-variable formulation (:class:`robotnik_pin.paper.formulation.PaperFormulation`):
  q ∈ R^102, its 100 equations plus the two DOF rows θ6 = θ6(t), θ8 = θ8(t), which its ``solve``
  eliminates as the paper's eqs. (29)–(31) do.

A formulation has two systems at a configuration: the **position system** (Φ, Φ_q; Newton) and
the **velocity system** (Φ_q,v, Φ_t and γ; the velocity and acceleration problems and the
integrator of velocity-level rows). They are one and the same unless the mode has velocity-level
rows (the wheel-driven mode's rolling rows replace the held x, y, φ).

The solver pieces, one of each:

- :func:`newton` — Newton–Raphson on the manifold, per-row tolerances |Φ_i| ≤ tol + c·ε·scale_i
  (docs/kinematics.md, "Tolerances"), the condition number only when the LU pivots look
  suspicious, and one diagnosis of a failure (round-off stall, a wheel that cannot reach the
  ground — :func:`ground_reach`, singular Φ_q, divergence);
- :func:`solve_rates` — the velocity Φ_q,v·v = −Φ_t and the acceleration Φ_q,v·a = γ with one
  factorisation of Φ_q,v;
- the simulate loop, in :mod:`robotnik_pin.core.trajectory`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from robotnik_pin.core.solvers import (
    _COND_LIMIT,
    ROUNDOFF,
    AccelerationResult,
    PositionResult,
    VelocityResult,
    diagnose,
    linear_converged,
    row_tolerance,
    singular_rows,
)
from robotnik_pin.exceptions import (
    ConvergenceError,
    GroundReachError,
    SingularJacobianError,
    SolverError,
)
from robotnik_pin.motion.modes import MotionSample
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.rotations import matrix_from_angles

__all__ = [
    "Formulation",
    "FormulationData",
    "ground_reach",
    "newton",
    "solve_rates",
]

#: LU pivots spread over more than this many times: compute the condition number (an SVD).
SUSPICIOUS_PIVOTS = 1e8


class FormulationData:
    """The buffers of one formulation at one configuration (``Formulation.create_data``).

    Attributes:
        q: The configuration last passed to :meth:`Formulation.calc` (a copy).
        phi: Φ of the position system (m,).
        scale: Magnitude of the quantities each row of Φ subtracts (m,), for the tolerances.
        jacobian: Φ_q of the position system (m, n), n the tangent dimension.
        velocity_jacobian: Φ_q of the velocity system (m, n); the same array as ``jacobian`` when
            the two systems are one.
        phi_t: ∂Φ/∂t of the velocity system (m,): the velocity problem is Φ_q,v·v = −Φ_t.
        gamma: γ of the velocity system (m,): the acceleration problem is Φ_q,v·a = γ.
        extra: Formulation-specific caches (e.g. its kinematics).
    """

    def __init__(self, rows: int, tangent: int, *, separate_velocity: bool = False) -> None:
        self.q: np.ndarray = np.zeros(0)
        self.phi = np.zeros(rows)
        self.scale = np.zeros(rows)
        self.jacobian = np.zeros((rows, tangent))
        self.velocity_jacobian = np.zeros((rows, tangent)) if separate_velocity else self.jacobian
        self.phi_t = np.zeros(rows)
        self.gamma = np.zeros(rows)
        self.extra: dict[str, Any] = {}


class Formulation(ABC):
    """(q, t) → Φ, Φ_q, Φ_t, γ into a :class:`FormulationData`; integrate, difference, solve.

    Attributes:
        name: Short label (``"pinocchio"``, ``"paper"``).
        nq: Size of q.
        nv: Size of the tangent space (v, a, the steps of Newton).
        row_names: One name per row of the (square) systems.
    """

    name: str = "formulation"
    nq: int
    nv: int
    row_names: tuple[str, ...]

    def create_data(self) -> FormulationData:
        """Fresh buffers for this formulation."""
        return FormulationData(len(self.row_names), self.nv,
                               separate_velocity=self.separate_velocity)

    #: True when the velocity system differs from the position system (velocity-level rows).
    separate_velocity: bool = False

    @abstractmethod
    def update(self, data: FormulationData, q: np.ndarray, sample: MotionSample) -> None:
        """Move ``data`` to (q, t): ``data.q`` and the formulation's state there (its kinematics),
        which every ``calc_*`` then reads."""

    @abstractmethod
    def calc_position(self, data: FormulationData, sample: MotionSample) -> None:
        """Φ, its row scales and Φ_q of the position system at ``data.q`` into ``data``."""

    def calc(self, data: FormulationData, q: np.ndarray, sample: MotionSample) -> None:
        """:meth:`update` then :meth:`calc_position`."""
        self.update(data, q, sample)
        self.calc_position(data, sample)

    @abstractmethod
    def calc_velocity(self, data: FormulationData, sample: MotionSample) -> None:
        """Φ_q,v (if separate) and Φ_t of the velocity system at ``data.q`` into ``data``."""

    @abstractmethod
    def calc_gamma(self, data: FormulationData, v: np.ndarray, sample: MotionSample) -> None:
        """γ of the velocity system at (``data.q``, v) into ``data.gamma``."""

    @abstractmethod
    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """q ⊕ dq."""

    @abstractmethod
    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """q1 ⊖ q0, the tangent vector with q0 ⊕ (q1 ⊖ q0) = q1."""

    def integrate_jacobian(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """∂(q ⊕ dq)/∂dq in the tangent space at q ⊕ dq (nv, nv); the identity by default."""
        del q, dq
        return np.eye(self.nv)

    def factor(self, jacobian: np.ndarray) -> Any:
        """Factors of a square Φ_q for :meth:`solve` (LAPACK getrf); ``None`` when singular."""
        lu, piv, info = lapack.dgetrf(jacobian)
        return (lu, piv) if info == 0 else None

    def pivots(self, factors: Any) -> np.ndarray:
        """Magnitudes of the pivots of ``factors`` (for the singularity test)."""
        return np.abs(np.diagonal(factors[0]))

    def solve(self, factors: Any, rhs: np.ndarray) -> np.ndarray:
        """x with Φ_q·x = rhs from :meth:`factor`'s factors."""
        x, _ = lapack.dgetrs(factors[0], factors[1], rhs)
        return x

    def unreachable_wheels(self, sample: MotionSample) -> dict[int, tuple[float, float]]:
        """Wheels that cannot touch the ground at the sample's chassis pose (:func:`ground_reach`);
        ``{}`` when the formulation cannot tell."""
        del sample
        return {}


def _condition(J: np.ndarray) -> float:
    with np.errstate(all="ignore"):
        try:
            return float(np.linalg.cond(J))
        except np.linalg.LinAlgError:
            return float("inf")


def ground_reach(robot: RobotModel, terrain: Terrain, sample: MotionSample,
                 samples: int = 721) -> dict[int, tuple[float, float]]:
    """Wheels whose tyre cannot touch the ground at the sample's chassis pose, with their gap range.

    The one diagnosis of a wheel that cannot reach the ground, for every formulation: with the
    chassis at the pose (p*, e*) of ``sample`` a wheel's contact depends on its rocker angle only.
    Each rocker is scanned over its joint range (``samples`` angles; ±π when unbounded) and a wheel
    is unreachable when its gap keeps one sign over the whole range: the evidence behind a
    :class:`~robotnik_pin.exceptions.GroundReachError`.

    Returns:
        {wheel (6..9): (smallest, largest gap over the range, m)} for the unreachable wheels;
        ``{}`` when the sample's pose is not finite.
    """
    position = np.asarray(sample.position, dtype=float)
    euler = np.asarray(sample.euler, dtype=float)
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(euler))):
        return {}
    model = robot.model
    data = model.createData()
    R1 = matrix_from_angles(euler, "zyx")
    chassis = pin.SE3(R1, position)  # point 1 at the mode's pose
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
    gap = terrain.disc_contact(B.reshape(-1, 3), axis, robot.wheel_radius).gap
    gap = gap.reshape(samples, -1)
    out = {}
    for i, c in enumerate(robot.corners):
        lo_gap, hi_gap = float(gap[:, i].min()), float(gap[:, i].max())
        if lo_gap > 0 or hi_gap < 0:
            out[c.corner.wheel] = (lo_gap, hi_gap)
    return out


def ground_message(wheels: dict[int, tuple[float, float]]) -> str:
    """The words of a :class:`GroundReachError` from :func:`ground_reach`'s evidence."""
    parts = []
    for w, (lo, hi) in wheels.items():
        where = "above" if lo > 0 else "into"
        parts.append(f"tyre {w} stays {min(abs(lo), abs(hi)):.3e} to {max(abs(lo), abs(hi)):.3e} m "
                     f"{where} the ground")
    return (f"wheel(s) {', '.join(map(str, wheels))} cannot reach the ground: with the chassis at "
            f"the mode's pose and each rocker over its whole range, {'; '.join(parts)}")


def _fail(form: Formulation, data: FormulationData, result: PositionResult, sample: MotionSample,
          kind: str, reason: str, *, tol: float, roundoff: float, raise_: bool) -> PositionResult:
    """Diagnose a failed solve (``data`` at its final iterate); return it, or raise its error.

    ``kind`` is ``"singular"``, ``"diverged"`` or ``"unconverged"``. In order:

    1. every row above its tolerance is at its round-off level: ConvergenceError saying so;
    2. the formulation's :meth:`Formulation.unreachable_wheels` finds a wheel whose tyre cannot
       touch the ground anywhere in its rocker's range: GroundReachError naming the wheel, its
       gap and the contact rows;
    3. otherwise SingularJacobianError (``"singular"``, rows of the left null vector) or
       ConvergenceError (the rows furthest above their tolerance).
    """
    names = form.row_names
    msg, rows, at_roundoff = diagnose(data.phi, data.scale, tol, names, reason, roundoff=roundoff)
    err: type[SolverError] = ConvergenceError
    if kind == "singular" and not at_roundoff:
        err, rows = SingularJacobianError, result.rows
    wheels = {} if at_roundoff else form.unreachable_wheels(sample)
    if wheels:
        err = GroundReachError
        contact = [n for n in names if n.startswith("contact")]
        msg = f"{ground_message(wheels)} ({msg})"
        rows = contact + [r for r in rows if r not in contact]
    result.message, result.rows = msg, rows
    if raise_:
        raise err(msg, q=result.q, rows=rows, history=result.history, time=sample.t)
    return result


def newton(form: Formulation, data: FormulationData, q0: np.ndarray, sample: MotionSample, *,
           tol: float = 1e-12, roundoff: float = ROUNDOFF, max_iterations: int = 25,
           raise_on_failure: bool = False) -> PositionResult:
    """Newton–Raphson for Φ(q, t) = 0 from the guess ``q0``, on the formulation's manifold.

    Converged when every row satisfies |Φ_i| ≤ tol + c·ε·scale_i
    (:func:`~robotnik_pin.core.solvers.row_tolerance`). Each step factors Φ_q once
    (:meth:`Formulation.factor`) and the 2-norm condition number (an SVD) is computed only when the
    factors look suspicious (a zero pivot, pivots spread by more than :data:`SUSPICIOUS_PIVOTS`) or
    the solve fails; above 1e12 Φ_q counts as singular. On return ``data`` holds Φ, Φ_q at the
    final iterate.

    Raises (only with ``raise_on_failure``):
        SingularJacobianError, GroundReachError, ConvergenceError: see :func:`_fail`.
    """
    q = np.array(q0, dtype=float)
    history: list[float] = []

    def fail(res: PositionResult, kind: str, reason: str) -> PositionResult:
        if kind != "singular" and np.isfinite(res.residual_norm):  # a singular Φ_q behind it?
            cond = _condition(data.jacobian)
            if not np.isfinite(cond) or cond > _COND_LIMIT:
                res.rows = singular_rows(data.jacobian, form.row_names)
                kind, reason = "singular", (f"{reason}; singular constraint Jacobian (condition "
                                            f"number {cond:.3e}, rows {', '.join(res.rows)})")
        return _fail(form, data, res, sample, kind, reason, tol=tol, roundoff=roundoff,
                     raise_=raise_on_failure)

    for it in range(max_iterations + 1):
        form.calc(data, q, sample)
        phi = data.phi
        norm = float(np.abs(phi).max()) if phi.size else 0.0
        history.append(norm)
        if not np.isfinite(norm):
            return fail(PositionResult(q, False, it, norm, history, data.jacobian),
                        "unconverged", "residual is not finite")
        if norm <= tol or bool(np.all(np.abs(phi) <= row_tolerance(data.scale, tol, roundoff))):
            return PositionResult(q, True, it, norm, history, data.jacobian)
        if it == max_iterations:
            break
        if it >= 3 and norm > 1e3 * max(history[0], tol):
            return fail(PositionResult(q, False, it, norm, history, data.jacobian), "diverged",
                        f"Newton diverged (‖Φ‖∞ grew from {history[0]:.3e} to {norm:.3e})")
        factors = form.factor(data.jacobian)
        pivots = None if factors is None else form.pivots(factors)
        if pivots is None or not pivots.min() * SUSPICIOUS_PIVOTS > pivots.max():
            cond = _condition(data.jacobian)
            if factors is None or not np.isfinite(cond) or cond > _COND_LIMIT:
                res = PositionResult(q, False, it, norm, history, data.jacobian,
                                     rows=singular_rows(data.jacobian, form.row_names))
                return fail(res, "singular", f"singular constraint Jacobian (condition number "
                                             f"{cond:.3e}, rows {', '.join(res.rows)})")
        q = form.integrate(q, form.solve(factors, -phi))
    res = PositionResult(q, False, max_iterations, history[-1], history, data.jacobian)
    return fail(res, "unconverged",
                f"no convergence in {max_iterations} iterations (‖Φ‖∞ = {history[-1]:.3e})")


def _residual(J: np.ndarray, x: np.ndarray, rhs: np.ndarray) -> float:
    return float(np.abs(J @ x - rhs).max()) if rhs.size else 0.0


def solve_rates(form: Formulation, data: FormulationData,
                sample: MotionSample) -> tuple[VelocityResult, AccelerationResult]:
    """Velocity and acceleration at ``data.q`` (after a converged :func:`newton`), one factoring.

    Φ_q,v·v = −Φ_t, then γ at (q, v) and Φ_q,v·a = γ, with one factorisation of Φ_q,v.

    Raises:
        SingularJacobianError: Φ_q,v is singular (the position system may not be).
    """
    form.calc_velocity(data, sample)
    J = data.velocity_jacobian
    factors = form.factor(J)
    if factors is None:
        raise SingularJacobianError("singular velocity-problem Jacobian",
                                    rows=singular_rows(J, form.row_names), q=data.q,
                                    time=sample.t)
    rhs = -data.phi_t
    v = form.solve(factors, rhs)
    res_v = _residual(J, v, rhs)
    form.calc_gamma(data, v, sample)
    a = form.solve(factors, data.gamma)
    res_a = _residual(J, a, data.gamma)
    return (VelocityResult(v, res_v, linear_converged(res_v, rhs)),
            AccelerationResult(a, res_a, linear_converged(res_a, data.gamma)))


def velocity_at(form: Formulation, data: FormulationData, q: np.ndarray,
                sample: MotionSample) -> np.ndarray:
    """v solving the velocity system at (q, t), q off the position constraints allowed (the
    stages of an integrator)."""
    form.update(data, q, sample)
    if not form.separate_velocity:  # the velocity system is the position system's Φ_q
        form.calc_position(data, sample)
    form.calc_velocity(data, sample)
    factors = form.factor(data.velocity_jacobian)
    if factors is None:
        raise SingularJacobianError("singular velocity-problem Jacobian at an integrator stage",
                                    rows=singular_rows(data.velocity_jacobian, form.row_names),
                                    q=q, time=sample.t)
    return form.solve(factors, -data.phi_t)
