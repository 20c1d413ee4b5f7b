"""The wheel-driven mode: the rear wheels' angles in, the chassis pose out (issue 9 §1).

Independent truth: the closed-form motion of an ideal differential drive (line, circle, a circle
at a linearly growing speed), finite differences taken with ``pin.integrate``, and the path-driven
runs of the paper's cases.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import robotnik_pin as rp
from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.core.wheel_rows import (
    EncoderDriverConstraint,
    PlanarRollingConstraint,
    constraint_sets,
)
from robotnik_pin.motion.modes import PATH_PLAN
from robotnik_pin.motion.wheel_driven import WheelDrivenMotion
from robotnik_pin.util.rotations import angles_from_matrix


@pytest.fixture(scope="module")
def robot():
    return rp.load_robot()


def _ground_point(robot, q: np.ndarray) -> np.ndarray:
    """P = p₁ − h·R₁·e_z of every configuration (N, 3), from the quaternion (x, y, z, w)."""
    out = np.empty((q.shape[0], 3))
    for i, row in enumerate(q):
        Rm = pin.Quaternion(row[6], row[3], row[4], row[5]).toRotationMatrix()
        out[i] = row[:3] - robot.params.cm_height * Rm[:, 2]
    return out


def _yaw(q: np.ndarray) -> np.ndarray:
    yaw = np.array([angles_from_matrix(pin.Quaternion(r[6], r[3], r[4], r[5]).toRotationMatrix(),
                                       "zyx")[0] for r in q])
    return np.unwrap(yaw)


def test_equal_wheel_angles_drive_a_straight_line(robot):
    """θ6 = θ8 = K·t: x₁ = R·K·t, y₁ = 0, no yaw (1e-9)."""
    K = 4.0
    motion = WheelDrivenMotion(robot.params, rp.PolynomialInputs([0.0, K], [0.0, K]))
    traj = rp.simulate(robot, motion, rp.time_grid(5.0, 0.01))
    R = robot.params.wheel_radius
    np.testing.assert_allclose(traj.q[:, 0], R * K * traj.t, atol=1e-9)
    np.testing.assert_allclose(traj.q[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(_yaw(traj.q), 0.0, atol=1e-9)
    assert np.abs(traj.q[:, 2] - robot.params.cm_height).max() < 1e-9


@pytest.mark.parametrize("reference", ["chassis", "ground"])
def test_constant_rates_drive_the_closed_form_circle(robot, reference):
    """Constant θ̇6 ≠ θ̇8: radius (a/2)(θ̇6 + θ̇8)/(θ̇6 − θ̇8) about the closed-form centre, yaw rate
    R(θ̇6 − θ̇8)/a; after 20 s at dt = 0.01 s the pose is within 1e-6 m (observed ~1e-14)."""
    w6, w8 = 5.0, 3.5
    p = robot.params
    R, a = p.wheel_radius, p.track
    motion = WheelDrivenMotion(p, rp.PolynomialInputs([0.0, w6], [0.0, w8]),
                               start=(1.0, -2.0, 0.3), reference=reference)
    traj = rp.simulate(robot, motion, rp.time_grid(20.0, 0.01))
    radius = (a / 2) * (w6 + w8) / (w6 - w8)
    omega = R * (w6 - w8) / a
    yaw = 0.3 + omega * traj.t
    centre = np.array([1.0, -2.0]) + radius * np.array([-np.sin(0.3), np.cos(0.3)])
    P = _ground_point(robot, traj.q)
    assert np.abs(np.linalg.norm(P[:, :2] - centre, axis=1) - radius).max() < 1e-9
    expected = centre + radius * np.stack([np.sin(yaw), -np.cos(yaw)], axis=1)
    assert np.abs(P[:, :2] - expected).max() < 1e-6
    np.testing.assert_allclose(_yaw(traj.q), yaw, atol=1e-9)
    # the table's yaw rate of the chassis (point 1's dφ)
    np.testing.assert_allclose(traj.column("dphi_1"), omega, atol=1e-9)
    # steady roll ψ = K_bal·v·φ̇ (history steady before t0)
    v = R * (w6 + w8) / 2
    np.testing.assert_allclose(traj.column("psi_1"), p.roll_gain * v * omega, atol=1e-12)


def test_growing_speed_on_a_circle_matches_quadrature(robot):
    """θ_w = α_w·t + β·t² (ground-referenced): constant yaw rate, speed v0 + 2Rβ·t. The ground point
    follows x = ∫ v cos φ, y = ∫ v sin φ (closed form) to 1e-6 m over 20 s at dt = 0.01 s, and
    halving dt from 0.2 s shrinks the RKMK4 error by ≥ 2³ (a time-varying body twist)."""
    p = robot.params
    R, a = p.wheel_radius, p.track
    a6, a8, beta = 6.0, 1.0, 0.5
    inputs = rp.PolynomialInputs([0.0, a6, beta], [0.0, a8, beta])
    omega = R * (a6 - a8) / a
    v0 = R * (a6 + a8) / 2

    c = 2 * R * beta

    def exact(t: float) -> np.ndarray:  # ∫₀ᵗ (v0 + c·s)·(cos ωs, sin ωs) ds, by parts
        sn, cs = np.sin(omega * t), np.cos(omega * t)
        return np.array([v0 * sn / omega + c * ((cs - 1) / omega**2 + t * sn / omega),
                         v0 * (1 - cs) / omega + c * (sn / omega**2 - t * cs / omega)])

    errors = []
    for dt in (0.2, 0.1, 0.01):
        motion = WheelDrivenMotion(p, inputs, reference="ground")
        traj = rp.simulate(robot, motion, rp.time_grid(20.0, dt))
        P = _ground_point(robot, traj.q)
        picks = np.linspace(0, traj.t.size - 1, 9).astype(int)
        errors.append(max(np.abs(P[i, :2] - exact(float(traj.t[i]))).max() for i in picks))
    assert errors[-1] < 1e-6, errors
    assert errors[0] / errors[1] > 8, errors


def _rolling_quantities(robot, q: np.ndarray) -> np.ndarray:
    """(u·P, n·P-free) pieces whose time derivatives the rows are: P, yaw φ₁, θ_6, θ_8 (Z-X-Y)."""
    kin = Kinematics(robot).update(q)
    P = kin.p1 - robot.params.cm_height * kin.R1[:, 2]
    e1 = angles_from_matrix(kin.R1, "zyx")
    th = [angles_from_matrix(kin.Rw[w], "zxy")[1] for w in (0, 2)]
    return np.concatenate([P, [e1[0]], th])


def _random_state(robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = robot.rest_configuration()
    dq = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 8)])
    q = pin.integrate(robot.model, q, dq)
    return q, rng.normal(0, 1.0, robot.nv)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rolling_rows_jacobian_against_finite_differences(robot, seed):
    """A(q)·v equals the rows built from central differences (h = 1e-6) of P, φ₁, θ_6, θ_8 along
    q ⊕ τv: u·Ṗ − (R/2)(θ̇6 + θ̇8), n·Ṗ, φ̇₁ − (R/a)(θ̇6 − θ̇8) (1e-8)."""
    q, v = _random_state(robot, seed)
    h = 1e-6
    plus = _rolling_quantities(robot, pin.integrate(robot.model, q, h * v))
    minus = _rolling_quantities(robot, pin.integrate(robot.model, q, -h * v))
    d = (plus - minus) / (2 * h)
    d[3:] = (np.unwrap(np.stack([minus[3:], plus[3:]]), axis=0)[1]
             - np.unwrap(np.stack([minus[3:], plus[3:]]), axis=0)[0]) / (2 * h)
    yaw = _rolling_quantities(robot, q)[3]
    u = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    n = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    R, a = robot.params.wheel_radius, robot.params.track
    expected = np.array([u @ d[:3] - R / 2 * (d[4] + d[5]), n @ d[:3],
                         d[3] - R / a * (d[4] - d[5])])
    kin = Kinematics(robot).update(q)
    rows = PlanarRollingConstraint(robot)
    np.testing.assert_allclose(rows.jacobian(kin, None) @ v, expected, atol=1e-8)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rolling_rows_gamma_against_finite_differences(robot, seed):
    """γ = −d/dt[A(q)·v] at a = 0: central difference (h = 1e-5) of A(q ⊕ τv)·v (constant body
    velocity, zero acceleration), to 1e-7."""
    q, v = _random_state(robot, seed)
    rows = PlanarRollingConstraint(robot)
    h = 1e-5

    def Av(tau: float) -> np.ndarray:
        kin = Kinematics(robot).update(pin.integrate(robot.model, q, tau * v))
        return rows.jacobian(kin, None) @ v

    drift = (Av(h) - Av(-h)) / (2 * h)
    kin = Kinematics(robot).update(q)
    kin.update_velocity(v)
    np.testing.assert_allclose(rows.gamma(kin, None), -drift, atol=1e-7)


def test_encoder_rows_against_finite_differences(robot):
    """ρ_w = q_rocker + q_wheel: Jacobian rows against differences of the residual (1e-9)."""
    q, v = _random_state(robot, 3)
    rows = EncoderDriverConstraint(robot)
    motion = WheelDrivenMotion(robot.params, rp.PolynomialInputs([0.1, 2.0], [0.2, 1.0]))
    s = motion.sample(0.5)
    h = 1e-6
    res = [rows.residual(Kinematics(robot).update(pin.integrate(robot.model, q, e * h * v)), s)
           for e in (1, -1)]
    kin = Kinematics(robot).update(q)
    np.testing.assert_allclose(rows.jacobian(kin, s) @ v, (res[0] - res[1]) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(rows.phi_t(kin, s), -s.wheel_rates)


def test_wheel_driven_velocities_and_accelerations_are_derivatives_of_positions(robot):
    """v and a of a wheel-driven run with changing speed and turn rate against central
    differences of its configurations (pin.difference), to the O(dt²) truncation error."""
    inputs = rp.PolynomialInputs([0.0, 2.0, 0.3, 0.02], [0.0, 2.5, -0.1, 0.01])
    motion = WheelDrivenMotion(robot.params, inputs)
    dt = 1e-3
    traj = rp.simulate(robot, motion, rp.time_grid(2.0, dt))
    m = robot.model
    for k in (400, 1000, 1600):
        vd = pin.difference(m, traj.q[k - 1], traj.q[k + 1]) / (2 * dt)
        np.testing.assert_allclose(vd, traj.v[k], atol=5e-6)
        ad = (pin.difference(m, traj.q[k], traj.q[k + 1])
              - pin.difference(m, traj.q[k - 1], traj.q[k])) / dt**2
        np.testing.assert_allclose(ad, traj.a[k], atol=5e-4)
        np.testing.assert_allclose((traj.v[k + 1] - traj.v[k - 1]) / (2 * dt), traj.a[k],
                                   atol=5e-5)


def test_the_predictor_leaves_newton_little_to_do(robot):
    """RKMK4 lands within Newton's first step: at most one iteration after the first
    configuration (the position problem only corrects the holonomic rows)."""
    inputs = rp.PolynomialInputs([0.0, 2.0, 0.3], [0.0, 2.5, -0.1])
    traj = rp.simulate(robot, WheelDrivenMotion(robot.params, inputs), rp.time_grid(3.0, 0.01))
    assert traj.iterations[1:].max() <= 1
    assert traj.residual.max() < 1e-10


def test_path_driven_solutions_satisfy_the_rolling_rows(robot):
    """The rolling rows are what the path-driven modes impose: A(q)·v = 0 on case D (1e-10)."""
    case = rp.case_motion("D", robot.params)
    traj = rp.simulate(robot, case.motion, case.times(0.05))
    rows = PlanarRollingConstraint(robot)
    worst = 0.0
    for q, v in zip(traj.q[::7], traj.v[::7], strict=True):
        kin = Kinematics(robot).update(q)
        worst = max(worst, float(np.abs(rows.jacobian(kin, None) @ v).max()))
    assert worst < 1e-10


def test_plan_sets_hold_the_declared_rows(robot):
    """The mode chooses the rows: path-driven, all six chassis rows and the paper's drivers;
    wheel-driven, z, θ, ψ plus three velocity-level rolling rows and the encoder drivers."""
    terrain = rp.FlatTerrain()
    pos, vel = constraint_sets(robot, terrain, PATH_PLAN)
    assert pos is vel and pos.size == 14
    assert "chassis_x" in pos.row_names and "driver_6" in pos.row_names
    pos, vel = constraint_sets(robot, terrain, WheelDrivenMotion.plan_for("chassis"))
    assert pos.size == vel.size == 14
    assert {"chassis_x", "chassis_y", "chassis_phi"} <= set(pos.row_names)
    assert not {"chassis_x", "chassis_y", "chassis_phi"} & set(vel.row_names)
    assert {"rolling_speed", "rolling_lateral", "rolling_yaw", "encoder_6"} <= set(vel.row_names)


def test_bad_wheel_driven_inputs_are_refused(robot):
    inputs = rp.PolynomialInputs([0.0, 1.0], [0.0, 1.0])
    with pytest.raises(rp.InputError, match="reference"):
        WheelDrivenMotion(robot.params, inputs, reference="wheel")
    with pytest.raises(rp.InputError, match="start"):
        WheelDrivenMotion(robot.params, inputs, start=(0.0, 1.0))
    with pytest.raises(rp.InputError, match=r"start\[1\]"):
        WheelDrivenMotion(robot.params, inputs, start=(0.0, float("nan"), 0.0))
    motion = WheelDrivenMotion(robot.params, inputs, t0=1.0)
    with pytest.raises(rp.InputError, match="before the start"):
        motion.sample(0.5)
    slope = rp.PlaneTerrain(normal=(0.1, 0.0, 1.0))
    with pytest.raises(rp.ModeError, match="flat horizontal ground"):  # the paper's closure
        WheelDrivenMotion(robot.params, inputs, terrain=slope, suspension="paper")
    with pytest.raises(rp.ModeError, match="encoder angles"):  # the springs read encoders
        WheelDrivenMotion(robot.params, inputs, terrain=slope, reference="ground")
    with pytest.raises(rp.ModeError, match="suspension must be one of"):
        WheelDrivenMotion(robot.params, inputs, suspension="rigid")
    assert WheelDrivenMotion(robot.params, inputs, terrain=slope).suspension == "springs"
    sample = motion.sample(1.0)
    assert dataclasses.is_dataclass(sample) and np.isnan(sample.position[0])


# --------------------------------------------------------------------------------------------------
# The paper's cases, fed back from their wheel angles (CLI end to end)
# --------------------------------------------------------------------------------------------------


def _case_and_drive(tmp_path, case: str, reference: str):
    """Run ``case`` through the CLI, write its wheel angles as a wheel log, drive it back."""
    import pandas as pd

    from robotnik_pin.cli import main
    from robotnik_pin.motion.wheel_inputs import write_wheel_log

    robot = rp.load_robot()
    assert main(["case", case, "--out", str(tmp_path / "case"), "--quiet"]) == 0
    table = pd.read_csv(tmp_path / "case" / f"case_{case}.csv")
    t = table["t"].to_numpy()
    if reference == "ground":  # the table's θ_6, θ_8: the paper's DOF
        theta = table[["theta_6", "theta_8"]].to_numpy()
    else:  # what encoders on the wheels read: the rotations relative to the chassis
        traj = rp.simulate(robot, rp.case_motion(case, robot.params).motion, t)
        theta = np.column_stack([traj.q[:, robot.corner(w).rocker_q]
                                 + traj.q[:, robot.corner(w).wheel_q] for w in (6, 8)])
    log = write_wheel_log(tmp_path / "wheels.csv", t, theta)
    start = rp.case_motion(case, robot.params).motion.path.evaluate(0.0)
    args = ["drive", str(log), "--out", str(tmp_path / "drive"), "--quiet",
            "--reference", reference, "--start", repr(float(start.position[0])),
            repr(float(start.position[1])), repr(float(start.heading))]
    assert main(args) == 0
    driven = pd.read_csv(tmp_path / "drive" / "wheels.csv")
    assert (tmp_path / "drive" / "wheels_path.png").stat().st_size > 10_000
    return table, driven


def _worst(table, driven) -> tuple[float, float]:
    pos = [c for c in table.columns if c.split("_")[0] in ("x", "y", "z")]
    ang = [c for c in table.columns if c.split("_")[0] in ("phi", "theta", "psi")]
    from robotnik_pin.core.points import SLIP_COLUMNS

    # the case's columns, then the wheel-driven run's slip columns (docs/slip.md)
    assert list(driven.columns) == [*table.columns, *SLIP_COLUMNS] and len(driven) == len(table)
    return (float((driven[pos] - table[pos]).abs().to_numpy().max()),
            float((driven[ang] - table[ang]).abs().to_numpy().max()))


@pytest.mark.parametrize(("case", "reference"), [("C", "chassis"), ("C", "ground"),
                                                 ("D", "ground")])
def test_the_cases_wheel_angles_reproduce_them(tmp_path, case, reference):
    """Case C (10 s) and case D (19.9 s, nine sections, traction and braking): their wheel angles,
    written to a wheel log at dt = 0.01 s and driven back through `robotnik-pin drive`, give every
    position of the 17 points within 1e-6 m and every angle within 1e-6 rad of the path-driven
    run (observed: C 1.5e-13 m; D 7e-8 m and 8e-7 rad, the spline between the samples)."""
    pos, ang = _worst(*_case_and_drive(tmp_path, case, reference))
    assert pos <= 1e-6 and ang <= 1e-6, (pos, ang)


def test_encoder_angles_of_case_d_differ_by_the_pitch_term(tmp_path):
    """With encoder angles the closure sees v̇ − R·γ̈ (docs/wheel-driven.md): on case D the
    trajectory moves by the documented 2.2e-4 m (not 0, and not more than the pitch allows:
    R·max|θ₁| = 4.3e-4 m)."""
    pos, _ = _worst(*_case_and_drive(tmp_path, "D", "chassis"))
    assert 1e-5 < pos < 4.4e-4, pos
