"""Tests of the rank analysis and the system as printed (robotnik_pin.paper.analysis).

Independent checks: the counts and rank of the consistent system against the paper's 40/24/16/16/4
layout and its two DOF; the variable names against the CSV's position columns; the analytic Φ_q of
every printed variant against central finite differences of its Φ; the replaced rows against the
paper's equations written out here (eq. (8) x_w − R·θ_w, eqs. (9)–(12)); the rank deficiency of the
system as printed (rank 99, a free y translation, contradicting rear rolling rows when θ6 ≠ θ8).
"""

from __future__ import annotations

import numpy as np
import pytest

from robotnik_pin.core.trajectory import csv_columns
from robotnik_pin.exceptions import InputError, ModeError
from robotnik_pin.motion.modes import PathMotion, PolynomialInputs
from robotnik_pin.motion.paths import Line
from robotnik_pin.paper.analysis import (
    equation_breakdown,
    printed_row_names,
    printed_variant,
    printed_variant_analysis,
)
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import (
    NUM_EQUATIONS,
    NUM_VARIABLES,
    ROW_NAMES,
    PaperFormulation,
)

DURATION = 1.0  # s
FD_REL_TOL = 1e-7  # |analytic − FD| ≤ 1e-7 · max(1, |analytic|max)

# The paper's rows (0-based) that the printed system replaces, written out from its layout:
ROLLING_ROWS = (67, 71, 75, 79)  # Φ68, Φ72, Φ76, Φ80: 4th row of each tyre–ground pair
CHASSIS_ROWS = (96, 97, 98, 99)  # Φ97–Φ100
AXIS_ROWS = tuple(r for k in range(4) for r in (5 * k + 3, 5 * k + 4)) + tuple(
    r for k in range(4) for r in (20 + 5 * k + 3, 20 + 5 * k + 4))  # Φ4, Φ5 of every pair
TYRE_ROWS = tuple(40 + 6 * k + c for k in range(4) for c in range(3))  # the tyre points' x, y, z


def _case_a(robot) -> PathMotion:
    return case_motion("A", robot.params, duration=DURATION).motion


def test_equation_breakdown(robot):
    motion = case_motion("C", robot.params, duration=DURATION).motion
    b = equation_breakdown(robot, motion, t=0.5)
    print({g["key"]: (g["count"], g["rows"]) for g in b["groups"]})
    print("reduced", b["reduced"]["rank"], b["reduced"]["condition"])
    print("full", b["full"]["rank"], b["full"]["condition"])
    assert [g["count"] for g in b["groups"]] == [40, 24, 16, 16, 4]
    assert [g["rows"] for g in b["groups"]] == [(1, 40), (41, 64), (65, 80), (81, 96), (97, 100)]
    assert b["variables"] == 102 and b["equations"] == 100
    assert b["dof"] == {"names": ["theta_6", "theta_8"], "indices": [34, 46]}
    assert b["residual"] < 1e-12
    assert b["reduced"]["shape"] == (100, 100) and b["reduced"]["rank"] == 100
    assert b["full"]["shape"] == (100, 102) and b["full"]["rank"] == 100
    assert b["reduced"]["condition"] < 1e3
    sv = b["reduced"]
    assert sv["condition"] == pytest.approx(sv["singular_value_max"] / sv["singular_value_min"],
                                            rel=1e-12)


def test_breakdown_names_the_variables_as_the_csv(robot):
    """The breakdown's 102 names are the CSV's position columns, in order, and its row names the
    100 distinct rows of Φ, group by group."""
    b = equation_breakdown(robot, _case_a(robot), t=0.5)
    positions = [c for c in csv_columns()[1:] if not c.startswith("d")]
    assert b["variable_names"] == positions and len(positions) == NUM_VARIABLES
    rows = [n for g in b["groups"] for n in g["row_names"]]
    assert len(rows) == len(set(rows)) == NUM_EQUATIONS
    assert [len(g["row_names"]) for g in b["groups"]] == [g["count"] for g in b["groups"]]


def test_printed_row_names():
    """The replaced rows carry the paper's equation; every other row keeps its name."""
    names = printed_row_names()
    assert [names[r] for r in ROLLING_ROWS] == [f"rolling_{w}_eq8" for w in (6, 7, 8, 9)]
    assert [names[r] for r in CHASSIS_ROWS] == ["chassis_z_eq9", "chassis_phi_eq10",
                                                "chassis_theta_eq11", "chassis_psi_eq12"]
    changed = {i for i in range(NUM_EQUATIONS) if names[i] != ROW_NAMES[i]}
    assert changed == set(ROLLING_ROWS) | set(CHASSIS_ROWS)
    both = printed_row_names(axes="printed", tyre="printed")
    assert both[3:5] == ("revolute_B6_cross_x", "revolute_B6_cross_y")
    assert both[23:25] == ("revolute_C2_cross_x", "revolute_C2_cross_y")
    assert both[40:43] == ("tyre_10_x_printed", "tyre_10_y_printed", "tyre_10_z_printed")
    changed = {i for i in range(NUM_EQUATIONS) if both[i] != ROW_NAMES[i]}
    assert changed == set(ROLLING_ROWS) | set(CHASSIS_ROWS) | set(AXIS_ROWS) | set(TYRE_ROWS)
    assert len(set(both)) == NUM_EQUATIONS


@pytest.mark.parametrize("axes, tyre", [("consistent", "consistent"), ("printed", "consistent"),
                                        ("consistent", "printed")])
def test_printed_variant_jacobian_against_finite_differences(robot, axes, tyre):
    pf = PaperFormulation(robot, _case_a(robot))
    t = 0.5
    q = pf.solve_position(pf.initial_guess(t), t, max_iterations=40, raise_on_failure=True).q
    q = q + 0.05 * np.random.default_rng(3).standard_normal(NUM_VARIABLES)
    _, J = printed_variant(pf, q, t, axes=axes, tyre=tyre)
    h = 1e-6
    fd = np.zeros_like(J)
    for j in range(NUM_VARIABLES):
        dq = np.zeros(NUM_VARIABLES)
        dq[j] = h
        fd[:, j] = (printed_variant(pf, q + dq, t, axes=axes, tyre=tyre)[0]
                    - printed_variant(pf, q - dq, t, axes=axes, tyre=tyre)[0]) / (2 * h)
    err = np.max(np.abs(J - fd))
    print(axes, tyre, "max |Φ_q − FD|", err)
    assert err <= FD_REL_TOL * max(1.0, float(np.max(np.abs(J))))


def test_printed_variant_rows(robot):
    """Rows the paper prints the same are the consistent system's; eqs. (8)–(12) as written."""
    motion = _case_a(robot)
    pf = PaperFormulation(robot, motion)
    t = 0.5
    q = pf.solve_position(pf.initial_guess(t), t, max_iterations=40, raise_on_failure=True).q
    q = q + 0.05 * np.random.default_rng(4).standard_normal(NUM_VARIABLES)
    phi, J = printed_variant(pf, q, t)
    same = [i for i in range(NUM_EQUATIONS) if i not in ROLLING_ROWS + CHASSIS_ROWS]
    np.testing.assert_allclose(phi[same], pf.residual(q, t)[same], rtol=0, atol=1e-14)
    np.testing.assert_allclose(J[same], pf.jacobian(q, t)[same], rtol=0, atol=1e-14)
    R = robot.params.wheel_radius
    for row, w in zip(ROLLING_ROWS, (6, 7, 8, 9), strict=True):
        x, theta = 6 * (w - 1), 6 * (w - 1) + 4  # x_w, θ_w
        assert phi[row] == pytest.approx(q[x] - R * q[theta], abs=1e-14)
    z0 = motion.terrain.ground_height + robot.params.cm_height  # ground z0 plus the CM height h
    np.testing.assert_allclose(phi[list(CHASSIS_ROWS)], [q[2] - z0, q[3], q[4], q[5]], atol=1e-14)


def test_printed_system_is_rank_deficient(robot):
    a = printed_variant_analysis(robot, _case_a(robot), t=0.5, dtheta=0.1)
    rc, pa = a["rolling_chassis"], a["printed_axes"]
    print("printed (eq. 8 ×4, eqs. 9–12): reduced rank", rc["reduced"]["rank"],
          "smallest σ", rc["reduced"]["smallest_singular_values"], "full rank", rc["full"]["rank"])
    print("  left null rows", rc["left_null_rows"])
    print("  lsq θ6 = θ8:", rc["lsq_equal"], " θ8 = θ6 + 0.1:", rc["lsq_unequal"])
    print("printed Φ4/Φ5 too: reduced rank", pa["reduced"]["rank"], "full", pa["full"]["rank"])
    assert rc["reduced"]["rank"] == 99 and rc["reduced"]["singular_value_min"] < 1e-12
    assert rc["full"]["rank"] == 100
    assert rc["null_y_overlap"] > 1 - 1e-9  # the free direction: y translation of everything
    assert {"rolling_6_eq8", "rolling_8_eq8"} <= set(rc["left_null_rows"])  # redundant pair
    assert rc["lsq_equal"]["max"] < 1e-12  # θ6 = θ8: consistent (but y1 arbitrary)
    assert rc["lsq_unequal"]["max"] > 1e-4  # θ6 ≠ θ8: no solution
    assert pa["reduced"]["rank"] == 91
    assert a["printed_tyre_residual"] > 0.1  # Φ45–47 as printed: a point turning with the tyre
    assert a["expected_unequal_max"] == pytest.approx(0.5 * robot.params.wheel_radius * 0.1)


def test_bad_inputs(robot):
    pf = PaperFormulation(robot, _case_a(robot))
    with pytest.raises(InputError, match=r"unknown variant axes='cross'") as err:
        printed_variant(pf, np.zeros(NUM_VARIABLES), 0.0, axes="cross")
    assert err.value.name == "variant"
    with pytest.raises(InputError):
        printed_variant(pf, np.zeros(NUM_VARIABLES - 1), 0.0)
    motion = PathMotion(robot.params, Line(length=5.0), PolynomialInputs([0, 6], [0, 6.5]),
                        mode="a.1.2.2")
    with pytest.raises(ModeError):
        equation_breakdown(robot, motion)
