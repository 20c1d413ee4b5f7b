"""Long drives: the solver's tolerances hold at any distance (docs/kinematics.md, "Tolerances").

Before the row scales, every run stopped once a wheel had turned ~1065 rad (117 m), where one ulp of
θ (2.3e-13 rad) exceeds the absolute tolerance of 1e-13. Independent truth here: case C's closed
forms (wheel spins linear in t, the chassis CM on a circle of known radius and height, its yaw and
roll), written in the tests from the parameters, and the paper's 102-variable formulation.
"""

from __future__ import annotations

import numpy as np
import pytest

from robotnik_pin.cli import main
from robotnik_pin.core.solvers import ROUNDOFF
from robotnik_pin.core.trajectory import simulate
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import simulate_paper

EPS = np.finfo(float).eps
RC = 2.0  # m, case C's default curve radius
DURATION = 3030.0  # s: 0.66 m/s × 3030 s = 1999.8 m
DT = 0.1  # s
TOL = 1e-13  # simulate's absolute Newton tolerance
POSE_TOL = 1e-9  # m and rad: the chassis pose against the closed form
RESIDUAL_TOL = 1e-10  # ‖Φ‖∞ at every configuration
AGREE_TOL = 1e-9  # paper vs Pinocchio formulation, every column


@pytest.fixture(scope="module")
def circle_2km(robot):
    """Case C's circle (R_c = 2 m, v = 6·R = 0.66 m/s) for 3030 s at dt = 0.1 s: 30 301 configs."""
    spec = case_motion("C", robot.params, duration=DURATION, radius=RC)
    return spec, simulate(robot, spec.motion, spec.times(DT), name="circle_2km")


def _speed(params) -> float:
    return 6.0 * params.wheel_radius  # case C's default v (m/s): case A's wheel speed times R


def test_2km_residual_at_every_configuration(robot, circle_2km):
    _, tr = circle_2km
    v = _speed(robot.params)
    assert tr.t.size == round(DURATION / DT) + 1
    assert v * tr.t[-1] > 1999.0  # metres driven
    assert np.all(np.isfinite(tr.residual))
    assert tr.residual.max() <= RESIDUAL_TOL, tr.residual.max()
    assert tr.velocity_residual.max() <= 1e-9 and tr.acceleration_residual.max() <= 1e-9


def test_2km_wheel_spins_are_linear_to_double_precision(robot, circle_2km):
    """θ6 = (v/R)(1 − a/(2R_c))·t, θ8 = (v/R)(1 + a/(2R_c))·t to a few ulps of θ at every time.

    The bound is the solver's: the driver row's tolerance tol + c·ε·(|θ| + π), plus 3 ε|θ| for
    rounding K·t here, the motion's θ*(t), and the table's angle (atan2 and the 2π turns).
    """
    _, tr = circle_2km
    p = robot.params
    v, R, a = _speed(p), p.wheel_radius, p.track
    for col, K in (("theta_6", (v / R) * (1.0 - a / (2.0 * RC))),
                   ("theta_8", (v / R) * (1.0 + a / (2.0 * RC)))):
        theta = tr.column(col)
        expected = K * tr.t
        bound = TOL + (ROUNDOFF + 3.0) * EPS * (np.abs(expected) + np.pi)
        err = np.abs(theta - expected)
        ulps = err / np.spacing(np.maximum(np.abs(expected), 1.0))
        print(f"{col}: final {theta[-1]:.6f} rad, max error {err.max():.3e} rad, "
              f"max {ulps[tr.t > 100].max():.1f} ulp beyond 100 s")
        assert np.all(err <= bound), (col, float(np.max(err - bound)))
    assert tr.column("theta_6")[-1] > 16000.0  # rad: 15 times the old 1065 rad limit


def test_2km_pose_on_the_circle(robot, circle_2km):
    """The CM runs on the circle of radius R_c + h·sin|ψ1| about (0, −R_c), at height h·cos ψ1.

    G(s) is on the right-hand circle of radius R_c from the origin, heading +x; the CM is
    G + h·R1·e_z, rolled outwards by ψ1 = K_bal·v²·κ = −K_bal·v²/R_c; the yaw is φ1 = −s/R_c.
    """
    _, tr = circle_2km
    p = robot.params
    v, h = _speed(p), p.cm_height
    psi = -p.roll_gain * v * v / RC
    s = v * tr.t
    r = RC + h * np.sin(abs(psi))
    np.testing.assert_allclose(tr.column("x_1"), r * np.sin(s / RC), rtol=0, atol=POSE_TOL)
    np.testing.assert_allclose(tr.column("y_1"), -RC + r * np.cos(s / RC), rtol=0, atol=POSE_TOL)
    np.testing.assert_allclose(tr.column("z_1"), h * np.cos(psi), rtol=0, atol=POSE_TOL)
    np.testing.assert_allclose(tr.column("psi_1"), psi, rtol=0, atol=POSE_TOL)
    np.testing.assert_allclose(tr.column("phi_1"), -s / RC, rtol=0, atol=POSE_TOL)
    assert tr.column("phi_1")[-1] < -999.0  # rad: 159 laps of yaw


def test_paper_formulation_long_drive_agrees(robot):
    """Case A for 1000 s at dt = 1 s (θ = 6000 rad, 660 m): both formulations, every column."""
    spec = case_motion("A", robot.params, duration=1000.0)
    times = spec.times(1.0)
    paper = simulate_paper(robot, spec.motion, times)
    pin_tr = simulate(robot, spec.motion, times)
    assert paper.residual.max() <= RESIDUAL_TOL and pin_tr.residual.max() <= RESIDUAL_TOL
    diff = np.abs(paper.to_csv_frame().to_numpy() - pin_tr.to_csv_frame().to_numpy())
    print(f"max |paper − Pinocchio| over 1001 configurations: {diff.max():.3e}")
    assert diff.max() <= AGREE_TOL
    # θ = 6·t, x1 = R·θ: closed forms, in both
    for tr in (paper, pin_tr):
        theta = tr.column("theta_6")
        assert np.all(np.abs(theta - 6.0 * tr.t) <= TOL + (ROUNDOFF + 3) * EPS * (6.0 * tr.t + 4))
        np.testing.assert_allclose(tr.column("x_1"), robot.params.wheel_radius * 6.0 * tr.t,
                                   rtol=0, atol=1e-10)


def test_cli_case_a_1000_s(tmp_path):
    """The run of the issue: it stopped at t = 177.5 s."""
    assert main(["case", "A", "--duration", "1000", "--dt", "0.1", "--out", str(tmp_path)]) == 0
    csv = next(tmp_path.glob("*.csv"))
    with csv.open() as f:
        header = f.readline().strip().split(",")
        rows = sum(1 for _ in f)
    assert rows == 10001 and header[0] == "t"
