"""The paper's own formulation: 102 natural coordinates, 100 constraint equations.

The configuration is the paper's vector q ∈ R^102: the 17 significant points in order 1..17, each
with ``(x, y, z, φ, θ, ψ)`` (world frame, metres and radians). Variable ``6·(i − 1) + k`` (0-based) is
coordinate ``k`` of point ``i``; the two DOF are the rear-wheel spins θ6 = ``q[34]`` and
θ8 = ``q[46]``. Orientations: Z-Y-X, R = RotZ(φ)RotY(θ)RotX(ψ), for points 1–5 and 14–17; Z-X-Y,
R = RotZ(φ)RotX(ψ)RotY(θ), for the wheels 6–9 and the tyre points 10–13 (docs/paper-notes.md §1).

Φ(q, t) ∈ R^100 is grouped as the paper (rows 1-based, as the paper numbers Φ1..Φ100):

- (a) revolute pairs, Φ1–Φ40: per corner the rocker–wheel pair at B (Φ1–Φ20) and then the
  chassis–rocker pairs at C (Φ21–Φ40), each 3 rows "common point" + 2 rows "axes parallel";
- (b) contact points on the tyres, Φ41–Φ64: per wheel A = B − R·u (3) and its angles (3);
- (c) tyre–ground contact, Φ65–Φ80: per wheel the ground point on the tyre point (3) and one
  rolling row: x1 of the chassis (wheel 6), θ7 = θ6 (7), y1 of the chassis (8), θ9 = θ8 (9);
- (d) contact points on the ground, Φ81–Φ96: their heights (4) and their angles = 0 (12);
- (e) chassis motion, Φ97–Φ100: z1, yaw φ1 = heading(s), pitch θ1 = θ*(t), roll ψ1 = ψ*(t).

Every row, with its frames and signs, is derived in docs/paper-formulation.md. The physics is that of
the Pinocchio formulation (docs/kinematics.md): both give the same 17-point table to ~1e-12.

:class:`PaperFormulation` evaluates Φ, the analytic Jacobian Φ_q (100 × 102), Φ_t and
γ = −Φ̇_q·q̇ − 2Φ_qt·q̇ − Φ_tt, and solves the position (Newton–Raphson), velocity and acceleration
problems with the DOF columns eliminated (eqs. 29–31) and, before the LU, the 48 variables of
points 10–17 (a 52 × 52 system; docs/paper-formulation.md, "Solving"). Its kinematic functions
take a leading axis: :meth:`PaperFormulation.solve_block` solves a block of independent
configurations at once, :meth:`PaperFormulation.solve` one time step; :func:`simulate_paper`
solves the run in blocks of up to :data:`BLOCK` (docs/paper-formulation.md, "Blocks") and
returns the same
:class:`~robotnik_pin.core.trajectory.Trajectory` as :func:`~robotnik_pin.core.trajectory.simulate`, with
``q``, ``v``, ``a`` holding the (N, 102) vectors. The rank and conditioning of this system and of
the system as printed in the paper are analysed in :mod:`robotnik_pin.paper.analysis`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any, NoReturn, cast

import numpy as np
from scipy.linalg import lapack

from robotnik_pin.core.formulation import BlockData, BlockRates, Formulation, FormulationData
from robotnik_pin.core.points import COORDINATES, NUM_POINTS
from robotnik_pin.core.solvers import (
    ROUNDOFF,
    AccelerationResult,
    PositionResult,
    VelocityResult,
    ground_message,
    ground_reach,
    linear_converged,
    newton,
    singular_rows,
    solve_block,
)
from robotnik_pin.core.trajectory import (
    DEFAULT_CHUNK_SIZE,
    Trajectory,
    TrajectoryCollector,
    TrajectorySink,
    simulate_to,
)
from robotnik_pin.exceptions import (
    GroundReachError,
    InputError,
    SingularJacobianError,
    URDFError,
)
from robotnik_pin.motion.modes import MotionGrid, MotionSample, PathMotion
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import FlatTerrain
from robotnik_pin.util.rotations import angles_from_matrix, matrix_from_angles, wrap_to_pi

__all__ = [
    "BLOCK",
    "DOF_INDICES",
    "GROUPS",
    "NUM_EQUATIONS",
    "NUM_VARIABLES",
    "ROW_NAMES",
    "VARIABLE_NAMES",
    "EquationGroup",
    "PaperBlock",
    "PaperFormulation",
    "PaperRates",
    "PaperStep",
    "PaperSystem",
    "simulate_paper",
    "simulate_paper_to",
    "variable_index",
    "variable_names",
]

NUM_VARIABLES = 6 * NUM_POINTS  # 102
NUM_EQUATIONS = 100
_COND_LIMIT = 1e12


def variable_index(point: int, coordinate: str) -> int:
    """0-based index in q of ``coordinate`` (``x, y, z, phi, theta, psi``) of point 1..17."""
    if not 1 <= point <= NUM_POINTS or coordinate not in COORDINATES:
        raise InputError(f"no variable {coordinate!r} of point {point!r}", name="variable")
    return 6 * (point - 1) + COORDINATES.index(coordinate)


#: Names of the 102 variables, as the CSV columns: ``x_1, y_1, ..., psi_17``.
VARIABLE_NAMES = tuple(f"{c}_{i}" for i in range(1, NUM_POINTS + 1) for c in COORDINATES)


def variable_names() -> list[str]:
    """Names of the 102 variables in the formulation's order: ``x_1, y_1, z_1, phi_1, theta_1,
    psi_1, x_2, …, psi_17`` (point-major, coordinates x, y, z, φ, θ, ψ; m and rad).

    Name ``k`` is variable ``q[k]`` (0-based), as :func:`variable_index` gives it.
    """
    return list(VARIABLE_NAMES)


#: The DOF: spin θ of the rear wheels 6 and 8, q[34] and q[46] (0-based).
DOF_INDICES = (variable_index(6, "theta"), variable_index(8, "theta"))
_DOF = np.array(DOF_INDICES)
_DEP = np.array([i for i in range(NUM_VARIABLES) if i not in DOF_INDICES])


@dataclass(frozen=True)
class EquationGroup:
    """A group of rows of Φ, as the paper groups them.

    Attributes:
        key: The paper's letter, ``a`` … ``e``.
        title: What the rows express.
        start: 0-based index of the first row.
        count: Number of rows.
        printed: Where the paper prints these equations, and how they are read here.
    """

    key: str
    title: str
    start: int
    count: int
    printed: str

    @property
    def rows(self) -> tuple[int, int]:
        """(first, last) row, 1-based as the paper's Φ1..Φ100."""
        return self.start + 1, self.start + self.count

    @property
    def slice(self) -> slice:
        """0-based slice of the group's rows in Φ."""
        return slice(self.start, self.start + self.count)


GROUPS = (
    EquationGroup("a", "revolute pairs (8 × 5)", 0, 40,
                  "Φ1–Φ5 (pair B of rocker 2 and wheel 6), eqs. (3)–(5)"),
    EquationGroup("b", "contact points on the tyres (4 × 6)", 40, 24,
                  "Φ45–Φ50 (point 10 on wheel 6)"),
    EquationGroup("c", "tyre–ground contact (4 × 4)", 64, 16,
                  "Φ41–Φ44 (points 14 and 10, rolling of wheel 6), eqs. (6)–(8)"),
    EquationGroup("d", "contact points on the ground (16)", 80, 16, "eqs. (19)–(25)"),
    EquationGroup("e", "chassis motion of the driving mode (4)", 96, 4,
                  "eqs. (9)–(12) straight, (13)–(18) curve"),
)

# ----------------------------------------------------------------------------------------------
# Row layout (0-based). Corner k = 0..3: rocker 2+k, wheel 6+k, tyre point 10+k, ground 14+k.
# ----------------------------------------------------------------------------------------------
_K = np.arange(4)
_B_PT = 5 * _K[:, None] + np.arange(3)  # (4, 3)  p_r + R_r b − p_w
_B_AX = 5 * _K[:, None] + np.arange(3, 5)  # (4, 2)  (R_r k)·(R_w m_j)
_C_PT = 20 + _B_PT  # (4, 3)  p_1 + R_1 c − p_r − R_r c_r
_C_AX = 20 + _B_AX  # (4, 2)  (R_1 k)·(R_r m_j)
_T_PT = 40 + 6 * _K[:, None] + np.arange(3)  # (4, 3)  p_w − R u − p_c
_T_ANG = 40 + 6 * _K[:, None] + np.arange(3, 6)  # (4, 3)  e_w − e_c
_G_PT = 64 + 4 * _K[:, None] + np.arange(3)  # (4, 3)  p_g − p_c
_ROLL4 = 64 + 4 * _K + 3  # (4,) the 4th row of each contact pair
_ROW_X1, _ROW_ROLL7, _ROW_Y1, _ROW_ROLL9 = (int(r) for r in _ROLL4)
_D_Z = 80 + _K  # (4,)   z_g − z0
_D_ANG = 84 + 3 * _K[:, None] + np.arange(3)  # (4, 3)  e_g
_ROW_Z1, _ROW_YAW, _ROW_PITCH, _ROW_ROLL = 96, 97, 98, 99
_ROWS_XYZ1 = np.array([_ROW_X1, _ROW_Y1, _ROW_Z1])


def _row_names() -> tuple[str, ...]:
    names = [""] * NUM_EQUATIONS
    xyz, ang = ("x", "y", "z"), ("phi", "theta", "psi")
    for k in range(4):
        r, w, c, g = 2 + k, 6 + k, 10 + k, 14 + k
        for j in range(3):
            names[_B_PT[k, j]] = f"revolute_B{w}_{xyz[j]}"
            names[_C_PT[k, j]] = f"revolute_C{r}_{xyz[j]}"
            names[_T_PT[k, j]] = f"tyre_{c}_{xyz[j]}"
            names[_T_ANG[k, j]] = f"tyre_{c}_{ang[j]}"
            names[_G_PT[k, j]] = f"ground_{g}_{xyz[j]}"
            names[_D_ANG[k, j]] = f"ground_{g}_{ang[j]}"
        for j in range(2):
            names[_B_AX[k, j]] = f"revolute_B{w}_axis{j + 1}"
            names[_C_AX[k, j]] = f"revolute_C{r}_axis{j + 1}"
        names[_D_Z[k]] = f"ground_{g}_height"
    names[_ROW_X1], names[_ROW_Y1] = "chassis_x", "chassis_y"
    names[_ROW_ROLL7], names[_ROW_ROLL9] = "rolling_7", "rolling_9"
    names[_ROW_Z1], names[_ROW_YAW] = "chassis_z", "chassis_phi"
    names[_ROW_PITCH], names[_ROW_ROLL] = "chassis_theta", "chassis_psi"
    return tuple(names)


#: Names of the 100 rows, in order.
ROW_NAMES = _row_names()


# Elimination of points 10..17 (docs/paper-formulation.md, "Solving"): the 48 variables of the
# tyre and ground points are explicit in rows (b), the first three rows of each pair (c) and the
# angle rows (d); what remains is a 52 × 52 system in the 52 dependent variables of points 1..9.
_NY = 6 * 9  # variables of points 1..9
_YDEP = _DEP[_DEP < _NY]  # (52,) dependent variables of points 1..9
#: Rows of the reduced 52 × 52 system: (a), the rolling rows, (e) as they are, and in place of the
#: height rows (d) the z rows of (b) (restricted to points 1..9: n·A = z0 with A = B − R·u).
_S_ROWS = np.concatenate([np.arange(40), _ROLL4, np.arange(96, 100), _T_PT[:, 2]])
_S_FLAT = (_S_ROWS[:, None] * NUM_VARIABLES + _YDEP[None, :]).ravel()
_S_DOF_FLAT = (_S_ROWS[:, None] * NUM_VARIABLES + _DOF[None, :]).ravel()
_T_FLAT = (_T_PT.ravel()[:, None] * NUM_VARIABLES + np.arange(_NY)[None, :]).ravel()
_T_ROWS = _T_PT.ravel()
_TANG_ROWS = _T_ANG.ravel()
_G_ROWS = _G_PT.ravel()
_DANG_ROWS = _D_ANG.ravel()
_PC = (6 * (9 + _K)[:, None] + np.arange(3)).ravel()  # positions of the tyre points 10..13
_EC = _PC + 3  # their angles
_EW = (6 * (5 + _K)[:, None] + np.arange(3, 6)).ravel()  # angles of the wheels 6..9
_PG = _PC + 24  # positions of the ground points 14..17
_EG = _EC + 24  # their angles


def _pos(i: int) -> np.ndarray:
    return 6 * (i - 1) + np.arange(3)


def _ang(i: int) -> np.ndarray:
    return 6 * (i - 1) + np.arange(3, 6)


# Skew matrices: [w]× = w[..., _SK_IDX] * _SK_SGN. Cross products: a × b = (a ⊗ b)·ε, with the
# Levi-Civita symbol ε flattened to (9, 3): one broadcast product and one matrix product.
_SK_IDX = np.array([[0, 2, 1], [2, 0, 0], [1, 0, 0]])
_SK_SGN = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0
_EPS9 = _LEVI_CIVITA.reshape(3, 9).T.copy()


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (broadcast)."""
    p = a[..., :, None] * b[..., None, :]
    return p.reshape((*p.shape[:-2], 9)) @ _EPS9


def _skew(w: np.ndarray) -> np.ndarray:
    """[w]× (..., 3, 3), such that [w]×·v = w × v."""
    return w[..., _SK_IDX] * _SK_SGN


def _rotation_table() -> tuple[np.ndarray, np.ndarray]:
    """Factor indices (9, 18, 2, 3) and signs (9, 18, 2) of R (9 entries) and E (9 entries).

    Each entry of R (row-major) and of E (ω = E·ė, row-major) of a body is a sum of at most two
    signed products of three factors taken from F = (1, cφ, sφ, cθ, sθ, cψ, sψ). Bodies 1–5 use
    Z-Y-X, R = RotZ(φ)RotY(θ)RotX(ψ); bodies 6–9 Z-X-Y, R = RotZ(φ)RotX(ψ)RotY(θ).
    """
    o, cf, sf, ct, st, cp, sp = range(7)
    zyx = [
        [(1, cf, ct, o)], [(1, cf, st, sp), (-1, sf, cp, o)], [(1, cf, st, cp), (1, sf, sp, o)],
        [(1, sf, ct, o)], [(1, sf, st, sp), (1, cf, cp, o)], [(1, sf, st, cp), (-1, cf, sp, o)],
        [(-1, st, o, o)], [(1, ct, sp, o)], [(1, ct, cp, o)],
        [], [(-1, sf, o, o)], [(1, cf, ct, o)],
        [], [(1, cf, o, o)], [(1, sf, ct, o)],
        [(1, o, o, o)], [], [(-1, st, o, o)],
    ]
    zxy = [
        [(1, cf, ct, o), (-1, sf, sp, st)], [(-1, sf, cp, o)], [(1, cf, st, o), (1, sf, sp, ct)],
        [(1, sf, ct, o), (1, cf, sp, st)], [(1, cf, cp, o)], [(1, sf, st, o), (-1, cf, sp, ct)],
        [(-1, cp, st, o)], [(1, sp, o, o)], [(1, cp, ct, o)],
        [], [(-1, sf, cp, o)], [(1, cf, o, o)],
        [], [(1, cf, cp, o)], [(1, sf, o, o)],
        [(1, o, o, o)], [(1, sp, o, o)], [],
    ]
    idx = np.zeros((9, 18, 2, 3), dtype=int)
    sgn = np.zeros((9, 18, 2))
    for body in range(9):
        table = zyx if body < 5 else zxy
        for e, terms in enumerate(table):
            for k, (sign, *factors) in enumerate(terms):
                sgn[body, e, k] = sign
                idx[body, e, k] = factors
    return idx + 7 * np.arange(9)[:, None, None, None], sgn


_ROT_IDX, _ROT_SGN = _rotation_table()
#: Order of the elementary rotations of each body, as columns of E: Z-Y-X (φ, θ, ψ), Z-X-Y
#: (φ, ψ, θ). With ω_i = E_i·ė_i in that order, Ė·ė = ω₁ × ω₂ + (ω₁ + ω₂) × ω₃.
_ROT_ORDER = np.array([[0, 1, 2]] * 5 + [[0, 2, 1]] * 4)
_NINE = np.arange(9)
# flat indices in (9, 3, 3) of the second and third columns in rotation order, (2, 9, 3)
_ROT_LATER = (9 * _NINE[None, :, None] + 3 * _ROT_ORDER.T[1:, :, None] + np.arange(3))

# Body-fixed vectors, world images W = R_body·v (rows of the table built in __init__):
_V_C1 = slice(0, 4)  # C in the chassis frame (body 1)
_V_KC1 = slice(4, 8)  # rocker-joint axis in the chassis frame
_V_EZ = 8  # chassis e_z
_V_B = slice(9, 13)  # B in the rocker frames (bodies 2..5)
_V_CR = slice(13, 17)  # C in the rocker frames
_V_KBR = slice(17, 21)  # wheel-joint axis in the rocker frames
_V_MCR = 21  # 21..28: two vectors ⟂ the rocker-joint axis, rocker frames (j-major)
_V_KBW = slice(29, 33)  # wheel axis in the wheel frames (bodies 6..9)
_V_MBW = 33  # 33..40: two vectors ⟂ the wheel axis, wheel frames (j-major)
_V_BODY = np.array([0] * 9 + [1, 2, 3, 4] * 5 + [5, 6, 7, 8] * 3)
# Axis rows (16): row, vector a, vector b, body of a, body of b.
_AX_ROWS = np.concatenate([_B_AX.T.ravel(), _C_AX.T.ravel()])
_AX_A = np.concatenate([np.tile(np.arange(17, 21), 2), np.tile(np.arange(4, 8), 2)])
_AX_B = np.concatenate([_V_MBW + np.arange(8), _V_MCR + np.arange(8)])
_AX_WEIGHTS = np.array([1.0, 2.0, 1.0])[:, None, None]
_AX_BODIES = np.concatenate([_V_BODY[_AX_A], _V_BODY[_AX_B]])  # bodies of a, then of b
# Vectors whose −[w]×·E blocks enter Φ_q: B (4), C on the chassis (4), C on the rockers (4),
# chassis e_z (1), wheel axes (4).
_SKV = np.concatenate([np.arange(9, 13), np.arange(0, 4), np.arange(13, 17), [_V_EZ],
                       np.arange(29, 33)])


def _axis_of(joint: Any, where: str) -> np.ndarray:
    axes = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
    name = joint.shortname()
    if name not in axes:
        raise URDFError(f"{where}: expected a revolute joint about a principal axis, got {name}")
    e = np.zeros(3)
    e[axes[name]] = 1.0
    return e


def _perpendiculars(k: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3), m1 and m2 = m1 × k, completing the unit axis k."""
    ref = np.eye(3)[int(np.argmin(np.abs(k)))] if abs(k[0]) > 0.9 else np.eye(3)[0]
    m1 = ref - (ref @ k) * k
    m1 /= np.linalg.norm(m1)
    return np.array([m1, np.cross(m1, k)])


@dataclass
class _PathState:
    """Path quantities at the arc length s(q) = R(θ6 + θ8)/2 − s₀ (floats, or (n,) arrays and
    (n, 2) vectors for a block of configurations)."""

    s: Any
    G: np.ndarray  # (2,) point of the path (m)
    T: np.ndarray  # (2,) unit tangent
    N: np.ndarray  # (2,) unit left normal
    heading: Any
    kappa: Any
    dkappa: Any

    def take(self, rows: np.ndarray) -> _PathState:
        """The block's rows ``rows``."""
        return _PathState(*(getattr(self, f.name)[rows] for f in fields(self)))


@dataclass
class _Inputs:
    """The inputs of a block of n configurations, each field with a leading axis n: rows of a
    :class:`~robotnik_pin.motion.modes.MotionGrid`, or one :class:`MotionSample`."""

    t: np.ndarray  # (n,) s
    section: np.ndarray  # (n,) path-section index
    s: np.ndarray  # (n,) arc length of G (m)
    curvature: np.ndarray  # (n,) 1/m
    wheel_angles: np.ndarray  # (n, 2) θ6, θ8 (rad) and their derivatives:
    wheel_rates: np.ndarray
    wheel_accelerations: np.ndarray
    position: np.ndarray  # (n, 3) chassis CM target (m)
    euler: np.ndarray  # (n, 3) target Z-Y-X angles (rad) and their derivatives:
    euler_rate: np.ndarray
    euler_acceleration: np.ndarray

    def take(self, rows: np.ndarray) -> _Inputs:
        """The block's rows ``rows``."""
        return _Inputs(*(getattr(self, f.name)[rows] for f in fields(self)))

    @classmethod
    def of(cls, source: MotionGrid | MotionSample, start: int = 0,
           stop: int | None = None) -> _Inputs:
        """Rows ``start:stop`` of a grid, or a sample as a block of one."""
        if isinstance(source, MotionSample):
            return cls(np.array([source.t]), np.array([source.section]),
                       np.array([source.s]), np.array([source.curvature]),
                       *(np.asarray(getattr(source, f), float)[None] for f in _INPUT_VECTORS))
        rows = slice(start, stop)
        return cls(source.t[rows], source.section[rows], source.s_derivs[rows, 0],
                   source.curvature[rows], *(getattr(source, f)[rows] for f in _INPUT_VECTORS))


_INPUT_VECTORS = ("wheel_angles", "wheel_rates", "wheel_accelerations", "position", "euler",
                  "euler_rate", "euler_acceleration")


@dataclass
class _State:
    """Quantities of one configuration shared by Φ, Φ_q and Φ̇_q·q̇."""

    q: np.ndarray
    R: np.ndarray  # (9, 3, 3) rotations of bodies 1..9
    E: np.ndarray  # (9, 3, 3) rate matrices, ω = E·ė
    W: np.ndarray  # (41, 3) world images R_body·v of the body-fixed vectors (see _V_*)
    sn: np.ndarray  # (4,) n·a of the wheel axes a
    cn: np.ndarray  # (4,) √(1 − (n·a)²)
    u: np.ndarray  # (4, 3) unit vector from A to B in the wheel plane
    path: _PathState

    def take(self, rows: np.ndarray) -> _State:
        """The rows ``rows`` of a block's states."""
        return _State(self.q[rows], self.R[rows], self.E[rows], self.W[rows], self.sn[rows],
                      self.cn[rows], self.u[rows], self.path.take(rows))

    @staticmethod
    def join(parts: Sequence[_State]) -> _State:
        """The states of several blocks, one block."""
        path = _PathState(*(np.concatenate([getattr(p.path, f.name) for p in parts])
                            for f in fields(_PathState)))
        q, R, E, W, sn, cn, u = (np.concatenate([getattr(p, name) for p in parts])
                                 for name in ("q", "R", "E", "W", "sn", "cn", "u"))
        return _State(q, R, E, W, sn, cn, u, path)


@dataclass
class _LU:
    """LU factors (LAPACK getrf) of the transposed 52 × 52 system left by eliminating points
    10..17 from the reduced Jacobian: at a Newton iterate, or at a converged configuration, where
    the velocity and acceleration problems share them."""

    lu: np.ndarray
    piv: np.ndarray


@dataclass
class _Jac:
    """Φ_q of a block of n configurations in the pieces the solvers use (the full (n, 100, 102)
    matrices are built only where asked, :meth:`PaperFormulation._full`).

    ``S`` is overwritten by its LU factors when factored (:meth:`PaperFormulation._factor_block`).
    """

    vals: np.ndarray  # (n, 255) nonlinear entries, in the order of PaperFormulation._flat
    S: np.ndarray  # (n, 52, 52) the system left by eliminating points 10..17 (rows _S_ROWS)
    SD: np.ndarray  # (n, 52, 2) its DOF columns
    T: np.ndarray  # (n, 12, 54) rows (b) of the tyre points on the variables of points 1..9

    def take(self, rows: np.ndarray) -> _Jac:
        """The block's rows ``rows``."""
        return _Jac(self.vals[rows], self.S[rows], self.SD[rows], self.T[rows])


@dataclass(frozen=True)
class PaperStep:
    """The three problems solved at one time by :meth:`PaperFormulation.solve`.

    Attributes:
        position: Newton's result: ``q`` (102,), iterations, history of ‖Φ‖∞ and Φ_q (100, 102)
            at ``q`` (a copy).
        velocity: q̇ (102,) of eq. 30 and its residual.
        acceleration: q̈ (102,) of eq. 31 and its residual.
        rocker_angles: Joint angles (4,) of the rockers 2..5 from their rest angle (rad).
    """

    position: PositionResult
    velocity: VelocityResult
    acceleration: AccelerationResult
    rocker_angles: np.ndarray


@dataclass(frozen=True)
class PaperBlock:
    """A block of configurations solved by :meth:`PaperFormulation.solve_block`.

    Attributes:
        positions: Newton's results, one per configuration (``q`` (102,), iterations, history of
            ‖Φ‖∞; ``jacobian`` None: Φ_q is in ``rates``).
        rates: Their velocities, accelerations, rocker angles and Φ_q.
    """

    positions: list[PositionResult]
    rates: PaperRates


@dataclass(frozen=True)
class PaperRates(BlockRates):
    """Velocities and accelerations of a block of n configurations (:class:`PaperBlock`): the
    :class:`~robotnik_pin.core.formulation.BlockRates` of the paper's formulation.

    Attributes:
        v: q̇ (n, 102) of eq. 30 (m/s, rad/s).
        a: q̈ (n, 102) of eq. 31 (m/s², rad/s²).
        velocity_residual: ‖Φ_q q̇ + Φ_t‖∞ (n,).
        acceleration_residual: ‖Φ_q q̈ − γ‖∞ (n,).
        rocker_angles: Joint angles (n, 4) of the rockers 2..5 from their rest angle (rad).
        jacobian: Φ_q (n, 100, 102) at the configurations, if asked for
            (``solve_block(..., jacobians=True)``), else None.
    """

    rocker_angles: np.ndarray
    jacobian: np.ndarray | None

    def velocity(self, i: int) -> VelocityResult:
        """Configuration ``i``'s velocity problem as a :class:`VelocityResult`."""
        res = float(self.velocity_residual[i])
        return VelocityResult(self.v[i], res, bool(np.isfinite(res)))

    def acceleration(self, i: int) -> AccelerationResult:
        """Configuration ``i``'s acceleration problem as an :class:`AccelerationResult`."""
        res = float(self.acceleration_residual[i])
        return AccelerationResult(self.a[i], res, bool(np.isfinite(res)))


class PaperFormulation:
    """Φ(q, t) of the paper's 102 variables and its solvers, for one robot and one motion.

    All geometry comes from the Pinocchio model of ``robot`` (joint placements, frames, the tyre
    radius); the driving mode, the wheel inputs, the path and the terrain from ``motion``, whose
    :meth:`~robotnik_pin.motion.modes.PathMotion.sample` does every mode and input check.

    Args:
        robot: The robot model (its geometry).
        motion: The driving-mode closure: path, wheel inputs, flat terrain.

    Raises:
        InputError: ``motion`` is not a :class:`PathMotion`, or its parameters give a different
            tyre radius or track than the robot.
        URDFError: a pair of the model is not a revolute joint about a principal axis.
    """

    def __init__(self, robot: RobotModel, motion: PathMotion) -> None:
        if not isinstance(robot, RobotModel):
            raise InputError(f"expected a RobotModel, got {type(robot).__name__}", name="robot")
        if not isinstance(motion, PathMotion):
            raise InputError(f"expected a PathMotion, got {type(motion).__name__}",
                             name="motion")
        mp = motion.params
        for key in ("wheel_radius", "track"):
            if not math.isclose(getattr(mp, key), getattr(robot.params, key), rel_tol=1e-12):
                raise InputError(f"motion parameters give {key} = {getattr(mp, key)}, the robot "
                                 f"{getattr(robot.params, key)}", name="motion")
        terrain = motion.terrain
        if not isinstance(terrain, FlatTerrain) or motion.plan.suspension != "paper":
            raise InputError("the paper's formulation reproduces the paper: flat horizontal "
                             "ground with the paper's closure", name="motion")
        self.robot = robot
        self.motion = motion
        self.radius = float(robot.wheel_radius)  # tyre radius R (m), checked against the URDF
        self.cm_height = float(mp.cm_height)  # h (m), the mode's CM height above G
        self.ground_height = float(terrain.ground_height)  # z0 (m)
        self.normal = np.array(terrain.n, dtype=float)  # ground normal (= e_z)
        self._path_radius = float(mp.wheel_radius)
        self._dcurvature = np.array([float(sec.dcurvature) for sec in motion.path.sections])
        d0 = motion.inputs.derivatives(motion.t0)
        self._s0 = self._path_radius * (d0[0, 0] + d0[0, 1]) / 2
        self._geometry_from_model()
        self._build_template()
        self._sample: MotionSample | None = None
        #: This formulation on the one interface, what the one Newton solves.
        self.system = PaperSystem(self)

    # ------------------------------------------------------------------------------------------
    # Geometry and constant structure
    # ------------------------------------------------------------------------------------------
    def _geometry_from_model(self) -> None:
        m = self.robot.model
        F1 = m.frames[self.robot.chassis_frame].placement
        if m.frames[self.robot.chassis_frame].parentJoint != 1:
            raise URDFError("point 1 must be a frame of the free-flyer root joint")
        keys = ("cC1", "kC1", "cCr", "kCr", "mCr", "bBr", "kBr", "kBw", "mBw", "R1r0", "Rrw0")
        geo: dict[str, list[np.ndarray]] = {key: [] for key in keys}
        self.rocker_length = np.zeros(4)
        self.rocker_limits = np.zeros((4, 2))
        for k, ci in enumerate(self.robot.corners):
            fr = m.frames[ci.rocker_frame]
            fw = m.frames[ci.wheel_frame]
            jr, jw = fr.parentJoint, fw.parentJoint
            if m.parents[jr] != 1 or m.parents[jw] != jr:
                raise URDFError(f"corner {ci.corner.name}: expected chassis → rocker → wheel")
            MC = F1.inverse() * m.jointPlacements[jr]  # rocker joint in the chassis point-1 frame
            Fr, MB, Fw = fr.placement, m.jointPlacements[jw], fw.placement
            kr = _axis_of(m.joints[jr], ci.corner.rocker_joint)
            kw = _axis_of(m.joints[jw], ci.corner.wheel_joint)
            geo["cC1"].append(MC.translation.copy())
            geo["kC1"].append(MC.rotation @ kr)
            geo["cCr"].append(Fr.inverse().translation.copy())
            kCr = Fr.rotation.T @ kr
            geo["kCr"].append(kCr)
            geo["mCr"].append(_perpendiculars(kCr))
            MrB = Fr.inverse() * MB * Fw  # wheel point frame in the rocker CM frame
            geo["bBr"].append(MrB.translation.copy())
            geo["kBr"].append(Fr.rotation.T @ MB.rotation @ kw)
            kBw = Fw.rotation.T @ kw
            geo["kBw"].append(kBw)
            geo["mBw"].append(_perpendiculars(kBw))
            geo["R1r0"].append((MC * Fr).rotation.copy())
            geo["Rrw0"].append(MrB.rotation.copy())
            self.rocker_length[k] = np.linalg.norm(MrB.translation - geo["cCr"][-1])
            self.rocker_limits[k] = (m.lowerPositionLimit[ci.rocker_q],
                                     m.upperPositionLimit[ci.rocker_q])
        # Per-corner geometry, stacked over the corners 6, 7, 8, 9 (k = 0..3).
        self._cC1 = np.array(geo["cC1"])    # pivot C in the chassis point-1 frame (m)
        self._kC1 = np.array(geo["kC1"])    # rocker joint axis in the chassis frame
        self._cCr = np.array(geo["cCr"])    # C in the rocker CM frame (m)
        self._kCr = np.array(geo["kCr"])    # rocker joint axis in the rocker CM frame
        self._mCr = np.array(geo["mCr"])    # two unit vectors ⟂ kCr
        self._bBr = np.array(geo["bBr"])    # B in the rocker CM frame (m)
        self._kBr = np.array(geo["kBr"])    # wheel joint axis in the rocker CM frame
        self._kBw = np.array(geo["kBw"])    # wheel joint axis in the wheel frame
        self._mBw = np.array(geo["mBw"])    # two unit vectors ⟂ kBw
        self._R1r0 = np.array(geo["R1r0"])  # rocker CM frame in the chassis frame at q = 0
        self._Rrw0 = np.array(geo["Rrw0"])  # wheel frame in the rocker CM frame at q = 0

    def _build_template(self) -> None:
        """Constant part L of Φ_q (Φ = L·q + nonlinear terms) and the nonlinear entries' indices."""
        L = np.zeros((NUM_EQUATIONS, NUM_VARIABLES))
        eye = np.eye(3)

        def block(rows: np.ndarray, cols: np.ndarray, val: np.ndarray | float) -> None:
            L[np.ix_(rows, cols)] += val

        for k in range(4):
            r, w, c, g = 2 + k, 6 + k, 10 + k, 14 + k
            block(_B_PT[k], _pos(r), eye)
            block(_B_PT[k], _pos(w), -eye)
            block(_C_PT[k], _pos(1), eye)
            block(_C_PT[k], _pos(r), -eye)
            block(_T_PT[k], _pos(w), eye)
            block(_T_PT[k], _pos(c), -eye)
            block(_T_ANG[k], _ang(w), eye)
            block(_T_ANG[k], _ang(c), -eye)
            block(_G_PT[k], _pos(g), eye)
            block(_G_PT[k], _pos(c), -eye)
            L[_D_Z[k], variable_index(g, "z")] = 1.0
            block(_D_ANG[k], _ang(g), eye)
        L[_ROW_X1, variable_index(1, "x")] = 1.0
        L[_ROW_Y1, variable_index(1, "y")] = 1.0
        for row, front, rear in ((_ROW_ROLL7, 7, 6), (_ROW_ROLL9, 9, 8)):
            L[row, variable_index(front, "theta")] = 1.0
            L[row, variable_index(rear, "theta")] = -1.0
        for row, coord in ((_ROW_Z1, "z"), (_ROW_YAW, "phi"), (_ROW_PITCH, "theta"),
                           (_ROW_ROLL, "psi")):
            L[row, variable_index(1, coord)] = 1.0
        self.template = L
        self._abs_template = np.abs(L)
        self._J = L.copy()  # working Jacobian: nonlinear entries are overwritten at each call

        # Flat indices (row·102 + column) of the nonlinear entries of Φ_q, in the order in which
        # _jacobian computes their values.
        ang = 6 * np.arange(9)[:, None] + np.arange(3, 6)  # angle columns of bodies 1..9
        rows_sk = np.concatenate([_B_PT, _C_PT, _C_PT, _ROWS_XYZ1[None], _T_PT])  # (17, 3)
        body_sk = np.concatenate([np.arange(1, 5), [0] * 4, np.arange(1, 5), [0], np.arange(5, 9)])
        flat_sk = rows_sk[:, :, None] * NUM_VARIABLES + ang[body_sk][:, None, :]
        flat_ax_a = _AX_ROWS[:, None] * NUM_VARIABLES + ang[_V_BODY[_AX_A]]
        flat_ax_b = _AX_ROWS[:, None] * NUM_VARIABLES + ang[_V_BODY[_AX_B]]
        rows_path = np.array([_ROW_X1, _ROW_Y1, _ROW_YAW])
        flat_path = rows_path[:, None] * NUM_VARIABLES + _DOF[None, :]
        self._flat = np.concatenate([flat_sk.ravel(), flat_ax_a.ravel(), flat_ax_b.ravel(),
                                     flat_path.ravel()])
        if np.unique(self._flat).size != self._flat.size or np.any(L.ravel()[self._flat]):
            raise AssertionError("nonlinear Jacobian entries overlap")  # pragma: no cover
        # scale of the −[w]×·E blocks: B, C on the chassis: +1; C on the rockers: −1; e_z: −h
        self._sk_scale = np.concatenate([np.ones(8), -np.ones(4), [-self.cm_height]])[:, None,
                                                                                       None]
        self._sk_body = body_sk
        vec = np.concatenate([self._cC1, self._kC1, [[0.0, 0.0, 1.0]], self._bBr, self._cCr,
                              self._kBr, self._mCr[:, 0], self._mCr[:, 1], self._kBw,
                              self._mBw[:, 0], self._mBw[:, 1]])
        self._vectors = vec  # (41, 3) body-fixed vectors, body frames
        # Where the nonlinear entries go in the pieces of _Jac (S, its DOF columns, the tyre rows)
        # and the constant parts of those pieces; rows and columns for Φ_q·x.
        self._pieces_map = []
        for sel in (_S_FLAT, _S_DOF_FLAT, _T_FLAT):
            where = np.full(NUM_EQUATIONS * NUM_VARIABLES, -1)
            where[sel] = np.arange(sel.size)
            dst = where[self._flat]
            self._pieces_map.append((L.ravel()[sel], np.flatnonzero(dst >= 0), dst[dst >= 0]))
        self._nl_cols = self._flat % NUM_VARIABLES
        self._nl_rows = np.zeros((self._flat.size, NUM_EQUATIONS))  # scatter of the entries
        self._nl_rows[np.arange(self._flat.size), self._flat // NUM_VARIABLES] = 1.0
        self._template_T = L.T.copy()

    # ------------------------------------------------------------------------------------------
    # Samples and the path at s(q)
    # ------------------------------------------------------------------------------------------
    def sample(self, t: float) -> MotionSample:
        """The motion's sample at ``t`` (cached for the last time asked); all mode checks.

        Raises:
            InputError, ModeError: from :meth:`PathMotion.sample`.
        """
        s = self._sample
        if s is None or s.t != float(t):
            s = self.motion.sample(float(t))
            self._sample = s
        return s

    def arc_length(self, q: np.ndarray) -> float:
        """s(q) = R·(θ6 + θ8)/2 − s₀ (m), from the DOF variables of q."""
        return self._path_radius * (q[DOF_INDICES[0]] + q[DOF_INDICES[1]]) / 2 - self._s0

    def _path_states(self, q: np.ndarray, inp: _Inputs) -> _PathState:
        """:meth:`_path_state` of a block q (n, 102), vectorised: from the inputs where
        s(q) is the sample's s (the DOF are the inputs), from the path elsewhere."""
        s = self._path_radius * (q[:, DOF_INDICES[0]] + q[:, DOF_INDICES[1]]) / 2 - self._s0
        e, h, n = inp.euler, self.cm_height, q.shape[0]
        c, sn = np.cos(e), np.sin(e)
        cf, sf, st, ct, cp, sp = c[:, 0], sn[:, 0], sn[:, 1], c[:, 1], c[:, 2], sn[:, 2]
        stcp = st * cp
        G = inp.position[:, :2].copy()  # G = p₁* − h·R₁(e*)·e_z
        G[:, 0] -= h * (cf * stcp + sf * sp)
        G[:, 1] -= h * (sf * stcp - cf * sp)
        if np.any(np.abs(inp.position[:, 2] - h * ct * cp - self.ground_height) > 1e-9):
            raise AssertionError("sample inconsistent with G + h R e_z")  # pragma: no cover
        T, N = np.empty((n, 2)), np.empty((n, 2))
        T[:, 0], T[:, 1], N[:, 0], N[:, 1] = cf, sf, -sf, cf
        ps = _PathState(s, G, T, N, e[:, 0].copy(), np.array(inp.curvature, float),
                        self._dcurvature[inp.section])
        for i in np.flatnonzero(s != inp.s):
            P = self.motion.path.evaluate(float(s[i]))
            hd = float(P.heading)
            ps.G[i] = np.asarray(P.position, float).reshape(2)
            ps.T[i] = (math.cos(hd), math.sin(hd))
            ps.N[i] = (-ps.T[i, 1], ps.T[i, 0])
            ps.heading[i], ps.kappa[i], ps.dkappa[i] = hd, float(P.curvature), float(P.dcurvature)
        return ps

    def _path_state(self, q: np.ndarray, sm: MotionSample) -> _PathState:
        s = self.arc_length(q)
        if s == sm.s:
            # the DOF are the inputs: the sample already holds the path at s
            e = sm.euler
            cf, sf = math.cos(e[0]), math.sin(e[0])
            st = math.sin(e[1])
            ct = math.cos(e[1])
            cp, sp = math.cos(e[2]), math.sin(e[2])
            h = self.cm_height  # G = p₁* − h·R₁(e*)·e_z
            G = np.array([sm.position[0] - h * (cf * st * cp + sf * sp),
                          sm.position[1] - h * (sf * st * cp - cf * sp)])
            if abs(sm.position[2] - h * ct * cp - self.ground_height) > 1e-9:
                raise AssertionError("sample inconsistent with G + h R e_z")  # pragma: no cover
            dk = float(self.motion.path.sections[sm.section].dcurvature)
            return _PathState(s, G, np.array([cf, sf]), np.array([-sf, cf]), float(e[0]),
                              float(sm.curvature), dk)
        P = self.motion.path.evaluate(s)
        hd = float(P.heading)
        T = np.array([math.cos(hd), math.sin(hd)])
        return _PathState(s, np.asarray(P.position, float).reshape(2), T,
                          np.array([-T[1], T[0]]), hd, float(P.curvature), float(P.dcurvature))

    # ------------------------------------------------------------------------------------------
    # Kinematic quantities of a configuration
    # ------------------------------------------------------------------------------------------
    @staticmethod
    def _rotations(ang: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """R and E (ω = E·ė) of bodies 1..9 (..., 9, 3, 3) from their angles (..., 9, 3):
        Z-Y-X for 1–5, Z-X-Y for 6–9 (any leading axes: one configuration or a block)."""
        lead = ang.shape[:-2]
        F = np.empty((*lead, 9, 7))
        F[..., 0] = 1.0
        F[..., 1::2] = np.cos(ang)
        F[..., 2::2] = np.sin(ang)
        G = F.reshape(*lead, 63)[..., _ROT_IDX]  # (..., 9, 18, 2, 3)
        v = (G[..., 0] * G[..., 1] * G[..., 2] * _ROT_SGN).sum(axis=-1)
        return v[..., :9].reshape(*lead, 9, 3, 3), v[..., 9:].reshape(*lead, 9, 3, 3)

    @staticmethod
    def _omega_alpha(E: np.ndarray, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ω = E·ė and the angular acceleration at zero angle accelerations Ė·ė, (..., 9, 3)."""
        lead = E.shape[:-3]
        cols = E.swapaxes(-1, -2) * rates[..., :, :, None]  # (..., 9, 3, 3): parts of φ̇, θ̇, ψ̇
        first = cols[..., 0, :]
        later = cols.reshape(*lead, 81)[..., _ROT_LATER]  # (..., 2, 9, 3): 2nd and 3rd rotations
        f2 = first + later[..., 0, :, :]
        pair = _cross(np.concatenate([first[..., None, :, :], f2[..., None, :, :]], axis=-3),
                      later)  # both crosses at once
        return f2 + later[..., 1, :, :], pair[..., 0, :, :] + pair[..., 1, :, :]

    def _state(self, q: np.ndarray, sm: MotionSample | _Inputs) -> _State:
        """The shared quantities of q (102,), or of a block q (n, 102) with ``sm`` its inputs."""
        R, E = self._rotations(q.reshape(*q.shape[:-1], NUM_POINTS, 6)[..., :9, 3:])
        W = np.einsum("...nij,nj->...ni", R[..., _V_BODY, :, :], self._vectors)
        aw = W[..., _V_KBW, :]
        n = self.normal
        sn = aw @ n
        cn = np.sqrt(1.0 - sn * sn)
        u = (n - sn[..., None] * aw) / cn[..., None]
        path = (self._path_states(q, sm) if isinstance(sm, _Inputs)
                else self._path_state(q, sm))
        return _State(q, R, E, W, sn, cn, u, path)

    # ------------------------------------------------------------------------------------------
    # Φ, Φ_q, Φ_t, Φ̇_q·q̇, γ
    # ------------------------------------------------------------------------------------------
    def _residual(self, st: _State, sm: MotionSample | _Inputs) -> np.ndarray:
        """Φ (100,) of a state, or (n, 100) of a block's states (``sm`` their inputs)."""
        W, ps, h = st.W, st.path, self.cm_height
        phi = st.q @ self.template.T
        phi[..., _B_PT] += W[..., _V_B, :]
        phi[..., _C_PT] += W[..., _V_C1, :] - W[..., _V_CR, :]
        phi[..., _AX_ROWS] = np.einsum("...ni,...ni->...n", W[..., _AX_A, :], W[..., _AX_B, :])
        phi[..., _T_PT] -= self.radius * st.u
        c1 = W[..., _V_EZ, :]
        phi[..., _ROW_X1] -= ps.G[..., 0] + h * c1[..., 0]
        phi[..., _ROW_Y1] -= ps.G[..., 1] + h * c1[..., 1]
        phi[..., _D_Z] -= self.ground_height
        phi[..., _ROW_Z1] -= self.ground_height + h * c1[..., 2]
        phi[..., _ROW_YAW] = wrap_to_pi(phi[..., _ROW_YAW] - ps.heading)
        phi[..., _ROW_PITCH] -= sm.euler[..., 1]
        phi[..., _ROW_ROLL] -= sm.euler[..., 2]
        return phi

    def _scale(self, st: _State, sm: MotionSample | _Inputs) -> np.ndarray:
        """Magnitude of the quantities each row subtracts (100,), in the row's unit.

        |L|·|q| for the linear terms (positions of the points, the angles of the tyre, rolling and
        chassis rows), plus the magnitudes of the other terms: the rotated body vectors, R for the
        tyre points, 1 for the axes rows (unit vectors), |G| + h for the chassis rows, |z0|, and the
        heading, pitch and roll targets. The Newton tolerance of row i is tol + c·ε·scale_i.
        """
        W, ps, h, z0 = st.W, st.path, self.cm_height, abs(self.ground_height)
        sc = np.abs(st.q) @ self._abs_template.T
        aW = np.abs(W)
        sc[..., _B_PT] += aW[..., _V_B, :]
        sc[..., _C_PT] += aW[..., _V_C1, :] + aW[..., _V_CR, :]
        sc[..., _AX_ROWS] += 1.0
        sc[..., _T_PT] += self.radius * np.abs(st.u)
        c1 = aW[..., _V_EZ, :]
        aG = np.abs(ps.G)
        sc[..., _ROW_X1] += aG[..., 0] + h * c1[..., 0]
        sc[..., _ROW_Y1] += aG[..., 1] + h * c1[..., 1]
        sc[..., _D_Z] += z0
        sc[..., _ROW_Z1] += z0 + h * c1[..., 2]
        sc[..., _ROW_YAW] += np.abs(ps.heading)
        sc[..., _ROW_PITCH] += np.abs(sm.euler[..., 1])
        sc[..., _ROW_ROLL] += np.abs(sm.euler[..., 2])
        return sc

    def row_scale(self, q: np.ndarray, t: float) -> np.ndarray:
        """Row scales (100,) at (q, t): see :meth:`_scale` and docs/paper-formulation.md."""
        q = self._check_q(q)
        sm = self.sample(t)
        return self._scale(self._state(q, sm), sm)

    def _jacobian(self, st: _State) -> np.ndarray:
        """Φ_q in the internal buffer (its nonlinear entries are overwritten at the next call)."""
        np.put(self._J, self._flat, self._jacobian_values(st))
        return self._J

    def _jacobians(self, st: _State) -> np.ndarray:
        """Φ_q (n, 100, 102) of a block's states (a new array)."""
        return self._full(self._jacobian_values(st))

    def _full(self, vals: np.ndarray) -> np.ndarray:
        """Φ_q (n, 100, 102) from its nonlinear entries (n, 255)."""
        n = vals.shape[0]
        J = np.empty((n, NUM_EQUATIONS * NUM_VARIABLES))
        J[:] = self.template.ravel()
        J[:, self._flat] = vals
        return J.reshape(n, NUM_EQUATIONS, NUM_VARIABLES)

    def _jac_block(self, st: _State) -> _Jac:
        """The solvers' pieces of Φ_q of a block's states, without the full matrices."""
        vals = self._jacobian_values(st)
        n = vals.shape[0]
        pieces = []
        for const, src, dst in self._pieces_map:
            X = np.empty((n, const.size))
            X[:] = const
            X[:, dst] = vals[:, src]
            pieces.append(X)
        S, SD, T = pieces
        return _Jac(vals, S.reshape(n, _YDEP.size, _YDEP.size), SD.reshape(n, -1, 2),
                    T.reshape(n, 12, _NY))

    def _jac_of_full(self, J: np.ndarray) -> _Jac:
        """The solvers' pieces of full Jacobians J (n, 100, 102)."""
        n = J.shape[0]
        Jf = J.reshape(n, -1)
        return _Jac(Jf[:, self._flat], Jf[:, _S_FLAT].reshape(n, _YDEP.size, _YDEP.size),
                    Jf[:, _S_DOF_FLAT].reshape(n, -1, 2), Jf[:, _T_FLAT].reshape(n, 12, _NY))

    def _matvec(self, jac: _Jac, x: np.ndarray) -> np.ndarray:
        """Φ_q·x (n, 100) of a block from its pieces: L·x plus the nonlinear entries."""
        return x @ self._template_T + (jac.vals * x[:, self._nl_cols]) @ self._nl_rows

    def _jacobian_values(self, st: _State) -> np.ndarray:
        """The nonlinear entries of Φ_q (..., 255), in the order of ``self._flat``."""
        W, E, ps = st.W, st.E, st.path
        lead = st.q.shape[:-1]
        # ∂(R·v)/∂e = −[R·v]×·E for the point rows (B, C, the chassis' e_z)
        NS = -_skew(W[..., _SKV, :]) @ E[..., self._sk_body, :, :]  # (..., 17, 3, 3)
        # tyre point A = B − R·u(a), a = R_w·k: ∂Φ/∂e_w = R·(du/da)·[a]×·E_w with
        # du/da = (I − u uᵀ)(−a nᵀ − (n·a) I)/c
        X = -NS[..., 13:, :, :]
        aw, n, u = W[..., _V_KBW, :], self.normal, st.u
        M = -aw[..., :, None] * (n @ X)[..., None, :] - st.sn[..., None, None] * X
        M -= u[..., :, None] * np.einsum("...ki,...kij->...kj", u, M)[..., None, :]
        M *= (self.radius / st.cn)[..., None, None]
        # axes rows (R_i k)·(R_j m): ∂/∂e_i = (a × b)ᵀE_i, ∂/∂e_j = −(a × b)ᵀE_j
        v = _cross(W[..., _AX_A, :], W[..., _AX_B, :])
        D = np.einsum("...ni,...nij->...nj", np.concatenate([v, -v], axis=-2),
                      E[..., _AX_BODIES, :, :])  # ∂/∂e_i, ∂/∂e_j
        half_r = -0.5 * self._path_radius
        T0, T1 = half_r * ps.T[..., 0], half_r * ps.T[..., 1]
        k = half_r * np.asarray(ps.kappa)
        vals = np.empty((*lead, self._flat.size))
        a = 13 * 9
        vals[..., :a] = (NS[..., :13, :, :] * self._sk_scale).reshape(*lead, a)
        vals[..., a:a + 36] = M.reshape(*lead, 36)
        vals[..., a + 36:-6] = D.reshape(*lead, -1)
        vals[..., -6], vals[..., -5], vals[..., -4] = T0, T0, T1
        vals[..., -3], vals[..., -2], vals[..., -1] = T1, k, k
        return vals

    def _quadratic(self, st: _State, qd: np.ndarray) -> np.ndarray:
        """Φ̇_q·q̇: the second time derivative of Φ at q̈ = 0 (no explicit time terms)."""
        W = st.W
        lead = st.q.shape[:-1]
        om, al = self._omega_alpha(st.E, qd.reshape(*lead, NUM_POINTS, 6)[..., :9, 3:])
        OM = om[..., _V_BODY, :]
        OA = np.empty((*lead, 2, _V_BODY.size, 3))
        OA[..., 0, :, :], OA[..., 1, :, :] = OM, al[..., _V_BODY, :]
        first = _cross(OA, W[..., None, :, :])  # ω × w and α₀ × w
        Wd = first[..., 0, :, :]  # first derivatives of the world vectors
        Wdd = first[..., 1, :, :] + _cross(OM, Wd)  # second, at zero angle accelerations
        Q = np.zeros((*lead, NUM_EQUATIONS))
        Q[..., _B_PT] = Wdd[..., _V_B, :]
        Q[..., _C_PT] = Wdd[..., _V_C1, :] - Wdd[..., _V_CR, :]
        # axes rows: (a·b)¨ = ä·b + 2ȧ·ḃ + a·b̈
        S = np.empty((*lead, 3, _V_BODY.size, 3))
        S[..., 0, :, :], S[..., 1, :, :], S[..., 2, :, :] = W, Wd, Wdd
        Q[..., _AX_ROWS] = np.einsum("...kni,...kni->...n", S[..., _AX_A, :],
                                     S[..., ::-1, _AX_B, :] * _AX_WEIGHTS)
        # tyre points: Ä = B̈ − R·ü with u = w/r, w = n − (n·a)a, r = |w| = c; with ṙ = u·ẇ,
        # u̇ = (ẇ − u ṙ)/r and ü = (ẅ − u (u·ẅ + u̇·ẇ) − 2 u̇ ṙ)/r
        n, u, r = self.normal, st.u, st.cn[..., None]
        a, ad, add = W[..., _V_KBW, :], Wd[..., _V_KBW, :], Wdd[..., _V_KBW, :]
        s1, s2 = (ad @ n)[..., None], (add @ n)[..., None]
        sn = st.sn[..., None]
        wd = -s1 * a - sn * ad
        wdd = -s2 * a - 2.0 * s1 * ad - sn * add
        rd = np.einsum("...ki,...ki->...k", u, wd)[..., None]
        ud = (wd - u * rd) / r
        udd = (wdd - u * (np.einsum("...ki,...ki->...k", u, wdd)
                          + np.einsum("...ki,...ki->...k", ud, wd))[..., None]
               - 2.0 * rd * ud) / r
        Q[..., _T_PT] = -self.radius * udd
        ps = st.path
        sd = 0.5 * self._path_radius * (qd[..., DOF_INDICES[0]] + qd[..., DOF_INDICES[1]])
        sd2 = sd * sd
        Q[..., _ROWS_XYZ1] = -self.cm_height * Wdd[..., _V_EZ, :]
        Q[..., _ROW_X1] -= ps.kappa * ps.N[..., 0] * sd2
        Q[..., _ROW_Y1] -= ps.kappa * ps.N[..., 1] * sd2
        Q[..., _ROW_YAW] = -ps.dkappa * sd2
        return Q

    @staticmethod
    def _phi_t(sm: MotionSample | _Inputs) -> np.ndarray:
        """Φ_t (100,) of a sample, (n, 100) of a block's inputs."""
        rate = sm.euler_rate
        out = np.zeros((*rate.shape[:-1], NUM_EQUATIONS))
        out[..., _ROW_PITCH] = -rate[..., 1]
        out[..., _ROW_ROLL] = -rate[..., 2]
        return out

    def _gamma(self, st: _State, qd: np.ndarray, sm: MotionSample | _Inputs) -> np.ndarray:
        g = -self._quadratic(st, qd)
        g[..., _ROW_PITCH] += sm.euler_acceleration[..., 1]  # −Φ_tt; Φ_qt = 0
        g[..., _ROW_ROLL] += sm.euler_acceleration[..., 2]
        return g

    def _check_q(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (NUM_VARIABLES,) or not np.isfinite(q).all():
            raise InputError(f"must be a finite vector of {NUM_VARIABLES} numbers, got shape "
                             f"{q.shape}", name=name)
        return q

    def residual(self, q: np.ndarray, t: float) -> np.ndarray:
        """Φ(q, t), rows in the paper's order (groups (a)–(e), see :data:`ROW_NAMES`).

        Args:
            q: Configuration (102,): points 1..17 × (x, y, z, φ, θ, ψ), world frame, m and rad.
            t: Time (s), for the mode's pitch and roll targets.

        Returns:
            (100,): metres for the point rows, radians for the angle rows, cosines for the
            axes rows.

        Raises:
            InputError: ``q`` is not a finite (102,) vector; ModeError: from the motion's checks;
            PathError: s(q) = R(θ6 + θ8)/2 − s₀ lies outside the path.
        """
        q = self._check_q(q)
        sm = self.sample(t)
        return self._residual(self._state(q, sm), sm)

    def jacobian(self, q: np.ndarray, t: float) -> np.ndarray:
        """Φ_q (100, 102), analytic: column j is ∂Φ/∂q_j (a copy; same arguments as residual)."""
        q = self._check_q(q)
        return self._jacobian(self._state(q, self.sample(t))).copy()

    def phi_t(self, q: np.ndarray, t: float) -> np.ndarray:
        """∂Φ/∂t at fixed q (100,): nonzero only in the rheonomic pitch and roll rows (rad/s)."""
        self._check_q(q)
        return self._phi_t(self.sample(t))

    def quadratic_term(self, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        """Φ̇_q·q̇ (100,): Φ_q differentiated along q̇ and applied to q̇, analytically.

        Args:
            q: Configuration (102,).
            qd: Its time derivative q̇ (102,), m/s and rad/s.
            t: Time (s).
        """
        q, qd = self._check_q(q), self._check_q(qd, "qd")
        return self._quadratic(self._state(q, self.sample(t)), qd)

    def gamma(self, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        """γ = −Φ̇_q·q̇ − 2Φ_qt·q̇ − Φ_tt (100,), so that Φ_q·q̈ = γ (arguments as above)."""
        q, qd = self._check_q(q), self._check_q(qd, "qd")
        sm = self.sample(t)
        return self._gamma(self._state(q, sm), qd, sm)

    def dof(self, t: float) -> np.ndarray:
        """(3, 2): the DOF (θ6, θ8) at ``t`` (rad) and their first and second derivatives."""
        sm = self.sample(t)
        return np.array([sm.wheel_angles, sm.wheel_rates, sm.wheel_accelerations])

    # ------------------------------------------------------------------------------------------
    # Initial guess
    # ------------------------------------------------------------------------------------------
    def initial_guess(self, t: float) -> np.ndarray:
        """A configuration near the solution at ``t``, built from the model's rest placements.

        Chassis at the mode's target pose, rockers at their rest angle, wheel spins at the inputs
        (θ7 = θ6, θ9 = θ8), tyre points at the lowest points of the tyres, ground points under them.
        """
        sm = self.sample(t)
        q = np.zeros(NUM_VARIABLES)
        P = q.reshape(NUM_POINTS, 6)
        P[0, :3], P[0, 3:] = sm.position, sm.euler
        R1 = matrix_from_angles(sm.euler, "zyx")
        n = self.normal
        for k in range(4):
            C = sm.position + R1 @ self._cC1[k]
            Rr = R1 @ self._R1r0[k]
            pr = C - Rr @ self._cCr[k]
            B = pr + Rr @ self._bBr[k]
            ew = angles_from_matrix(Rr @ self._Rrw0[k], "zxy")
            ew[1] = sm.wheel_angles[0 if k < 2 else 1]
            a = matrix_from_angles(ew, "zxy") @ self._kBw[k]
            s = a @ n
            A = B - self.radius * (n - s * a) / math.sqrt(1 - s * s)
            P[1 + k, :3], P[1 + k, 3:] = pr, angles_from_matrix(Rr, "zyx")
            P[5 + k, :3], P[5 + k, 3:] = B, ew
            P[9 + k, :3], P[9 + k, 3:] = A, ew
            P[13 + k, :3] = (A[0], A[1], self.ground_height)
        return q

    # ------------------------------------------------------------------------------------------
    # Solvers
    # ------------------------------------------------------------------------------------------
    def _factor(self, J: np.ndarray, check: bool) -> tuple[_LU | None, float]:
        """LU of the 52 × 52 system left by eliminating points 10..17 from the reduced Jacobian
        J (100, 102) (DOF columns removed), and its reciprocal condition (1-norm estimate)."""
        lus, rcond = self._factor_block(self._jac_of_full(J[None]), np.array([check]))
        return lus[0], float(rcond[0])

    @staticmethod
    def _factor_block(jac: _Jac, check: np.ndarray) -> tuple[list[_LU | None], np.ndarray]:
        """:meth:`_factor` of each Jacobian of a block (``jac.S`` is overwritten): the factors
        (None where LAPACK finds an exact zero pivot) and the reciprocal conditions (1 where not
        ``check``)."""
        S = jac.S
        n = S.shape[0]
        rcond = np.ones(n)
        anorm = np.zeros(n)
        if check.any():  # 1-norm of Sᵀ, the matrix that is factored
            anorm[check] = np.abs(S[check]).sum(axis=2).max(axis=1)
        lus: list[_LU | None] = []
        for i in range(n):
            lu, piv, info = lapack.dgetrf(S[i].T, overwrite_a=1)  # Sᵀ, Fortran-ordered, in place
            if info > 0:
                lus.append(None)
                rcond[i] = 0.0
                continue
            lus.append(_LU(lu, piv))
            if check[i]:
                rcond[i] = lapack.dgecon(lu, anorm[i], "1")[0]
        return lus, rcond

    @staticmethod
    def _reduced_solve(jac: _Jac, lus: Sequence[_LU | None], b: np.ndarray,
                       known: np.ndarray | None) -> np.ndarray:
        """x (n, 102) with Φ_q·x = b and x[DOF] = ``known`` (zero if None), by elimination, for
        a block: Φ_q in pieces ``jac`` with the factors ``lus``, b (n, 100), known (n, 2).

        The 52 × 52 factored system gives the dependent variables of points 1..9; the tyre and
        ground points follow from their explicit rows (docs/paper-formulation.md, "Solving").
        """
        n = b.shape[0]
        x = np.empty((n, NUM_VARIABLES))
        rhs = b[:, _S_ROWS]
        rhs[:, -4:] += b[:, _D_Z] - b[:, _G_PT[:, 2]]
        if known is None:
            x[:, _DOF] = 0.0
        else:
            x[:, _DOF] = known
            rhs -= np.einsum("nij,nj->ni", jac.SD, known)
        y = np.empty((n, _YDEP.size))
        for i, lu in enumerate(lus):
            if lu is None:
                raise AssertionError("solve with a singular factorisation")  # pragma: no cover
            y[i] = lapack.dgetrs(lu.lu, lu.piv, rhs[i], trans=1)[0]
        x[:, _YDEP] = y
        pc = np.einsum("nij,nj->ni", jac.T, x[:, :_NY]) - b[:, _T_ROWS]  # A = B − R·u
        x[:, _PC] = pc
        x[:, _EC] = x[:, _EW] - b[:, _TANG_ROWS]  # tyre point angles = wheel angles
        x[:, _PG] = pc + b[:, _G_ROWS]  # ground point = tyre point
        x[:, _EG] = b[:, _DANG_ROWS]  # ground angles = 0
        return x

    def _linear_residual(self, jac: _Jac, x: np.ndarray, b: np.ndarray) -> np.ndarray:
        """‖Φ_q·x − b‖∞ (n,) of a block."""
        return np.abs(b - self._matvec(jac, x)).max(axis=1)

    def unreachable_wheels(self, t: float, samples: int = 721) -> dict[int, tuple[float, float]]:
        """Wheels (6..9) whose tyre cannot touch the ground at ``t`` within the rocker range, with
        their gap range (m): the one diagnosis of every formulation,
        :func:`~robotnik_pin.core.formulation.ground_reach`, at the mode's chassis pose."""
        return ground_reach(self.robot, self.motion.terrain, self.sample(t), samples)

    def _raise_singular(self, pos: PositionResult, jac: _Jac, i: int, zero_pivot: bool,
                        rcond: float, t: float) -> NoReturn:
        """Raise for a converged configuration (block row ``i`` of ``jac``) whose reduced Jacobian
        is singular: GroundReachError naming the wheel and its contact rows when
        :meth:`unreachable_wheels` shows a tyre off the ground over the whole rocker range at the
        mode's chassis pose, else SingularJacobianError."""
        cond = math.inf if zero_pivot or rcond == 0.0 else 1.0 / rcond
        message = f"singular reduced Jacobian (condition number ≈ {cond:.3e})"
        rows = singular_rows(self._full(jac.vals[i:i + 1])[0][:, _DEP], ROW_NAMES)
        err: type[SingularJacobianError | GroundReachError] = SingularJacobianError
        wheels = self.unreachable_wheels(t)
        if wheels:
            err = GroundReachError
            message = f"{ground_message(wheels)} ({message})"
            contact = self.system.contact_rows(wheels)
            rows = contact + [r for r in rows if r not in contact]
        raise err(message, q=pos.q, rows=rows, history=pos.history, time=t)

    def solve_position(self, q0: np.ndarray, t: float, *, tol: float = 1e-12,
                       roundoff: float = ROUNDOFF, max_iterations: int = 25,
                       raise_on_failure: bool = False) -> PositionResult:
        """Newton–Raphson on the reduced system (eq. 29 with the DOF columns removed).

        The DOF θ6, θ8 of ``q0`` are replaced by the inputs at ``t``; the other 100 variables are
        iterated, Φ_q,dep·Δ = −Φ, until |Φ_i| ≤ ``tol`` + c·ε·scale_i for every row
        (:meth:`row_scale`; docs/paper-formulation.md, "Tolerances").

        Args:
            q0: Initial guess (102,).
            t: Time (s).
            tol: Absolute tolerance, the floor of every row's.
            roundoff: c of :func:`~robotnik_pin.core.solvers.row_tolerance`; 0 leaves ``tol`` alone.
            max_iterations: Largest number of Newton steps.
            raise_on_failure: Raise instead of returning an unconverged result.

        Returns:
            A :class:`~robotnik_pin.core.solvers.PositionResult` with ``q`` (102,), the history of
            ‖Φ‖∞ and the full Jacobian Φ_q (100, 102) at ``q``.

        Raises:
            InputError, ModeError: bad inputs (from the motion's checks).
            SingularJacobianError, ConvergenceError, GroundReachError: only with
                ``raise_on_failure``.
        """
        q0 = self._check_q(q0, "q0")
        sm = self.sample(t)
        res = newton(self.system, self.system.create_data(), q0, sm, tol=tol, roundoff=roundoff,
                     max_iterations=max_iterations, raise_on_failure=raise_on_failure)
        J = (res.jacobian[:NUM_EQUATIONS] if res.jacobian is not None
             and math.isfinite(res.residual_norm) else None)
        return PositionResult(res.q, res.converged, res.iterations, res.residual_norm,
                              res.history, J, res.message, res.rows)

    def solve_block(self, guesses: np.ndarray, inputs: MotionGrid | MotionSample,
                    start: int = 0, *, tol: float = 1e-12, max_iterations: int = 25,
                    jacobians: bool = False) -> PaperBlock:
        """Position, velocity and acceleration of a block of independent configurations.

        The n configurations are solved together (:func:`simulate_paper` predicts them all from
        earlier blocks): Newton–Raphson on every reduced system at once (the one Newton,
        :func:`~robotnik_pin.core.solvers.newton_block`, on :class:`PaperSystem`'s batched block
        methods), then eqs. 30 and 31 at
        the converged configurations, each 52 × 52 matrix factored once for both. Everything but
        the LAPACK calls is evaluated for the whole block (rotations, Φ, Φ_q, Φ_t, Φ̇_q·q̇, the
        eliminations). Failures are raised for the earliest configuration at fault, in the order
        of :meth:`solve`: Newton, the reciprocal condition (checked where Newton did not iterate),
        the rockers' joint limits.

        Args:
            guesses: Initial guesses (n, 102); their DOF are replaced by the inputs.
            inputs: The motion grid holding the inputs at rows ``start`` … ``start + n − 1``
                (:meth:`~robotnik_pin.motion.modes.PathMotion.sample_grid`); or, for n = 1, the
                :class:`~robotnik_pin.motion.modes.MotionSample` of the time.
            start: Row of ``inputs`` (a grid) of the first configuration.
            tol: Newton tolerance, the floor of every row's (see :meth:`solve_position`).
            max_iterations: Largest number of Newton steps.
            jacobians: Also return the full Φ_q (n, 100, 102) at the solutions.

        Returns:
            A :class:`PaperBlock`.

        Raises:
            InputError: ``guesses`` is not a finite (n, 102) array, or ``inputs`` has not n rows.
            ConvergenceError, SingularJacobianError: a position problem failed.
            GroundReachError: a wheel cannot reach the ground or a rocker leaves its range.
        """
        Q = np.asarray(guesses, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != NUM_VARIABLES or not np.isfinite(Q).all():
            raise InputError(f"must be a finite (n, {NUM_VARIABLES}) array, got shape {Q.shape}",
                             name="guesses")
        n = Q.shape[0]
        if not isinstance(inputs, MotionGrid | MotionSample):
            raise InputError(f"expected a MotionGrid or a MotionSample, got "
                             f"{type(inputs).__name__}", name="inputs")
        inp = _Inputs.of(inputs, start, start + n)
        if inp.t.size != n or start < 0:
            raise InputError(f"{n} configurations but {inp.t.size} rows of inputs from row "
                             f"{start}", name="inputs")
        res, rates = solve_block(self.system, self.system.create_block_data(n), Q, inp, tol=tol,
                                 max_iterations=max_iterations, jacobians=jacobians)
        return PaperBlock(res.positions, cast(PaperRates, rates))

    def _rates(self, positions: Sequence[PositionResult], checked: np.ndarray, inp: _Inputs,
               st: _State | None = None, jacobians: bool = False) -> PaperRates:
        """Velocities and accelerations (eqs. 30, 31) of a block of converged configurations
        (their states ``st`` if known), with their checks (reciprocal condition where not
        ``checked``, the rocker limits); the full Φ_q too with ``jacobians``."""
        n = len(positions)
        if n == 0:
            empty = np.zeros((0, NUM_VARIABLES))
            return PaperRates(empty, empty, np.zeros(0), np.zeros(0), np.zeros((0, 4)), None)
        Q = np.array([p.q for p in positions])
        if st is None:
            st = self._state(Q, inp)
        jac = self._jac_block(st)
        J = self._full(jac.vals) if jacobians else None
        lus, rcond = self._factor_block(jac, ~checked)
        qr = self.rocker_angles(Q, st.R)
        lo, hi = self.rocker_limits[:, 0], self.rocker_limits[:, 1]
        out = (qr < lo) | (qr > hi)
        bad = np.flatnonzero(~(rcond >= 1.0 / _COND_LIMIT) | out.any(axis=1))
        if bad.size:
            i = int(bad[0])
            pos, t = positions[i], float(inp.t[i])
            if not rcond[i] >= 1.0 / _COND_LIMIT:
                self._raise_singular(pos, jac, i, lus[i] is None, float(rcond[i]), t)
            names = [self.robot.corners[int(b)].corner.rocker_joint for b in np.flatnonzero(out[i])]
            raise GroundReachError(
                f"joint(s) {', '.join(names)} beyond their limits to keep the wheels on the "
                f"ground: {qr[i][out[i]]} rad", q=pos.q, rows=names, time=t)
        v, rv = self._velocities(jac, lus, inp)
        a, ra = self._accelerations(st, jac, lus, v, inp)
        return PaperRates(v, a, rv, ra, qr, J)

    def _velocities(self, jac: _Jac, lus: Sequence[_LU | None],
                    inp: _Inputs) -> tuple[np.ndarray, np.ndarray]:
        rhs = -self._phi_t(inp)
        v = self._reduced_solve(jac, lus, rhs, inp.wheel_rates)
        return v, self._linear_residual(jac, v, rhs)

    def _accelerations(self, st: _State, jac: _Jac, lus: Sequence[_LU | None],
                       v: np.ndarray, inp: _Inputs) -> tuple[np.ndarray, np.ndarray]:
        rhs = self._gamma(st, v, inp)
        a = self._reduced_solve(jac, lus, rhs, inp.wheel_accelerations)
        return a, self._linear_residual(jac, a, rhs)

    def solve(self, q_guess: np.ndarray, sample: MotionSample, *, tol: float = 1e-12,
              max_iterations: int = 25) -> PaperStep:
        """Position, velocity and acceleration at the time of ``sample``, with one set of factors.

        Newton–Raphson from ``q_guess`` (its DOF replaced by the inputs), then eqs. 30 and 31
        with the factors of the converged configuration, the rockers checked against their joint
        limits: :meth:`solve_block` on a block of one.

        Args:
            q_guess: Initial guess (102,).
            sample: The motion's sample at the time (:meth:`PathMotion.sample` or a row of
                :meth:`PathMotion.sample_grid`); it becomes the cached sample of that time.
            tol: Newton tolerance, the floor of every row's (see :meth:`solve_position`).
            max_iterations: Largest number of Newton steps.

        Returns:
            A :class:`PaperStep`.

        Raises:
            InputError: ``q_guess`` is not a finite (102,) vector or ``sample`` not a
                :class:`~robotnik_pin.motion.modes.MotionSample`.
            ConvergenceError, SingularJacobianError: the position problem failed.
            GroundReachError: a wheel cannot reach the ground or a rocker leaves its range.
        """
        if not isinstance(sample, MotionSample):
            raise InputError(f"expected a MotionSample, got {type(sample).__name__}",
                             name="sample")
        q_guess = self._check_q(q_guess, "q_guess")
        self._sample = sample
        block = self.solve_block(q_guess[None], sample, tol=tol, max_iterations=max_iterations,
                                 jacobians=True)
        rates, p = block.rates, block.positions[0]
        J = rates.jacobian
        pos = PositionResult(p.q, True, p.iterations, p.residual_norm, p.history,
                             None if J is None else J[0])
        return PaperStep(pos, rates.velocity(0), rates.acceleration(0), rates.rocker_angles[0])

    def _one(self, q: np.ndarray, t: float) -> tuple[_State, _Jac, list[_LU | None], _Inputs]:
        """State, Φ_q and its factors at (q, t) as a block of one; singular raises."""
        inp = _Inputs.of(self.sample(t))
        st = self._state(q[None], inp)
        jac = self._jac_block(st)
        lus, rcond = self._factor_block(jac, np.array([True]))
        if not rcond[0] >= 1.0 / _COND_LIMIT:
            raise SingularJacobianError("singular reduced Jacobian", q=q,
                                        rows=singular_rows(self._full(jac.vals)[0][:, _DEP],
                                                           ROW_NAMES), time=float(t))
        return st, jac, lus, inp

    def solve_velocity(self, q: np.ndarray, t: float) -> VelocityResult:
        """Φ_q·q̇ = −Φ_t with the DOF rates known (eq. 30): q̇ (102,) and ‖Φ_q q̇ + Φ_t‖∞.

        Raises:
            SingularJacobianError: the reduced Jacobian is singular at ``q``.
        """
        q = self._check_q(q)
        _, jac, lus, inp = self._one(q, t)
        v, res = self._velocities(jac, lus, inp)
        return VelocityResult(v[0], float(res[0]), linear_converged(float(res[0]),
                                                                    self._phi_t(inp)))

    def solve_acceleration(self, q: np.ndarray, qd: np.ndarray, t: float) -> AccelerationResult:
        """Φ_q·q̈ = γ with the DOF accelerations known (eq. 31): q̈ (102,) and ‖Φ_q q̈ − γ‖∞.

        Raises:
            SingularJacobianError: the reduced Jacobian is singular at ``q``.
        """
        q, qd = self._check_q(q), self._check_q(qd, "qd")
        st, jac, lus, inp = self._one(q, t)
        a, res = self._accelerations(st, jac, lus, qd[None], inp)
        return AccelerationResult(a[0], float(res[0]), linear_converged(
            float(res[0]), self._gamma(st, qd[None], inp)))

    def rocker_angles(self, q: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
        """Joint angles (4,) of the rockers 2..5 from their rest angle (rad); (n, 4) for a block.

        Args:
            q: Configuration (102,), or a block (n, 102).
            R: Its body rotations (9, 3, 3) (or (n, 9, 3, 3)), if already known.
        """
        if R is None:
            q = np.asarray(q, float)
            R = self._rotations(q.reshape(*q.shape[:-1], NUM_POINTS, 6)[..., :9, 3:])[0]
        x = np.einsum("kj,...ij->...ki", self._R1r0[:, :, 0], R[..., 0, :, :])  # rest x, world
        c = np.einsum("...ki,...kij->...kj", x, R[..., 1:5, :, :])  # x·(columns of R_r)
        return np.arctan2(c[..., 2], c[..., 0])


class PaperSystem(Formulation):
    """The paper's formulation on the one formulation interface (:mod:`robotnik_pin.core.formulation`).

    q ∈ R^102 (Euclidean: ``integrate`` is q + dq), 102 rows: the paper's 100 equations (rows in
    :data:`ROW_NAMES`) and the two DOF rows θ6 − θ6(t), θ8 − θ8(t) (``dof_theta_6``,
    ``dof_theta_8``). Φ_q of the DOF rows selects the DOF columns, so :meth:`solve` is exactly the
    paper's elimination (eqs. 29–31, and points 10–17 before the LU: a 52 × 52 system); Φ_t of the
    DOF rows is −θ̇(t) and γ is θ̈(t). :func:`~robotnik_pin.core.solvers.newton` and
    :func:`~robotnik_pin.core.solvers.solve_rates` solve it as they solve the Pinocchio
    formulation. Its block methods (``update_block``, ``residual_block``, ``scale_block``,
    ``factor_block``, ``solve_block``, …) are the paper's batched internals, on which the one
    Newton (:func:`~robotnik_pin.core.solvers.newton_block`) solves the blocks of
    :meth:`PaperFormulation.solve_block` (the speed path of :func:`simulate_paper`);
    :meth:`prepare_block` sets the DOF of the guesses to θ(t).

    Args:
        paper: The formulation of one robot and one motion.
    """

    name = "paper"
    nq = NUM_VARIABLES
    nv = NUM_VARIABLES
    row_names = (*ROW_NAMES, "dof_theta_6", "dof_theta_8")
    max_block = 16  # BLOCK

    def __init__(self, paper: PaperFormulation) -> None:
        self.paper = paper

    def initial_guess(self, sample: MotionSample) -> np.ndarray:
        """:meth:`PaperFormulation.initial_guess` at the sample's time."""
        return self.paper.initial_guess(sample.t)

    def table_builder(self, times: np.ndarray, rows: int, block: int) -> _PaperTable:
        """The table is q, q̇, q̈ reshaped (the angles are variables, hence continuous)."""
        del times, rows, block
        return _PaperTable()

    def grid_inputs(self, grid: MotionGrid, start: int, m: int) -> _Inputs:
        """Rows ``start`` … ``start + m − 1`` of the grid as one block of inputs."""
        return _Inputs.of(grid, start, start + m)

    def rates_block(self, block: BlockData, result: Any, inputs: _Inputs, n: int, *,
                    jacobians: bool = False) -> PaperRates:
        """Eqs. 30 and 31 at the block's first n configurations, batched
        (:meth:`PaperFormulation._rates`: each 52 × 52 matrix factored once for both, the
        condition checked where Newton did not iterate, the rockers' joint limits)."""
        positions = result.positions[:n]
        whole = n == len(result.positions)
        final = self.converged_states(block, positions) if whole else None
        return self.paper._rates(positions, np.array(result.checked[:n], dtype=bool),
                                 inputs if whole else inputs.take(np.arange(n)), final, jacobians)

    def update(self, data: FormulationData, q: np.ndarray, sample: MotionSample) -> None:
        """The rotations, images and path state of q (:meth:`PaperFormulation._state`)."""
        q = np.asarray(q, dtype=float)
        inp = _Inputs.of(sample)
        data.q = q
        data.extra["inputs"] = inp
        data.extra["state"] = self.paper._state(q[None], inp)
        data.extra.pop("jac", None)

    def _jac(self, data: FormulationData) -> _Jac:
        if "jac" not in data.extra:  # Φ_q in the solvers' pieces, once per update
            data.extra["jac"] = self.paper._jac_block(data.extra["state"])
        return cast(_Jac, data.extra["jac"])

    def calc_position(self, data: FormulationData, sample: MotionSample) -> None:
        """Φ (100 paper rows + the 2 DOF rows); Φ_q stays in pieces until asked for."""
        inp = data.extra["inputs"]
        data.phi[:NUM_EQUATIONS] = self.paper._residual(data.extra["state"], inp)[0]
        data.phi[NUM_EQUATIONS:] = data.q[_DOF] - inp.wheel_angles[0]
        data.extra.pop("jac", None)

    def calc_scale(self, data: FormulationData, sample: MotionSample) -> None:
        """The paper rows' scales; the DOF rows': |θ(q)| + |θ(t)| (rad)."""
        inp = data.extra["inputs"]
        data.scale[:NUM_EQUATIONS] = self.paper._scale(data.extra["state"], inp)[0]
        data.scale[NUM_EQUATIONS:] = np.abs(data.q[_DOF]) + np.abs(inp.wheel_angles[0])

    def calc_velocity(self, data: FormulationData, sample: MotionSample) -> None:
        """Φ_t: the rheonomic pitch and roll rows, and −θ̇(t) of the DOF rows."""
        inp = data.extra["inputs"]
        data.phi_t[:NUM_EQUATIONS] = self.paper._phi_t(inp)[0]
        data.phi_t[NUM_EQUATIONS:] = -inp.wheel_rates[0]

    def calc_gamma(self, data: FormulationData, v: np.ndarray, sample: MotionSample) -> None:
        """γ = −Φ̇_q·q̇ − Φ_tt of the paper rows, θ̈(t) of the DOF rows."""
        inp = data.extra["inputs"]
        data.gamma[:NUM_EQUATIONS] = self.paper._gamma(data.extra["state"], v[None], inp)[0]
        data.gamma[NUM_EQUATIONS:] = inp.wheel_accelerations[0]

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """q + dq (natural coordinates)."""
        return q + dq

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """q1 − q0."""
        return q1 - q0

    def factor(self, data: FormulationData, *, velocity: bool = False,
               check: bool = False) -> tuple[Any, float]:
        """The 52 × 52 LU of the eliminated system and its reciprocal condition (getcon where
        ``check``; the systems of position and velocity are one)."""
        del velocity
        jac = self._jac(data)
        fresh = _Jac(jac.vals, jac.S.copy(), jac.SD, jac.T)  # getrf overwrites S
        lus, rcond = self.paper._factor_block(fresh, np.array([check]))
        if lus[0] is None:
            return None, 0.0
        return (fresh, lus), float(rcond[0])

    def solve(self, factors: Any, rhs: np.ndarray) -> np.ndarray:
        """x with Φ_q·x = rhs: the DOF from the DOF rows, the rest by elimination."""
        jac, lus = factors
        return self.paper._reduced_solve(jac, lus, rhs[None, :NUM_EQUATIONS],
                                         rhs[None, NUM_EQUATIONS:])[0]

    def matvec(self, data: FormulationData, x: np.ndarray, *, velocity: bool = False) -> np.ndarray:
        """Φ_q·x: the paper rows from the pieces, the DOF rows select θ6, θ8."""
        del velocity
        out = np.empty(NUM_VARIABLES)
        out[:NUM_EQUATIONS] = self.paper._matvec(self._jac(data), x[None])[0]
        out[NUM_EQUATIONS:] = x[_DOF]
        return out

    def jacobian_matrix(self, data: FormulationData, *, velocity: bool = False) -> np.ndarray:
        """The dense 102 × 102 Φ_q (the paper's 100 × 102 and the DOF selector rows)."""
        del velocity
        J = np.zeros((NUM_VARIABLES, NUM_VARIABLES))
        J[:NUM_EQUATIONS] = self.paper._full(self._jac(data).vals)[0]
        J[NUM_EQUATIONS + np.arange(2), _DOF] = 1.0
        return J

    def unreachable_wheels(self, sample: MotionSample) -> dict[int, tuple[float, float]]:
        """:func:`~robotnik_pin.core.solvers.ground_reach` at the sample's chassis pose."""
        return ground_reach(self.paper.robot, self.paper.motion.terrain, sample)

    # ------------------------------------------------------------------------------------------
    # Block methods: the paper's batched internals under the one Newton
    # ------------------------------------------------------------------------------------------
    def create_block_data(self, m: int) -> BlockData:
        """Block buffers: the batched state lives in ``extra`` (no per-configuration data)."""
        del m
        return BlockData()

    def inputs_of(self, samples: Sequence[MotionSample]) -> _Inputs:
        """The samples as one block of inputs (:class:`_Inputs`)."""
        parts = [_Inputs.of(s) for s in samples]
        if len(parts) == 1:
            return parts[0]
        return _Inputs(*(np.concatenate([getattr(p, f.name) for p in parts])
                         for f in fields(_Inputs)))

    def block_sample(self, inputs: _Inputs, i: int) -> MotionSample:
        """The motion's sample at configuration ``i``'s time."""
        return self.paper.sample(float(inputs.t[i]))

    def prepare_block(self, Q: np.ndarray, inputs: _Inputs) -> np.ndarray:
        """The DOF of the guesses set to θ(t): the DOF rows hold from the start and every step's
        DOF entries are 0, so Newton iterates the paper's reduced system (eq. 29 without the DOF
        columns) and the DOF rows cost no iteration."""
        Q[:, _DOF] = inputs.wheel_angles
        return Q

    def update_block(self, block: BlockData, Q: np.ndarray, inputs: _Inputs,
                     active: np.ndarray) -> None:
        """The batched state (:meth:`PaperFormulation._state`) of the active configurations;
        each state is kept (``extra["states"]``) for :meth:`converged_states`. A block of one made
        by :meth:`block_of` also moves its :class:`FormulationData` there."""
        block.active = active
        sub = inputs.take(active) if active.size < inputs.t.size else inputs
        st = self.paper._state(Q, sub)
        block.extra["inputs"], block.extra["state"] = sub, st
        block.extra.setdefault("states", []).append((active, st))
        if block.datas:
            data = block.datas[0]
            data.q, data.extra["inputs"], data.extra["state"] = Q[0], sub, st
            data.extra.pop("jac", None)

    def residual_block(self, block: BlockData, inputs: _Inputs) -> np.ndarray:
        """Φ (k, 102): the paper's 100 rows and the DOF rows."""
        st, sub = block.extra["state"], block.extra["inputs"]
        phi = np.concatenate([self.paper._residual(st, sub), st.q[:, _DOF] - sub.wheel_angles],
                             axis=1)
        if block.datas:
            block.datas[0].phi[:] = phi[0]
        return phi

    def scale_block(self, block: BlockData, inputs: _Inputs) -> np.ndarray:
        """Row scales (k, 102) (:meth:`calc_scale` of each)."""
        st, sub = block.extra["state"], block.extra["inputs"]
        scale = np.concatenate([self.paper._scale(st, sub),
                                np.abs(st.q[:, _DOF]) + np.abs(sub.wheel_angles)], axis=1)
        if block.datas:
            block.datas[0].scale[:] = scale[0]
        return scale

    def factor_block(self, block: BlockData, rows: np.ndarray,
                     check: Sequence[bool]) -> tuple[Any, Sequence[float] | np.ndarray]:
        """The 52 × 52 LU of each active configuration ``rows`` (Φ_q in the solvers' pieces,
        :meth:`PaperFormulation._jac_block`) and the reciprocal conditions (getcon where
        ``check``, 0 at an exact zero pivot)."""
        st = block.extra["state"]
        sub = st.take(rows) if rows.size < block.active.size else st
        jac = self.paper._jac_block(sub)
        lus, rcond = self.paper._factor_block(jac, np.asarray(check, dtype=bool))
        return (jac, lus), rcond

    def solve_block(self, factors: Any, rhs: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """x (k', 102) with Φ_q·x = rhs by the paper's elimination (the DOF from the DOF rows)."""
        jac, lus = factors
        if rows.size < len(lus):
            jac, lus = jac.take(rows), [lus[r] for r in rows.tolist()]
        return self.paper._reduced_solve(jac, lus, rhs[:, :NUM_EQUATIONS], rhs[:, NUM_EQUATIONS:])

    def integrate_block(self, Q: np.ndarray, dQ: np.ndarray) -> np.ndarray:
        """Q + dQ."""
        return Q + dQ

    def jacobian_block(self, block: BlockData, j: int) -> np.ndarray:
        """The dense 102 × 102 Φ_q of active configuration ``j``."""
        st = block.extra["state"].take(np.array([j]))
        J = np.zeros((NUM_VARIABLES, NUM_VARIABLES))
        J[:NUM_EQUATIONS] = self.paper._full(self.paper._jacobian_values(st))[0]
        J[NUM_EQUATIONS + np.arange(2), _DOF] = 1.0
        return J

    def converged_states(self, block: BlockData,
                         positions: Sequence[PositionResult]) -> _State:
        """The states of a block's solutions, one per configuration (all converged): each
        configuration's state at the iteration it converged (kept by :meth:`update_block`)."""
        parts = []
        for it, (active, st) in enumerate(block.extra["states"]):
            c = np.array([positions[i].iterations == it for i in active.tolist()])
            if c.any():
                parts.append((active[c], st.take(np.flatnonzero(c)) if not c.all() else st))
        if len(parts) == 1:
            return parts[0][1]
        order = np.argsort(np.concatenate([idx for idx, _ in parts]))
        return _State.join([state for _, state in parts]).take(order)

    def contact_rows(self, wheels: dict[int, tuple[float, float]]) -> list[str]:
        """The ground-point rows of the wheels' tyre points (``ground_{w+8}_z``, ``…_height``)."""
        return [r for w in wheels for r in (f"ground_{w + 8}_z", f"ground_{w + 8}_height")]

    def check_limits(self, q: np.ndarray, t: float) -> None:
        """GroundReachError when a rocker angle of q leaves its joint range."""
        qr = self.paper.rocker_angles(q)
        lo, hi = self.paper.rocker_limits[:, 0], self.paper.rocker_limits[:, 1]
        out = (qr < lo) | (qr > hi)
        if out.any():
            names = [self.paper.robot.corners[int(b)].corner.rocker_joint
                     for b in np.flatnonzero(out)]
            raise GroundReachError(
                f"joint(s) {', '.join(names)} beyond their limits to keep the wheels on the "
                f"ground: {qr[out]} rad", q=q, rows=names, time=float(t))


# ----------------------------------------------------------------------------------------------
# Trajectory
# ----------------------------------------------------------------------------------------------
def simulate_paper(
    robot: RobotModel,
    motion: PathMotion,
    times: np.ndarray,
    *,
    name: str = "paper",
    tol: float = 1e-12,
    progress: Callable[[int, int], None] | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> Trajectory:
    """Direct kinematics with the paper's 102-variable formulation at every time of ``times``.

    The configurations are solved in blocks of up to :data:`BLOCK` (1, 1, 2, 4, 8, 16, 16, … from the
    start of the run) by the one simulate loop (:func:`~robotnik_pin.core.trajectory.simulate_to`
    on :class:`PaperSystem`), each as :meth:`PaperFormulation.solve_block` does: Newton–Raphson on
    the reduced 100 × 100 systems (solved with points 10–17 eliminated, 52 × 52), then the velocity
    and acceleration problems with one LU per configuration at its converged q. Every
    configuration k of a block is predicted from the latest solved one, k₀ − 1:
    q + q̇·τ + ½q̈·τ² + ⅙·j·τ³ (τ = t_k − t_{k₀−1}, the jerk j from q̈ at k₀ − 1 and k₀ − 2), the
    DOF set to the inputs; so the block's configurations are independent. The
    motion is sampled per chunk (:meth:`~robotnik_pin.motion.modes.PathMotion.sample_grid`). The
    loop is :func:`simulate_paper_to` with one in-memory collector.

    Args:
        robot: The robot model (geometry).
        motion: The driving-mode closure (path, wheel inputs, flat terrain).
        times: Increasing times (s).
        name: Label of the result.
        tol: Newton tolerance on ‖Φ‖∞.
        progress: Called as ``progress(k, N)`` after each configuration is recorded.
        chunk_size: Configurations per chunk of the loop (the result does not depend on it).

    Returns:
        A :class:`~robotnik_pin.core.trajectory.Trajectory` whose ``q``, ``v``, ``a`` are the (N, 102)
        vectors q, q̇, q̈ of the paper (point-major, ``x, y, z, φ, θ, ψ``), and whose ``table`` is
        the same data reshaped to (N, 3, 17, 6): the angles are variables, hence continuous.

    Raises:
        InputError, ModeError: bad times or inputs contradicting the mode.
        ConvergenceError, SingularJacobianError: a solve failed.
        GroundReachError: a wheel cannot reach the ground or a rocker leaves its range.
    """
    collector = TrajectoryCollector()
    simulate_paper_to(robot, motion, times, [collector], name=name, tol=tol, progress=progress,
                      chunk_size=chunk_size)
    return collector.trajectory()


#: Largest block of configurations :func:`simulate_paper_to` solves at once; also the largest
#: lag of its predictor (docs/paper-formulation.md, "Speed").
BLOCK = PaperSystem.max_block


class _PaperTable:
    """The paper's table: q, q̇, q̈ (n, 102) of a chunk reshaped to (n, 3, 17, 6)."""

    def keep(self, row: int, block: BlockData, i: int, count: int) -> None:
        """Nothing to keep: the table is the variables themselves."""
        del row, block, i, count

    def __call__(self, n: int, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return np.stack([X.reshape(n, NUM_POINTS, 6) for X in (q, v, a)], axis=1)


def simulate_paper_to(
    robot: RobotModel,
    motion: PathMotion,
    times: np.ndarray,
    sinks: Sequence[TrajectorySink],
    *,
    name: str = "paper",
    tol: float = 1e-12,
    progress: Callable[[int, int], None] | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> None:
    """:func:`simulate_paper` streamed to ``sinks`` in chunks (memory: one chunk): the one
    simulate loop (:func:`~robotnik_pin.core.trajectory.simulate_to`) on :class:`PaperSystem`.

    Args:
        robot, motion, times, name, tol, progress, chunk_size: As :func:`simulate_paper`.
        sinks: Receivers of the chunks (:class:`~robotnik_pin.core.trajectory.TrajectorySink`);
            closed at the end, also on failure.

    Raises:
        As :func:`simulate_paper`, for the earliest configuration at fault.
    """
    simulate_to(robot, motion, times, sinks, formulation=PaperFormulation(robot, motion).system,
                name=name, tol=tol, progress=progress, chunk_size=chunk_size)
