"""Rank, conditioning and the system as printed: analysis of the paper's 102-variable formulation.

:func:`equation_breakdown` reports the row groups of Φ (:mod:`robotnik_pin.paper.formulation`), the
102 variables and the two DOF, and the rank and condition number of the reduced (100 × 100) and full
(100 × 102) Jacobian at a configuration solved by Newton. :func:`printed_variant` builds Φ and the
analytic Φ_q of the system as printed in the paper (eq. (8) for all four wheels, eqs. (9)–(12), and
optionally Φ4/Φ5 and Φ45–Φ47 as printed); :func:`printed_variant_analysis` reports its rank
deficiency, its free direction and the inconsistency of the rolling rows when θ6 ≠ θ8
(docs/paper-notes.md §8.4, docs/paper-formulation.md).

This module only reads the formulation: it evaluates the consistent system through
:class:`~robotnik_pin.paper.formulation.PaperFormulation` and changes the rows that the paper prints
differently, using the formulation's row layout.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robotnik_pin.exceptions import InputError
from robotnik_pin.motion.modes import PathMotion
from robotnik_pin.paper.formulation import (
    _AX_ROWS,
    _B_AX,
    _C_AX,
    _DEP,
    _DOF,
    _ROLL4,
    _ROW_PITCH,
    _ROW_ROLL,
    _ROW_YAW,
    _ROW_Z1,
    _T_PT,
    DOF_INDICES,
    GROUPS,
    NUM_EQUATIONS,
    NUM_VARIABLES,
    ROW_NAMES,
    VARIABLE_NAMES,
    PaperFormulation,
    _skew,
    variable_index,
    variable_names,
)
from robotnik_pin.robot.model import RobotModel

__all__ = [
    "equation_breakdown",
    "printed_row_names",
    "printed_variant",
    "printed_variant_analysis",
]


def _svd_report(J: np.ndarray) -> dict[str, Any]:
    sv = np.linalg.svd(J, compute_uv=False)
    tol = sv.max() * max(J.shape) * np.finfo(float).eps
    rank = int(np.sum(sv > tol))
    return {
        "shape": J.shape,
        "rank": rank,
        "condition": float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf,
        "singular_value_max": float(sv[0]),
        "singular_value_min": float(sv[-1]),
        "smallest_singular_values": [float(x) for x in sv[-4:]],
        "rank_tolerance": float(tol),
    }


def _solved(pf: PaperFormulation, t: float) -> np.ndarray:
    return pf.solve_position(pf.initial_guess(t), t, max_iterations=40,
                             raise_on_failure=True).q


def equation_breakdown(robot: RobotModel, motion: PathMotion, t: float = 0.0) -> dict[str, Any]:
    """The row groups of Φ, the variables and DOF, and the rank of Φ_q at a solved configuration.

    Args:
        robot: The robot model.
        motion: The driving-mode closure.
        t: Time (s) of the sample configuration, solved by Newton from the initial guess.

    Returns:
        A dict with ``groups`` (each: ``key``, ``name``, ``count``, ``rows`` (first, last, 1-based),
        ``printed``, ``row_names``), ``equations`` (100), ``variables`` (102),
        ``variable_names`` (the 102 names of :func:`variable_names`, in order), ``dof`` (names,
        0-based indices), ``time``, ``mode``, ``residual`` (‖Φ‖∞ at the solution), ``reduced`` and
        ``full``: rank, condition number and extreme singular values of the 100 × 100 reduced and
        the 100 × 102 full Jacobian.
    """
    pf = PaperFormulation(robot, motion)
    q = _solved(pf, t)
    J = pf.jacobian(q, t)
    return {
        "groups": [{"key": g.key, "name": g.title, "count": g.count, "rows": g.rows,
                    "printed": g.printed, "row_names": list(ROW_NAMES[g.slice])}
                   for g in GROUPS],
        "equations": NUM_EQUATIONS,
        "variables": NUM_VARIABLES,
        "variable_names": variable_names(),
        "dof": {"names": [VARIABLE_NAMES[i] for i in DOF_INDICES], "indices": list(DOF_INDICES)},
        "time": float(t),
        "mode": pf.sample(t).mode,
        "residual": float(np.max(np.abs(pf.residual(q, t)))),
        "reduced": _svd_report(J[:, _DEP]),
        "full": _svd_report(J),
    }


def printed_row_names(axes: str = "consistent", tyre: str = "consistent") -> tuple[str, ...]:
    """Row names of :func:`printed_variant`: the replaced rows carry the paper's equation."""
    names = list(ROW_NAMES)
    for k, row in enumerate(_ROLL4.tolist()):
        names[row] = f"rolling_{6 + k}_eq8"  # x_w − R θ_w
    for row, eq in ((_ROW_Z1, 9), (_ROW_YAW, 10), (_ROW_PITCH, 11), (_ROW_ROLL, 12)):
        names[row] = f"{ROW_NAMES[row]}_eq{eq}"
    if axes == "printed":
        for row in _AX_ROWS.tolist():
            names[row] = names[row].replace("axis1", "cross_x").replace("axis2", "cross_y")
    if tyre == "printed":
        for row in _T_PT.ravel().tolist():
            names[row] += "_printed"
    return tuple(names)


def printed_variant(pf: PaperFormulation, q: np.ndarray, t: float, *, axes: str = "consistent",
                    tyre: str = "consistent") -> tuple[np.ndarray, np.ndarray]:
    """Φ and Φ_q (analytic) of the system as printed in the paper, straight-line mode a.1.x.2.

    Rows replaced in the consistent system:

    - (c) the 4th row of each contact pair becomes eq. (8)/Φ44, x_w − R·θ_w for w = 6..9;
    - (e) become eqs. (9)–(12): z1 − (z0 + h), φ1, θ1, ψ1 (no lateral equation);
    - ``axes="printed"``: Φ4, Φ5 of every pair as printed, the x and y components of
      (R_i k) × (R_j k) (the two joint axes), instead of (R_i k)·(R_j m) = 0;
    - ``tyre="printed"``: Φ45–Φ47, A = B − R·R_w e_z (a point fixed on the tyre), instead of the
      lowest point B − R·u.

    Args:
        pf: The formulation (geometry, motion).
        q: Configuration (102,).
        t: Time (s).
        axes: ``"consistent"`` or ``"printed"``.
        tyre: ``"consistent"`` or ``"printed"``.

    Returns:
        (Φ (100,), Φ_q (100, 102)).
    """
    if axes not in ("consistent", "printed") or tyre not in ("consistent", "printed"):
        raise InputError(f"unknown variant axes={axes!r}, tyre={tyre!r}", name="variant")
    q = pf._check_q(q)
    sm = pf.sample(t)
    st = pf._state(q, sm)
    phi = pf._residual(st, sm)
    J = pf._jacobian(st).copy()
    for k, row in enumerate(_ROLL4.tolist()):
        w = 6 + k
        J[row] = 0.0
        J[row, variable_index(w, "x")] = 1.0
        J[row, variable_index(w, "theta")] = -pf.radius
        phi[row] = q[variable_index(w, "x")] - pf.radius * q[variable_index(w, "theta")]
    for row, coord, target in ((_ROW_Z1, "z", pf.ground_height + pf.cm_height),
                               (_ROW_YAW, "phi", 0.0), (_ROW_PITCH, "theta", 0.0),
                               (_ROW_ROLL, "psi", 0.0)):
        J[row] = 0.0
        J[row, variable_index(1, coord)] = 1.0
        phi[row] = q[variable_index(1, coord)] - target
    E = st.E
    if axes == "printed":
        R = st.R
        pairs = [(_B_AX[k], 1 + k, 5 + k, R[1 + k] @ pf._kBr[k], R[5 + k] @ pf._kBw[k])
                 for k in range(4)]
        pairs += [(_C_AX[k], 0, 1 + k, R[0] @ pf._kC1[k], R[1 + k] @ pf._kCr[k])
                  for k in range(4)]
        for rows, i, j, a, b in pairs:
            Sa, Sb = np.cross(np.eye(3), a), np.cross(np.eye(3), b)  # rows: e_m × v = −[v]× col
            Sa, Sb = -Sa.T, -Sb.T  # [a]×, [b]×
            Di = Sb @ Sa @ E[i]  # ∂(a × b)/∂e_i
            Dj = -Sa @ Sb @ E[j]
            J[rows] = 0.0
            J[np.ix_(rows, 6 * i + np.arange(3, 6))] = Di[:2]
            J[np.ix_(rows, 6 * j + np.arange(3, 6))] = Dj[:2]
            phi[rows] = np.cross(a, b)[:2]
    if tyre == "printed":
        for k in range(4):
            w = 5 + k
            v = st.R[w][:, 2]
            rows = _T_PT[k]
            J[np.ix_(rows, 6 * w + np.arange(3, 6))] = pf.radius * _skew(v) @ E[w]
            phi[rows] = q[6 * w:6 * w + 3] - pf.radius * v - q[6 * (9 + k):6 * (9 + k) + 3]
    return phi, J


def _gauss_newton(pf: PaperFormulation, q: np.ndarray, t: float, dof: np.ndarray,
                  *, iterations: int = 30, axes: str = "consistent"
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares solution of the printed system (minimum-norm steps), DOF fixed."""
    q = q.copy()
    q[_DOF] = dof
    phi = np.zeros(NUM_EQUATIONS)
    for _ in range(iterations):
        phi, J = printed_variant(pf, q, t, axes=axes)
        step = np.linalg.lstsq(J[:, _DEP], -phi, rcond=None)[0]
        q[_DEP] += step
        if np.max(np.abs(step)) < 1e-15:
            break
    phi, _ = printed_variant(pf, q, t, axes=axes)
    return q, phi


def printed_variant_analysis(robot: RobotModel, motion: PathMotion, t: float = 0.5, *,
                             dtheta: float = 0.1) -> dict[str, Any]:
    """Rank and consistency of the system as printed, at a solved straight-line configuration.

    Evaluates :func:`printed_variant` at the solution of the consistent system at ``t`` (a
    straight-line mode along X, e.g. case A) and reports the SVD of its reduced and full
    Jacobians, the overlap of the reduced null vector with a uniform y translation of all 17
    points, and the least-squares residual of the printed system with θ6 = θ8 and with
    θ8 = θ6 + ``dtheta``.

    Args:
        robot: The robot model.
        motion: A straight-line motion along X (heading 0).
        t: Time (s) of the configuration.
        dtheta: Offset of θ8 for the inconsistency test (rad).

    Returns:
        A dict keyed by variant (``rolling_chassis``: eq. 8 for the four wheels and eqs. 9–12;
        ``printed_axes``: the same with Φ4, Φ5 as printed) with ``reduced``/``full`` SVD reports,
        ``null_y_overlap`` (|cos| between the reduced null vector and a y translation),
        ``left_null_rows`` (the rows of the reduced left null vector, i.e. the redundant rows),
        ``lsq_equal`` and ``lsq_unequal`` (‖Φ‖∞, ‖Φ‖₂, x1, y1 of the least-squares solution);
        ``printed_tyre_residual``: ‖Φ45–Φ47 as printed‖∞ at the consistent solution (m), and
        ``expected_unequal_max`` = R·Δθ/2, the residual if only the two rear rolling rows shared
        the contradiction.
    """
    pf = PaperFormulation(robot, motion)
    q = _solved(pf, t)
    out: dict[str, Any] = {"time": float(t), "mode": pf.sample(t).mode,
                           "theta": [float(q[i]) for i in DOF_INDICES]}
    ymove = np.zeros(NUM_VARIABLES)
    ymove[1::6] = 1.0
    ymove = ymove[_DEP] / np.linalg.norm(ymove[_DEP])
    for key, variant in (("rolling_chassis", {}), ("printed_axes", {"axes": "printed"})):
        _, J = printed_variant(pf, q, t, **variant)
        names = printed_row_names(**variant)
        Jd = J[:, _DEP]
        U, _, Vt = np.linalg.svd(Jd)
        left = U[:, -1]
        order = np.argsort(np.abs(left))[::-1]
        entry: dict[str, Any] = {
            "reduced": _svd_report(Jd), "full": _svd_report(J),
            "null_y_overlap": float(abs(Vt[-1] @ ymove)),
            "left_null_rows": {names[i]: float(left[i]) for i in order[:6]
                               if abs(left[i]) > 1e-3},
        }
        # an offset guess: the printed x_w = Rθ_w hold only with the wheels' phase
        guess = q.copy()
        for dof_key, dof in (("lsq_equal", q[_DOF]),
                             ("lsq_unequal", q[_DOF] + np.array([0.0, dtheta]))):
            qs, ph = _gauss_newton(pf, guess, t, dof, axes=variant.get("axes", "consistent"))
            entry[dof_key] = {"max": float(np.max(np.abs(ph))),
                              "norm2": float(np.linalg.norm(ph)),
                              "y1": float(qs[1]), "x1": float(qs[0])}
        out[key] = entry
    phi_t, _ = printed_variant(pf, q, t, tyre="printed")
    out["printed_tyre_residual"] = float(np.max(np.abs(phi_t[_T_PT])))
    out["expected_unequal_max"] = 0.5 * pf.radius * dtheta
    return out
