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

The solver pieces, one of each, work on this interface (:mod:`robotnik_pin.core.solvers`):
``newton`` (the position problem), ``solve_rates`` (velocity and acceleration with one
factorisation), ``solve_block`` (both for a block of configurations), ``velocity_at`` (integrator
stages), ``ground_reach`` (the one diagnosis of a wheel that cannot reach the ground). The one
simulate loop (:func:`robotnik_pin.core.trajectory.simulate_to`) drives any formulation through
``initial_guess``, ``grid_inputs``, ``solve_block`` and ``table_builder``, in blocks of up to
``max_block`` configurations.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np
from scipy.linalg import lapack

from robotnik_pin.motion.modes import MotionGrid, MotionSample

if TYPE_CHECKING:
    from robotnik_pin.motion.modes import MotionGrid

__all__ = ["GRID_FIELDS", "SUSPICIOUS_PIVOTS", "BlockData", "BlockRates", "Formulation",
           "FormulationData", "TableBuilder", "factor_all", "grid_rows"]

#: LU pivots spread by more than this factor: :meth:`Formulation.factor` estimates the condition.
SUSPICIOUS_PIVOTS = 1e8


class FormulationData:
    """The buffers of one formulation at one configuration (``Formulation.create_data``).

    Attributes:
        q: The configuration last passed to :meth:`Formulation.calc` (a copy).
        phi: Φ of the position system (m,). Formulations may rebind these attributes to their
            own buffers (valid until their next ``calc``).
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


_NONE = np.zeros(0, dtype=int)


class BlockData:
    """The buffers of one formulation at a block of configurations (:meth:`Formulation.create_block_data`).

    Attributes:
        datas: One :class:`FormulationData` per configuration of the block, for the default
            block methods (which loop over the single-configuration ones); empty when the
            formulation keeps its block state in ``extra``.
        active: Indices in the block of the configurations last passed to
            :meth:`Formulation.update_block` (in that order).
        extra: Formulation-specific block state (e.g. the paper's batched kinematics).
    """

    def __init__(self, datas: list[FormulationData] | None = None) -> None:
        self.datas: list[FormulationData] = [] if datas is None else datas
        self.active: np.ndarray = _NONE
        self.extra: dict[str, Any] = {}


@dataclass(frozen=True)
class BlockRates:
    """Velocities and accelerations of a block of n solved configurations.

    Attributes:
        v: (n, nv) velocities (solutions of Φ_q,v·v = −Φ_t).
        a: (n, nv) accelerations (solutions of Φ_q,v·a = γ).
        velocity_residual: ‖Φ_q,v·v + Φ_t‖∞ (n,).
        acceleration_residual: ‖Φ_q,v·a − γ‖∞ (n,).
    """

    v: np.ndarray
    a: np.ndarray
    velocity_residual: np.ndarray
    acceleration_residual: np.ndarray


class TableBuilder(Protocol):
    """The 17-point table of a formulation, chunk by chunk (:meth:`Formulation.table_builder`).

    The loop calls :meth:`keep` for each configuration of a block as it is solved, at the rows
    the configurations will take in the chunk; a block may run past the chunk's end by up to
    ``block − 1`` rows. After the table of a chunk's first n rows, the builder moves the rows
    n … n + block − 2 to 0 … block − 2, where the next chunk's first configurations are then.
    """

    def keep(self, row: int, block: BlockData, i: int, count: int) -> None:
        """Keep what the table needs of configurations i … i + count − 1 of ``block``, just
        solved, in rows ``row`` … (< rows + block − 1): from the block's state, or (count 1) from
        the formulation's state at the configuration's (q, v) where the rates went one
        configuration at a time."""

    def __call__(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The (n, 3, 17, 6) table of the chunk's first n configurations (q, v, a: (n, nq),
        (n, nv), (n, nv))."""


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
    #: Largest block of configurations the simulate loop solves at once (1: one at a time, each
    #: predicted from the one before).
    max_block: int = 1
    #: The simulate loop doubles its blocks while Newton's worst configuration takes at most
    #: this many iterations, and halves them where it takes two more.
    block_growth_iterations: int = 1

    @abstractmethod
    def initial_guess(self, sample: MotionSample) -> np.ndarray:
        """A configuration (nq,) near the solution at the first time of a run."""

    @abstractmethod
    def table_builder(self, times: np.ndarray, rows: int, block: int) -> TableBuilder:
        """The table of a run on ``times``, in chunks of up to ``rows`` configurations solved in
        blocks of up to ``block``."""

    def grid_inputs(self, grid: MotionGrid, start: int, m: int) -> Any:
        """The inputs of the block of grid rows ``start`` … ``start + m − 1``: the grid's rows
        (views) where the formulation's block methods are batched (:attr:`batched_blocks`) and
        m > 1, else their samples (:meth:`inputs_of`)."""
        if not self.batched_blocks or m == 1:
            return self.inputs_of([grid.row(start + i) for i in range(m)])
        return grid_rows(grid, slice(start, start + m))

    @property
    def batched_blocks(self) -> bool:
        """The block methods read a grid of the block's rows (:meth:`grid_inputs`); False by
        default (they loop over the single-configuration methods, one sample each)."""
        return False

    @abstractmethod
    def update(self, data: FormulationData, q: np.ndarray, sample: MotionSample) -> None:
        """Move ``data`` to (q, t): ``data.q`` and the formulation's state there (its kinematics),
        which every ``calc_*`` then reads."""

    @abstractmethod
    def calc_position(self, data: FormulationData, sample: MotionSample) -> None:
        """Φ and Φ_q of the position system at ``data.q`` into ``data``."""

    @abstractmethod
    def calc_scale(self, data: FormulationData, sample: MotionSample) -> None:
        """The row scales of Φ at ``data.q`` into ``data.scale`` (asked for only when the absolute
        tolerance alone does not pass)."""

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

    def factor(self, data: FormulationData, *, velocity: bool = False,
               check: bool = False) -> tuple[Any, float]:
        """Factors of the position system's Φ_q (or, with ``velocity``, of Φ_q,v) at ``data``,
        for :meth:`solve`, and the reciprocal condition number of the factored matrix.

        The default factors the dense ``data.jacobian`` (``data.velocity_jacobian``) by LAPACK
        getrf. The reciprocal condition (1-norm estimate, getcon) is computed when ``check`` or
        when the pivots look suspicious (spread by more than :data:`SUSPICIOUS_PIVOTS`); else it is
        1. Returns ``(None, 0.0)`` when getrf finds an exact zero pivot.
        """
        J = data.velocity_jacobian if velocity else data.jacobian
        lu, piv, info = lapack.dgetrf(J)
        if info != 0:
            return None, 0.0
        if not check:
            pivots = np.abs(np.diagonal(lu))
            check = not pivots.min() * SUSPICIOUS_PIVOTS > pivots.max()
        rcond = float(lapack.dgecon(lu, float(np.abs(J).sum(axis=0).max()), "1")[0]) if check \
            else 1.0
        return (lu, piv), rcond

    def solve(self, factors: Any, rhs: np.ndarray) -> np.ndarray:
        """x with Φ_q·x = rhs from :meth:`factor`'s factors."""
        x, _ = lapack.dgetrs(factors[0], factors[1], rhs)
        return x

    def matvec(self, data: FormulationData, x: np.ndarray, *, velocity: bool = False) -> np.ndarray:
        """Φ_q·x (or Φ_q,v·x) at ``data``: the linear solves' residual checks."""
        return (data.velocity_jacobian if velocity else data.jacobian) @ x

    def jacobian_matrix(self, data: FormulationData, *, velocity: bool = False) -> np.ndarray:
        """The dense Φ_q (or Φ_q,v) at ``data`` (rows × nv), for diagnoses and results."""
        return data.velocity_jacobian if velocity else data.jacobian

    # ------------------------------------------------------------------------------------------
    # Block methods: a block of k independent configurations, what the one Newton
    # (:func:`~robotnik_pin.core.solvers.newton_block`) calls. The defaults loop over the
    # single-configuration methods above, one FormulationData per configuration; a formulation
    # with batched internals overrides them (the paper's).
    # ------------------------------------------------------------------------------------------
    def create_block_data(self, m: int) -> BlockData:
        """Buffers for a block of ``m`` configurations."""
        return BlockData([self.create_data() for _ in range(m)])

    def block_of(self, data: FormulationData) -> BlockData:
        """A block of one configuration whose buffers are ``data`` (left at the final iterate;
        made once per ``data``)."""
        block = data.extra.get("block_of")
        if block is None:
            block = data.extra["block_of"] = BlockData([data])
        return cast(BlockData, block)

    def inputs_of(self, samples: Sequence[MotionSample]) -> Any:
        """The inputs of a block from its samples (default: the list of samples)."""
        return list(samples)

    def block_sample(self, inputs: Any, i: int) -> MotionSample:
        """The sample of configuration ``i`` of a block's inputs (a row of a block's grid, or of
        a list of samples; for diagnoses and errors)."""
        if isinstance(inputs, MotionGrid):
            return inputs.row(i)
        return cast(MotionSample, inputs[i])

    def prepare_block(self, Q: np.ndarray, inputs: Any) -> np.ndarray:
        """The guesses (m, nq) made ready for Newton, e.g. the inputs' coordinates set (default:
        unchanged; ``Q`` is Newton's own copy and may be changed in place)."""
        del inputs
        return Q

    def update_block(self, block: BlockData, Q: np.ndarray, inputs: Any,
                     active: np.ndarray) -> None:
        """Move the configurations ``active`` (indices in the block) to Q (k, nq), row j that of
        configuration ``active[j]``, with Φ and Φ_q of the position system there.

        The default calls :meth:`calc` on each configuration's data in turn and keeps a copy of
        each Φ (a formulation may keep its state in buffers that the next ``calc`` overwrites:
        the later block methods re-``calc`` a configuration that is not the last one updated)."""
        block.active = active
        datas, extra = block.datas, block.extra
        extra["Q"], extra["inputs"] = Q, inputs
        if active.size == 1:
            i = int(active[0])
            data = datas[i]
            self.calc(data, Q[0], inputs[i])
            extra["phi"], extra["current"] = data.phi[None], 0
            return
        phi = []
        for j, i in enumerate(active.tolist()):
            self.calc(datas[i], Q[j], inputs[i])
            phi.append(datas[i].phi.copy())
        extra["phi"], extra["current"] = np.array(phi), active.size - 1

    def _data_of(self, block: BlockData, j: int) -> FormulationData:
        """Active configuration ``j``'s data, its state reloaded (:meth:`calc`) if another one
        was updated since."""
        extra = block.extra
        if extra["current"] == j and len(block.datas) == 1:
            return block.datas[0]
        i = int(block.active[j])
        data = block.datas[i]
        if extra["current"] != j:
            self.calc(data, extra["Q"][j], extra["inputs"][i])
            extra["current"] = j
        return data

    def residual_block(self, block: BlockData, inputs: Any) -> np.ndarray:
        """Φ (k, rows) of the active configurations (valid until the next update)."""
        del inputs
        return cast(np.ndarray, block.extra["phi"])

    def scale_block(self, block: BlockData, inputs: Any) -> np.ndarray:
        """Row scales (k, rows) of the active configurations."""
        if len(block.datas) == 1:  # a block of one (block_of)
            data = block.datas[0]
            self.calc_scale(data, inputs[0])
            return data.scale[None]
        scales = []
        for j in range(block.active.size):
            data = self._data_of(block, j)
            self.calc_scale(data, inputs[int(block.active[j])])
            scales.append(data.scale)
        return scales[0][None] if len(scales) == 1 else np.array(scales)

    def factor_block(self, block: BlockData, rows: np.ndarray,
                     check: Sequence[bool]) -> tuple[Any, Sequence[float] | np.ndarray]:
        """:meth:`factor` of the position system at the active configurations ``rows`` (indices
        into the active ones), estimating the condition where ``check``: the factors (for
        :meth:`solve_block`) and the reciprocal conditions (len(rows),), 0 at an exact zero pivot."""
        if rows.size == 1:
            f, rc = self.factor(self._data_of(block, int(rows[0])), check=bool(check[0]))
            return [f], [rc]
        factors, rcond = [], np.empty(rows.size)
        for r, (j, c) in enumerate(zip(rows.tolist(), check, strict=True)):
            f, rcond[r] = self.factor(self._data_of(block, j), check=bool(c))
            factors.append(f)
        return factors, rcond

    def solve_block(self, factors: Any, rhs: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """x (k', nv) with Φ_q·x = rhs (k', rows) for the factored configurations ``rows``
        (indices into :meth:`factor_block`'s)."""
        if rows.size == 1:
            return self.solve(factors[int(rows[0])], rhs[0])[None]
        return np.array([self.solve(factors[r], b) for r, b in zip(rows.tolist(), rhs,
                                                                  strict=True)])

    def integrate_block(self, Q: np.ndarray, dQ: np.ndarray) -> np.ndarray:
        """Q ⊕ dQ row by row (k, nq)."""
        if Q.shape[0] == 1:
            return self.integrate(Q[0], dQ[0])[None]
        return np.array([self.integrate(q, dq) for q, dq in zip(Q, dQ, strict=True)])

    def jacobian_block(self, block: BlockData, j: int) -> np.ndarray:
        """The dense Φ_q (rows × nv) of active configuration ``j`` (for diagnoses and results)."""
        return self.jacobian_matrix(self._data_of(block, j))

    def rates_block(self, block: BlockData, result: Any, inputs: Any, n: int, *,
                    jacobians: bool = False) -> BlockRates | None:
        """Batched velocities and accelerations of the first ``n`` configurations of a block that
        :func:`~robotnik_pin.core.solvers.newton_block` solved (``result``, a ``BlockResult``),
        raising their errors; None (the default): none, the solver solves them one at a time
        (:func:`~robotnik_pin.core.solvers.solve_block`)."""
        del block, result, inputs, n, jacobians
        return None

    def contact_rows(self, wheels: dict[int, tuple[float, float]]) -> list[str]:
        """The rows that put the wheels on the ground (named in a GroundReachError; default: the
        rows named ``contact…``)."""
        del wheels
        return [n for n in self.row_names if n.startswith("contact")]

    def check_limits(self, q: np.ndarray, t: float) -> None:
        """Raise GroundReachError when a solved q leaves the joints' ranges (default: none)."""
        del q, t

    def unreachable_wheels(self, sample: MotionSample) -> dict[int, tuple[float, float]]:
        """Wheels that cannot touch the ground at the sample's chassis pose
        (:func:`~robotnik_pin.core.solvers.ground_reach`); ``{}`` when the formulation cannot tell."""
        del sample
        return {}


#: The fields of a MotionGrid, in order.
GRID_FIELDS = tuple(f.name for f in dataclasses.fields(MotionGrid))


def grid_rows(grid: MotionGrid, rows: slice | np.ndarray) -> MotionGrid:
    """The rows ``rows`` of a motion grid (views for a slice)."""
    parts = (getattr(grid, f) for f in GRID_FIELDS)
    return MotionGrid(*(None if v is None else v[rows] for v in parts))  # type: ignore[arg-type]


def factor_all(jac: np.ndarray, check: Sequence[bool]) -> tuple[list[Any], np.ndarray]:
    """getrf of each matrix of ``jac`` (k, n, n); the reciprocal condition (getcon) where
    ``check`` or where the pivots spread by more than SUSPICIOUS_PIVOTS, else 1; 0 and None at an
    exact zero pivot."""
    k = jac.shape[0]
    factors: list[Any] = [None] * k
    rcond = np.ones(k)
    lus = np.zeros_like(jac)
    for i, J in enumerate(jac):
        lu, piv, info = lapack.dgetrf(J)
        if info != 0:
            rcond[i] = 0.0
            continue
        lus[i] = lu
        factors[i] = (lu, piv)
    pivots = np.abs(np.diagonal(lus, axis1=1, axis2=2))
    need = np.asarray(check, dtype=bool) | ~(pivots.min(axis=1) * SUSPICIOUS_PIVOTS
                                             > pivots.max(axis=1))
    if need.any():
        norms = np.abs(jac).sum(axis=1).max(axis=1)  # 1-norms
        for i in np.flatnonzero(need).tolist():
            if factors[i] is not None:
                rcond[i] = float(lapack.dgecon(factors[i][0], float(norms[i]), "1")[0])
    return factors, rcond
