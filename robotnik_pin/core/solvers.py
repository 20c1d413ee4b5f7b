"""The solver pieces, one of each, for every formulation (:mod:`robotnik_pin.core.formulation`).

- :func:`newton_block` — the one Newton: Newton–Raphson on the formulation's manifold for a block
  of independent configurations, Φ_q(q_i)·Δ = −Φ(q_i), q_{i+1} = q_i ⊕ Δ (the formulation's
  ``integrate_block``), until |Φ_i| ≤ tol + c·ε·scale_i for every row (quadratic convergence; the
  scale term keeps the test meaningful at any distance); :func:`newton` is it on a block of one.
- :func:`solve_rates` — the velocity Φ_q,v·v = −Φ_t and the acceleration Φ_q,v·a = γ with one
  factorisation of Φ_q,v; :func:`velocity_at` — the velocity alone at any q (integrator stages).
- :func:`solve_block` — a block of configurations solved whole: :func:`newton_block`, then the
  velocities and accelerations (:class:`BlockRates`; the formulation's batched
  :meth:`~robotnik_pin.core.formulation.Formulation.rates_block`, or :func:`solve_rates` one
  configuration at a time); what the one simulate loop (:mod:`robotnik_pin.core.trajectory`) calls.
- :func:`ground_reach` — the one diagnosis of a wheel that cannot reach the ground.

Each returns a small result: :class:`PositionResult`, or :class:`LinearResult` (the one result type
of the linear solves). Raising is opt-in for Newton (``raise_on_failure=True``), and the error
carries the configuration, the offending rows and the real reason: a stall at the round-off level,
a wheel that cannot reach the ground (with the evidence), a singular Jacobian, or plain
non-convergence.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NoReturn

import numpy as np
import pinocchio as pin

from robotnik_pin.core.formulation import BlockData, BlockRates, Formulation, FormulationData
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
    "EPS",
    "LINEAR_TOL",
    "ROUNDOFF",
    "ROUNDOFF_LEVEL",
    "AccelerationResult",
    "BlockRates",
    "BlockResult",
    "LinearResult",
    "PositionResult",
    "VelocityResult",
    "diagnose",
    "ground_message",
    "ground_reach",
    "largest_rows",
    "linear_converged",
    "newton",
    "newton_block",
    "raise_failure",
    "roundoff_level",
    "row_tolerance",
    "singular_rows",
    "solve_block",
    "solve_rates",
    "velocity_at",
]

#: Φ_q counts as singular above this condition number (1-norm estimate).
_COND_LIMIT = 1e12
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
class LinearResult:
    """Outcome of a linear solve Φ_q·x = rhs (one direct LU solve): the velocity problem
    (rhs = −Φ_t) or the acceleration problem (rhs = γ); the one result type of both.

    Attributes:
        x: The solution (nv,): the velocity v or the acceleration a.
        residual_norm: ‖Φ_q·x − rhs‖∞.
        converged: The residual is finite and ≤ LINEAR_TOL·(1 + ‖rhs‖∞).
        iterations: Always 1 (a direct LU solve).
    """

    x: np.ndarray
    residual_norm: float
    converged: bool = True
    iterations: int = 1

    @property
    def value(self) -> np.ndarray:
        """The solution, ``x``."""
        return self.x

    @property
    def v(self) -> np.ndarray:
        """The solution of a velocity problem, ``x``."""
        return self.x

    @property
    def a(self) -> np.ndarray:
        """The solution of an acceleration problem, ``x``."""
        return self.x


#: The velocity problem's result: a :class:`LinearResult` (``.v``).
VelocityResult = LinearResult
#: The acceleration problem's result: a :class:`LinearResult` (``.a``).
AccelerationResult = LinearResult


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


def _linear_residual(product: np.ndarray, rhs: np.ndarray) -> tuple[float, bool]:
    """‖Φ_q·x − rhs‖∞ from the product Φ_q·x, and :func:`linear_converged` of it."""
    r = product - rhs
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


def _fail(form: Formulation, phi: np.ndarray, scale: np.ndarray, result: PositionResult,
          sample: MotionSample, kind: str, reason: str, *, tol: float,
          roundoff: float) -> type[SolverError]:
    """Diagnose a failed solve from its final Φ and row scales: set ``result.message`` and
    ``result.rows``, and return the error class that :func:`raise_failure` raises.

    ``kind`` is ``"singular"``, ``"diverged"`` or ``"unconverged"``. In order:

    1. every row above its tolerance is at its round-off level: ConvergenceError saying so;
    2. the formulation's :meth:`Formulation.unreachable_wheels` finds a wheel whose tyre cannot
       touch the ground anywhere in its rocker's range: GroundReachError naming the wheel, its
       gap and the contact rows (:meth:`Formulation.contact_rows`);
    3. otherwise SingularJacobianError (``"singular"``, rows of the left null vector) or
       ConvergenceError (the rows furthest above their tolerance).
    """
    names = form.row_names
    msg, rows, at_roundoff = diagnose(phi, scale, tol, names, reason, roundoff=roundoff)
    err: type[SolverError] = ConvergenceError
    if kind == "singular" and not at_roundoff:
        err, rows = SingularJacobianError, result.rows
    wheels = {} if at_roundoff else form.unreachable_wheels(sample)
    if wheels:
        err = GroundReachError
        contact = form.contact_rows(wheels)
        msg = f"{ground_message(wheels)} ({msg})"
        rows = contact + [r for r in rows if r not in contact]
    result.message, result.rows = msg, rows
    return err


def raise_failure(result: PositionResult, error: type[SolverError], t: float) -> NoReturn:
    """Raise ``error`` for a failed :class:`PositionResult` (its message, rows, q, history)."""
    raise error(result.message, q=result.q, rows=result.rows, history=result.history, time=t)


@dataclass
class BlockResult:
    """Outcome of :func:`newton_block` on a block of m configurations.

    Attributes:
        positions: One :class:`PositionResult` per configuration, in the block's order.
        checked: Per configuration, True where Φ_q's condition was estimated at the configuration's
            neighbourhood (Newton iterated: the estimate is taken at the first step), False where
            the guess already met the tolerance.
        errors: Per configuration, the error class of its failure (None where converged):
            :func:`raise_failure` raises it.
    """

    positions: list[PositionResult]
    checked: list[bool]
    errors: list[type[SolverError] | None]

    def first_failure(self) -> int:
        """Index of the earliest configuration that did not converge (m if none)."""
        return next((i for i, e in enumerate(self.errors) if e is not None), len(self.errors))

    def raise_for(self, i: int, t: float) -> NoReturn:
        """Raise configuration ``i``'s error (it failed) at time ``t`` (s)."""
        error = self.errors[i]
        if error is None:
            raise AssertionError("raise_for a converged configuration")  # pragma: no cover
        raise_failure(self.positions[i], error, t)


def _norms(phi: np.ndarray) -> list[float]:
    """‖Φ‖∞ of each row of a block (k, rows); a block of one on Python floats."""
    if phi.shape[0] == 1:
        return [_max_abs(phi[0])]
    return np.abs(phi).max(axis=1).tolist()


def _all_within(phi: np.ndarray, scale: np.ndarray, tol: float, roundoff: float) -> list[bool]:
    """Per configuration of a block: every |Φ_i| ≤ tol + c·ε·scale_i (:func:`row_tolerance`)."""
    if phi.shape[0] == 1:
        return [_within(phi[0], scale[0], tol, roundoff)]
    return (np.abs(phi) <= row_tolerance(scale, tol, roundoff)).all(axis=1).tolist()


def newton_block(form: Formulation, block: BlockData, Q0: np.ndarray, inputs: Any, *,
                 tol: float = 1e-12, roundoff: float = ROUNDOFF, max_iterations: int = 25,
                 jacobians: bool = True) -> BlockResult:
    """Newton–Raphson for Φ(q, t) = 0 on a block of m independent configurations at once.

    The one Newton of the package (:func:`newton` is this with m = 1). ``Q0`` (m, nq) are the
    guesses, ``inputs`` the block's inputs in the formulation's form
    (:meth:`Formulation.inputs_of`); the formulation first prepares the guesses
    (:meth:`Formulation.prepare_block`, e.g. the paper's DOF set to θ(t)). Every iteration
    updates the configurations still active (:meth:`Formulation.update_block`), takes their Φ,
    and, only where the absolute test ‖Φ‖∞ ≤ tol fails, their row scales; a configuration
    converges when |Φ_i| ≤ tol + c·ε·scale_i for every row (:func:`row_tolerance`). The others
    stop on a non-finite Φ, on the iteration cap, or on divergence (‖Φ‖∞ above 1e3 times its
    first value after three steps); the rest are factored together
    (:meth:`Formulation.factor_block`), the reciprocal condition (1-norm estimate) taken at the
    first iteration or where ‖Φ‖∞ > 1e-6 (and where the pivots look suspicious); above 1e12 a Φ_q
    counts as singular. The steps Φ_q·Δ = −Φ (:meth:`Formulation.solve_block`) move the rest,
    q ⊕ Δ (:meth:`Formulation.integrate_block`).

    Failures are diagnosed by :func:`_fail` (round-off stall, a wheel that cannot reach the
    ground, singular, divergence or no convergence; a failure behind which the 2-norm
    condition of Φ_q exceeds 1e12 counts as singular) but not raised:
    :meth:`BlockResult.raise_for` raises them.

    Args:
        form: The formulation.
        block: Its block buffers (:meth:`Formulation.create_block_data`, or
            :meth:`Formulation.block_of` one :class:`FormulationData`).
        Q0: Guesses (m, nq).
        inputs: The block's inputs (:meth:`Formulation.inputs_of`).
        tol: Absolute tolerance, the floor of every row's.
        roundoff: c of :func:`row_tolerance`; 0 leaves ``tol`` alone.
        max_iterations: Largest number of Newton steps.
        jacobians: Give each :class:`PositionResult` a copy of its final Φ_q (dense).

    Returns:
        A :class:`BlockResult`.
    """
    block.extra.clear()  # a fresh solve: nothing of an earlier block's (the buffers are reused)
    Q = form.prepare_block(np.array(Q0, dtype=float), inputs)
    m = Q.shape[0]
    positions: list[Any] = [None] * m
    errors: list[type[SolverError] | None] = [None] * m
    checked = [False] * m
    history: list[list[float]] = [[]] if m == 1 else [[] for _ in range(m)]
    active = _RANGES[m] if m < len(_RANGES) else np.arange(m)
    for it in range(max_iterations + 1):
        form.update_block(block, Q, inputs, active)
        phi = form.residual_block(block, inputs)
        norms = _norms(phi)
        scale = None
        conv: list[bool] | None = None  # None: every configuration meets the absolute test
        if max(norms) > tol or not math.isfinite(sum(norms)):
            # the row scales only where the absolute test does not suffice
            scale = form.scale_block(block, inputs)
            conv = _all_within(phi, scale, tol, roundoff)
            for j, n in enumerate(norms):
                conv[j] = n <= tol or (conv[j] and math.isfinite(n))
        go: list[int] = []
        for j, i in enumerate(active.tolist()):
            h = history[i]
            norm = norms[j]
            h.append(norm)
            if conv is None or conv[j]:
                positions[i] = PositionResult(Q[j], True, it, norm, h,  # Q: never changed
                                              form.jacobian_block(block, j).copy()
                                              if jacobians else None)
                checked[i] = it > 0
                continue
            if math.isfinite(norm) and it < max_iterations and not (
                    it >= 3 and norm > 1e3 * max(h[0], tol)):
                go.append(j)
                continue
            assert scale is not None
            if not math.isfinite(norm):
                kind, reason = "unconverged", "residual is not finite"
            elif it == max_iterations:
                kind, reason = "unconverged", (f"no convergence in {max_iterations} iterations "
                                               f"(‖Φ‖∞ = {norm:.3e})")
            else:
                kind, reason = "diverged", (f"Newton diverged (‖Φ‖∞ grew from {h[0]:.3e} to "
                                            f"{norm:.3e})")
            J = form.jacobian_block(block, j).copy()
            positions[i] = res = PositionResult(Q[j].copy(), False, it, norm, h,
                                                J if jacobians else None)
            errors[i] = _failure(form, J, phi[j].copy(), scale[j].copy(), res,
                                 form.block_sample(inputs, i), kind, reason, tol, roundoff)
        if not go:
            break
        sel = _RANGES[len(go)] if len(go) == active.size and len(go) < len(_RANGES) \
            else np.array(go)
        # the condition (a getcon estimate) at the first step, far from the solution, or where
        # the pivots look suspicious; above 1e12 Φ_q counts as singular
        check = [True] * len(go) if it == 0 else [norms[j] > 1e-6 for j in go]
        factors, rcond = form.factor_block(block, sel, check)
        step: list[int] = []
        for r, j in enumerate(go):
            rc = float(rcond[r])
            if rc >= 1.0 / _COND_LIMIT:
                step.append(r)
                continue
            i = int(active[j])
            J = form.jacobian_block(block, j).copy()
            cond = math.inf if rc == 0.0 else 1.0 / rc
            positions[i] = res = PositionResult(Q[j].copy(), False, it, norms[j], history[i],
                                                J if jacobians else None,
                                                rows=singular_rows(J, form.row_names))
            if scale is None:
                scale = form.scale_block(block, inputs)
            errors[i] = _failure(form, J, phi[j].copy(), scale[j].copy(), res,
                                 form.block_sample(inputs, i), "singular",
                                 f"singular constraint Jacobian (condition number ≈ {cond:.3e}, "
                                 f"rows {', '.join(res.rows)})", tol, roundoff)
        if not step:
            break
        if len(step) < active.size:
            rows = np.array(step)
            moving = sel[rows]
            dQ = form.solve_block(factors, -phi[moving], rows)
            Q = form.integrate_block(Q[moving], dQ)
            active = active[moving]
        else:
            Q = form.integrate_block(Q, form.solve_block(factors, -phi, sel))
    return BlockResult(positions, checked, errors)


#: np.arange(m) for small m (the active set of a fresh block).
_RANGES = [np.arange(m) for m in range(65)]


def _failure(form: Formulation, J: np.ndarray, phi: np.ndarray, scale: np.ndarray,
             res: PositionResult, sample: MotionSample, kind: str, reason: str, tol: float,
             roundoff: float) -> type[SolverError]:
    """:func:`_fail` of a configuration of :func:`newton_block` at its final iterate (Φ_q ``J``,
    Φ, row scales); a non-singular failure behind which the 2-norm condition of Φ_q exceeds 1e12
    counts as singular."""
    if kind != "singular" and math.isfinite(res.residual_norm):  # a singular Φ_q behind it?
        cond = _condition(J)
        if not np.isfinite(cond) or cond > _COND_LIMIT:
            res.rows = singular_rows(J, form.row_names)
            kind, reason = "singular", (f"{reason}; singular constraint Jacobian (condition "
                                        f"number {cond:.3e}, rows {', '.join(res.rows)})")
    return _fail(form, phi, scale, res, sample, kind, reason, tol=tol, roundoff=roundoff)


def newton(form: Formulation, data: FormulationData, q0: np.ndarray, sample: MotionSample, *,
           tol: float = 1e-12, roundoff: float = ROUNDOFF, max_iterations: int = 25,
           raise_on_failure: bool = False) -> PositionResult:
    """Newton–Raphson for Φ(q, t) = 0 from the guess ``q0``, on the formulation's manifold:
    :func:`newton_block` on a block of one.

    Converged when every row satisfies |Φ_i| ≤ tol + c·ε·scale_i
    (:func:`row_tolerance`; the scales are asked for only when the absolute test fails). Each step
    factors Φ_q once (:meth:`Formulation.factor`); the condition is estimated at the first step,
    where ‖Φ‖∞ > 1e-6 or where the pivots look suspicious; above 1e12 Φ_q counts as singular. On
    return ``data`` holds Φ and Φ_q at the final iterate (:meth:`Formulation.block_of`);
    ``PositionResult.jacobian`` is a copy of that Φ_q.

    Raises (only with ``raise_on_failure``):
        SingularJacobianError, GroundReachError, ConvergenceError: see :func:`_fail`.
    """
    out = newton_block(form, form.block_of(data), np.asarray(q0)[None],
                       form.inputs_of([sample]), tol=tol, roundoff=roundoff,
                       max_iterations=max_iterations)
    if raise_on_failure and out.errors[0] is not None:
        out.raise_for(0, sample.t)
    return out.positions[0]


def solve_rates(form: Formulation, data: FormulationData, sample: MotionSample, *,
                check: bool = True) -> tuple[LinearResult, LinearResult]:
    """Velocity and acceleration at ``data.q`` (after a converged :func:`newton`), one factoring.

    Φ_q,v·v = −Φ_t, then γ at (q, v) and Φ_q,v·a = γ, with one factorisation of Φ_q,v.

    Args:
        check: Estimate the condition of Φ_q,v (skip it only where Newton just checked Φ_q at
            this configuration's neighbourhood and the systems are one).

    Raises:
        SingularJacobianError: Φ_q,v is singular (condition above 1e12): e.g. a rocker at its
            reach limit, or velocity-level rows that do not fix the motion.
    """
    form.calc_velocity(data, sample)
    factors, rcond = form.factor(data, velocity=True, check=check)
    if factors is None or not rcond >= 1.0 / _COND_LIMIT:
        J = form.jacobian_matrix(data, velocity=True)
        cond = math.inf if factors is None or rcond == 0.0 else 1.0 / rcond
        raise SingularJacobianError(
            f"singular Jacobian of the velocity problem (condition number ≈ {cond:.3e})",
            rows=singular_rows(J, form.row_names), q=data.q, time=sample.t)
    rhs = -data.phi_t
    v = form.solve(factors, rhs)
    res_v, ok_v = _linear_residual(form.matvec(data, v, velocity=True), rhs)
    form.calc_gamma(data, v, sample)
    a = form.solve(factors, data.gamma)
    res_a, ok_a = _linear_residual(form.matvec(data, a, velocity=True), data.gamma)
    return LinearResult(v, res_v, ok_v), LinearResult(a, res_a, ok_a)


def solve_block(form: Formulation, block: BlockData, Q0: np.ndarray, inputs: Any, *,
                tol: float = 1e-12, max_iterations: int = 25, jacobians: bool = False,
                keep: Callable[[int, int], None] | None = None
                ) -> tuple[BlockResult, BlockRates]:
    """Position, velocity and acceleration of a block of m independent configurations.

    :func:`newton_block` from the guesses ``Q0`` (m, nq), then the rates of the configurations
    before the first failure: the formulation's batched :meth:`Formulation.rates_block` where it
    has one (the paper's), else, one configuration at a time, :meth:`Formulation.check_limits`
    and :func:`solve_rates` (the condition is estimated where the LU pivots look suspicious,
    :meth:`Formulation.factor`). Errors are raised for the earliest configuration at fault: its
    rates' errors (a joint beyond its limits, a singular Φ_q,v), then Newton's.

    Args:
        form, block, Q0, inputs, tol, max_iterations: As :func:`newton_block`.
        jacobians: Ask the batched rates for Φ_q at the solutions (``BlockRates.jacobians``).
        keep: Called as ``keep(i, 1)`` right after configuration i's rates when they are solved
            one at a time, while the formulation's state is at (q_i, v_i) (the Pinocchio table's
            frames), or as ``keep(0, n)`` after the batched rates.

    Returns:
        (Newton's :class:`BlockResult`, the :class:`BlockRates` of the whole block).

    Raises:
        SolverError subclasses: see :func:`newton_block` and :func:`solve_rates`.
    """
    res = newton_block(form, block, Q0, inputs, tol=tol, max_iterations=max_iterations,
                       jacobians=False)
    n = res.first_failure()
    rates = form.rates_block(block, res, inputs, n, jacobians=jacobians)
    if rates is not None and keep is not None:
        keep(0, n)
    if rates is None:  # one configuration at a time
        m = len(res.positions)
        V, A = np.empty((n, form.nv)), np.empty((n, form.nv))
        rv, ra = np.empty(n), np.empty(n)
        for i in range(n):
            sample = form.block_sample(inputs, i)
            q = res.positions[i].q
            data = block.datas[i]
            if m > 1:  # the state of the last configuration Newton updated: reload i's
                form.calc(data, q, sample)
            form.check_limits(q, sample.t)
            vel, acc = solve_rates(form, data, sample, check=False)
            V[i], A[i], rv[i], ra[i] = vel.x, acc.x, vel.residual_norm, acc.residual_norm
            if keep is not None:
                keep(i, 1)
        rates = BlockRates(V, A, rv, ra)
    if n < len(res.positions):
        res.raise_for(n, form.block_sample(inputs, n).t)
    return res, rates


def velocity_at(form: Formulation, data: FormulationData, q: np.ndarray,
                sample: MotionSample) -> np.ndarray:
    """v solving the velocity system at (q, t), q off the position constraints allowed (the
    stages of an integrator)."""
    form.update(data, q, sample)
    if not form.separate_velocity:  # the velocity system is the position system's Φ_q
        form.calc_position(data, sample)
    form.calc_velocity(data, sample)
    factors, _ = form.factor(data, velocity=True)
    if factors is None:
        raise SingularJacobianError(
            "singular Jacobian of the velocity problem at an integrator stage",
            rows=singular_rows(form.jacobian_matrix(data, velocity=True), form.row_names),
            q=q, time=sample.t)
    return form.solve(factors, -data.phi_t)
