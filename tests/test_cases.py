"""The paper's cases A, B, C against closed forms, finite differences and yourdfpy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from scipy.optimize import minimize_scalar

from robotnik_pin.core.points import COORDINATES, NUM_POINTS
from robotnik_pin.paper.cases import K_A, K_B, case_motion

REPO_URDF = Path(__file__).resolve().parents[1] / "urdf" / "robotnik.urdf"
TOL = 1e-10
NEWTON_TOL = 1e-13


def test_case_a_closed_form(robot, solved_cases):
    spec, tr = solved_cases["A"]
    R = robot.wheel_radius
    t = tr.t
    assert spec.mode == "a.1.2.2" and set(tr.modes) == {"a.1.2.2"}
    np.testing.assert_allclose(tr.column("x_1") - tr.column("x_1")[0], R * K_A * t, atol=TOL)
    np.testing.assert_allclose(tr.column("dx_1"), R * K_A, atol=TOL)
    np.testing.assert_allclose(tr.column("ddx_1"), 0.0, atol=TOL)
    for c in ("y_1", "z_1", "phi_1", "theta_1", "psi_1"):
        np.testing.assert_allclose(tr.column(c), tr.column(c)[0], atol=TOL)
    np.testing.assert_allclose(tr.column("z_1"), robot.params.cm_height, atol=TOL)
    np.testing.assert_allclose(tr.column("theta_6"), K_A * t, atol=TOL)
    assert tr.column("theta_6")[-1] == pytest.approx(60.0, abs=1e-9)  # unwrapped
    np.testing.assert_allclose(tr.column("theta_7"), tr.column("theta_6"), atol=TOL)
    np.testing.assert_allclose(tr.column("theta_9"), tr.column("theta_8"), atol=TOL)
    np.testing.assert_allclose(tr.column("theta_8"), tr.column("theta_6"), atol=TOL)


def test_case_b_closed_form(robot, solved_cases):
    _, tr = solved_cases["B"]
    R, t = robot.wheel_radius, tr.t
    assert set(tr.modes) == {"a.1.2.1"}
    np.testing.assert_allclose(tr.column("x_1") - tr.column("x_1")[0], R * K_B * t**2, atol=TOL)
    np.testing.assert_allclose(tr.column("dx_1"), 2 * R * K_B * t, atol=TOL)
    np.testing.assert_allclose(tr.column("ddx_1"), 2 * R * K_B, atol=TOL)
    np.testing.assert_allclose(tr.column("y_1"), 0.0, atol=TOL)
    np.testing.assert_allclose(tr.column("ddy_1"), 0.0, atol=TOL)
    np.testing.assert_allclose(tr.column("theta_6"), K_B * t**2, atol=TOL)
    # Traction pitches the nose up by K_pitch·s̈ (docs/kinematics.md).
    np.testing.assert_allclose(tr.column("theta_1"), -robot.params.pitch_gain * 2 * R * K_B,
                               atol=TOL)


def test_case_c_circle(robot, solved_cases):
    _, tr = solved_cases["C"]
    p = robot.params
    R, a, h, rc = p.wheel_radius, p.track, p.cm_height, 2.0
    v = K_A * R
    assert set(tr.modes) == {"a.2.2"}
    x, y = tr.column("x_1"), tr.column("y_1")
    psi = tr.column("psi_1")
    # Roll ψ1 = K_bal v² κ with κ = −1/R_c: the chassis leans outwards (to +y at t = 0).
    np.testing.assert_allclose(psi, -p.roll_gain * v**2 / rc, atol=TOL)
    # Rod 1 on the circle of radius R_c around (0, −R_c), shifted outwards by h·sin|ψ| (eq. 13).
    r = np.hypot(x, y + rc)
    np.testing.assert_allclose(r, rc + h * np.sin(abs(psi)), atol=TOL)
    assert y[0] > 0  # shifted outwards at the start
    # Constant speed, centripetal acceleration v_cm²/r towards the centre.
    vx, vy = tr.column("dx_1"), tr.column("dy_1")
    ax, ay = tr.column("ddx_1"), tr.column("ddy_1")
    speed = np.hypot(vx, vy)
    np.testing.assert_allclose(speed, speed[0], atol=TOL)
    np.testing.assert_allclose(speed[0], v * r[0] / rc, atol=TOL)
    radial = np.stack([-x, -rc - y]) / r
    acc = np.stack([ax, ay])
    np.testing.assert_allclose(np.einsum("ij,ij->j", acc, radial), speed**2 / r, atol=TOL)
    np.testing.assert_allclose(radial[0] * acc[1] - radial[1] * acc[0], 0.0, atol=TOL)
    # Yaw from the inner wheel's arc, eq. (18): φ1 = −θ6·R/(R_c − a/2).
    np.testing.assert_allclose(tr.column("phi_1"), -tr.column("theta_6") * R / (rc - a / 2),
                               atol=TOL)
    # The inner (right, 6) rear wheel turns slower, by the ideal differential-drive ratio.
    w6, w8 = tr.column("dtheta_6"), tr.column("dtheta_8")
    assert np.all(w6 < w8)
    np.testing.assert_allclose(w6 / w8, (1 - a / (2 * rc)) / (1 + a / (2 * rc)), atol=TOL)


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_residuals_and_contacts(solved_cases, case):
    _, tr = solved_cases[case]
    assert np.max(tr.residual) <= TOL
    for i in range(10, 18):
        np.testing.assert_allclose(tr.column(f"z_{i}"), 0.0, atol=TOL)
    for i in range(14, 18):
        for c in ("phi", "theta", "psi"):
            np.testing.assert_array_equal(tr.column(f"{c}_{i}"), 0.0)


@pytest.fixture(scope="module")
def case_d(robot):
    from robotnik_pin.core.trajectory import simulate
    from robotnik_pin.paper.cases import case_motion

    spec = case_motion("D", robot.params)
    return spec, simulate(robot, spec.motion, spec.times(0.01), name="case_D")


@pytest.mark.parametrize("case", ["A", "C", "D"])
def test_every_wheel_touches_the_ground_per_yourdfpy(solved_cases, case_d, case):
    """Independent check: yourdfpy places the wheels; the lowest rim point is found numerically."""
    _, tr = case_d if case == "D" else solved_cases[case]
    urdf = yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)
    R = 0.11
    from robotnik_pin.robot.model import load_robot

    robot = load_robot()
    m = robot.model
    import pinocchio as pin

    for k in range(0, tr.t.size, 97):
        q = tr.q[k]
        urdf.update_cfg({j: q[m.joints[m.getJointId(j)].idx_q] for j in urdf.actuated_joint_names})
        base = pin.XYZQUATToSE3(q[:7]).homogeneous
        for wheel in ("wheel_rr", "wheel_fr", "wheel_rl", "wheel_fl"):
            T = base @ urdf.get_transform(wheel, "base_link")

            def rim_z(beta, T=T):
                return (T @ np.array([R * np.cos(beta), 0.0, R * np.sin(beta), 1.0]))[2]

            best = min((minimize_scalar(rim_z, bounds=(b - 1.0, b + 1.0), method="bounded",
                                        options={"xatol": 1e-12}) for b in
                        np.linspace(0, 2 * np.pi, 7)[:-1]), key=lambda r: r.fun)
            assert abs(best.fun) <= 1e-10, (case, k, wheel, best.fun)


def _fd_check(tr):
    """Velocities and accelerations against central differences of the CSV's positions.

    Central differences err by dt²/6·|x'''| (first) and dt²/12·|x''''| (second); the higher
    derivatives are estimated from the solved accelerations by differences, with a safety factor 4,
    plus the noise of the positions themselves: round-off 64·eps·|x| and the Newton tolerance
    (‖Φ‖∞ ≤ 1e-13, positions to 10× that), divided by dt (resp. dt²).
    """
    df = tr.to_csv_frame()
    dt = tr.dt
    eps = np.finfo(float).eps
    for i in range(1, NUM_POINTS + 1):
        for c in COORDINATES:
            x = df[f"{c}_{i}"].to_numpy()
            v = df[f"d{c}_{i}"].to_numpy()
            a = df[f"dd{c}_{i}"].to_numpy()
            fd1 = (x[2:] - x[:-2]) / (2 * dt)
            fd2 = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
            jerk = np.abs(np.gradient(a, dt))
            snap = np.abs(np.gradient(np.gradient(a, dt), dt))
            noise = 64 * eps * (np.max(np.abs(x)) + 1.0) + 10 * NEWTON_TOL
            tol1 = 4 * dt**2 / 6 * np.max(jerk) + noise / dt
            tol2 = 4 * dt**2 / 12 * np.max(snap) + 4 * noise / dt**2
            assert np.max(np.abs(fd1 - v[1:-1])) <= tol1, (tr.name, f"d{c}_{i}")
            assert np.max(np.abs(fd2 - a[1:-1])) <= tol2, (tr.name, f"dd{c}_{i}")


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_velocities_and_accelerations_match_finite_differences(solved_cases, case):
    _, tr = solved_cases[case]
    _fd_check(tr)


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_angles_are_continuous(solved_cases, case):
    """No ±π jumps: each step of each angle is its rate's trapezoidal increment."""
    _, tr = solved_cases[case]
    for i in range(1, NUM_POINTS + 1):
        for c in ("phi", "theta", "psi"):
            x = tr.column(f"{c}_{i}")
            v = tr.column(f"d{c}_{i}")
            step = np.diff(x)
            assert np.max(np.abs(step - 0.5 * tr.dt * (v[1:] + v[:-1]))) < 1e-3, (case, c, i)


def test_single_configuration_table_matches_the_trajectory(robot, solved_cases):
    from robotnik_pin.core.points import significant_points
    from robotnik_pin.util.rotations import wrap_to_pi

    _, tr = solved_cases["C"]
    k = 437
    tab = significant_points(robot, tr.q[k], tr.v[k], tr.a[k])
    np.testing.assert_allclose(tab[:, :, :3], tr.table[k, :, :, :3], atol=1e-12)
    np.testing.assert_allclose(wrap_to_pi(tab[0, :, 3:] - tr.table[k, 0, :, 3:]), 0, atol=1e-12)
    np.testing.assert_allclose(tab[1:, :, 3:], tr.table[k, 1:, :, 3:], atol=1e-12)


def test_point_placements_match_the_frames_and_the_table(robot, solved_cases):
    import pinocchio as pin

    from robotnik_pin.core.points import point_placements
    from robotnik_pin.robot.model import point_frame_name

    _, tr = solved_cases["C"]
    k = 250
    places = point_placements(robot, tr.q[k])
    assert sorted(places) == list(range(1, 18))
    pin.framesForwardKinematics(robot.model, robot.data, tr.q[k])
    for i in range(1, 10):
        M = robot.data.oMf[robot.model.getFrameId(point_frame_name(i))]
        assert places[i].isApprox(M, 1e-12)
    for i in range(1, 18):
        np.testing.assert_allclose(places[i].translation, tr.table[k, 0, i - 1, :3], atol=1e-12)
    np.testing.assert_allclose(places[10].rotation, places[6].rotation, atol=1e-15)
    np.testing.assert_allclose(places[14].rotation, np.eye(3), atol=0)


def test_case_d_title_says_when_the_run_is_shortened(robot):
    """A shortened case D (the report's --quick: 8 s) says so in its title; the full run does not."""
    full = case_motion("D", robot.params)
    short = case_motion("D", robot.params, duration=8.0)
    assert full.title.endswith("in 19.9 s") and "first" not in full.title
    assert short.title == full.title + "; its first 8 s"
