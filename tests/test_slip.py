"""Skid-steer slip maps in the wheel-driven mode (issue 11, docs/slip.md): the icr model at its
ideal values against ideal rolling, constant rates against the circles derived here by hand
(the treads' and the chassis' instantaneous centres), the power model's expansion, the rates
against finite differences of the positions, the inverse map, and the refused combinations."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from test_cases import _fd_check

import robotnik_pin as rp
from robotnik_pin.cli import main
from robotnik_pin.exceptions import ModeError
from robotnik_pin.motion.slip import POWER_DELTA, SlipMap, odometry
from robotnik_pin.motion.wheel_driven import WheelDrivenMotion
from robotnik_pin.robot.model import robot_from_parameters
from robotnik_pin.util.rotations import angles_from_matrix

ICR = {"model": "icr", "chi": 3.0, "chi_asymmetry": 0.1, "x_icr": 0.2, "efficiency": 0.9}
POWER = {"model": "power", "power_gain": 1.3, "power_exponent": 0.35, "chi_asymmetry": -0.05,
         "x_icr": -0.1, "efficiency": 0.95}


def _robot(slip: dict) -> rp.RobotModel:
    return robot_from_parameters(rp.default_parameters().with_overrides({"slip": slip}))


def _ground_point_and_yaw(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P = p₁ − h·R₁·e_z (N, 3) and the unwrapped chassis yaw, from the quaternions."""
    P, yaw = np.empty((q.shape[0], 3)), np.empty(q.shape[0])
    for i, row in enumerate(q):
        Rm = pin.Quaternion(row[6], row[3], row[4], row[5]).toRotationMatrix()
        P[i] = row[:3] - robot.params.cm_height * Rm[:, 2]
        yaw[i] = angles_from_matrix(Rm, "zyx")[0]
    return P, np.unwrap(yaw)


def _varying_inputs() -> rp.FunctionInputs:
    """θ₆ (right) and θ₈ (left) with rates 4 + sin t and 3 + 0.5 cos 2t (rad/s)."""
    return rp.FunctionInputs(
        angles=lambda t: np.stack([4 * t - np.cos(t), 3 * t + 0.25 * np.sin(2 * t)], axis=-1),
        rates=lambda t: np.stack([4 + np.sin(t), 3 + 0.5 * np.cos(2 * t)], axis=-1),
        accelerations=lambda t: np.stack([np.cos(t), -np.sin(2 * t)], axis=-1))


def test_icr_at_its_ideal_values_is_ideal_rolling():
    """χ = 1, ε = 0, x_ICR = 0, η = 1: the icr model's run equals ideal rolling's (1e-12)."""
    ideal = rp.load_robot()
    icr = _robot({"model": "icr", "chi": 1.0})
    times = rp.time_grid(6.0, 0.02)
    runs = [rp.simulate(r, WheelDrivenMotion(r.params, _varying_inputs(), start=(0.5, 1.0, 0.2)),
                        times) for r in (ideal, icr)]
    for name in ("q", "v", "a", "table"):
        np.testing.assert_allclose(getattr(runs[1], name), getattr(runs[0], name), rtol=0,
                                   atol=1e-12, err_msg=name)
    assert runs[1].residual.max() <= 1e-10


@pytest.mark.parametrize("slip", [ICR, POWER], ids=["icr", "power"])
def test_constant_rates_drive_the_icr_circle(slip):
    """Constant ω_R = 3, ω_L = 1 rad/s: P circles the chassis' ICR. By hand (docs/slip.md): the
    treads' speeds give v_x = ηR((1 + ε)ω_R + (1 − ε)ω_L)/2, φ̇ = ηR(ω_R − ω_L)/(χa),
    v_y = −x_ICR φ̇; the ICR lies at body coordinates (x_ICR, y_ICR = v_x/φ̇), fixed in the world
    at P₀ + R(φ₀)(x_ICR, y_ICR), and P(t) = C + R(φ(t))(−x_ICR, −y_ICR). For the power model
    χ = 1 + c((Δω² + δ²)^(p/2) − δ^p) at Δω = 2 rad/s. Positions to 1e-9 m, yaw to 1e-9 rad
    after 10 s; the steady roll ψ = K_bal·a_lat with a_lat = φ̇·v_x (x_ICR φ̈ = 0)."""
    robot = _robot(slip)
    p = robot.params
    wR, wL, x0, y0, yaw0 = 3.0, 1.0, 1.0, -2.0, 0.4
    motion = WheelDrivenMotion(p, rp.PolynomialInputs([0.0, wR], [0.0, wL]), start=(x0, y0, yaw0))
    tr = rp.simulate(robot, motion, rp.time_grid(10.0, 0.01))
    R, a = p.wheel_radius, p.track
    eta, eps, x = slip["efficiency"], slip["chi_asymmetry"], slip["x_icr"]
    if slip["model"] == "icr":
        chi = slip["chi"]
    else:
        c, e = slip["power_gain"], slip["power_exponent"]
        chi = 1 + c * (((wR - wL) ** 2 + POWER_DELTA ** 2) ** (e / 2) - POWER_DELTA ** e)
    vx = eta * R * ((1 + eps) * wR + (1 - eps) * wL) / 2
    yaw_rate = eta * R * (wR - wL) / (chi * a)
    y_icr = vx / yaw_rate
    rot = lambda f: np.array([[math.cos(f), -math.sin(f)], [math.sin(f), math.cos(f)]])  # noqa: E731
    centre = np.array([x0, y0]) + rot(yaw0) @ np.array([x, y_icr])
    yaw = yaw0 + yaw_rate * tr.t
    expected = np.array([centre + rot(f) @ np.array([-x, -y_icr]) for f in yaw])
    P, got_yaw = _ground_point_and_yaw(robot, tr.q)
    np.testing.assert_allclose(got_yaw, yaw, rtol=0, atol=1e-9)
    np.testing.assert_allclose(P[:, :2], expected, rtol=0, atol=1e-9)
    assert abs(math.hypot(x, y_icr) - np.linalg.norm(P[-1, :2] - centre)) < 1e-9
    np.testing.assert_allclose(tr.column("psi_1"), p.roll_gain * yaw_rate * vx, atol=1e-12)
    assert tr.residual.max() <= 1e-10


@pytest.mark.parametrize("slip", [ICR, POWER], ids=["icr", "power"])
def test_slipping_rates_match_finite_differences(slip):
    """Varying wheel rates (the power model's χ follows Δω(t): its rows depend on t): the
    velocities and accelerations of all 17 points against central differences of the positions
    (truncation bounds of tests/test_cases.py)."""
    robot = _robot(slip)
    motion = WheelDrivenMotion(robot.params, _varying_inputs())
    tr = rp.simulate(robot, motion, rp.time_grid(4.0, 0.01), name=f"slip_{slip['model']}")
    _fd_check(tr)


@pytest.mark.parametrize("slip", [ICR, POWER], ids=["icr", "power"])
def test_the_inverse_map_returns_the_rates(slip):
    """inverse(body_velocity(ω_R, ω_L)) = (ω_R, ω_L) (1e-12 rad/s) over turns both ways, tight
    and wide, and straight runs."""
    m = SlipMap.from_parameters(rp.default_parameters().with_overrides({"slip": slip}))
    rng = np.random.default_rng(3)
    wR = rng.uniform(-8, 8, 200)
    wL = np.concatenate([wR[:20], rng.uniform(-8, 8, 180)])  # 20 straight runs
    vx, vy, yaw = m.body_velocity(wR, wL)
    np.testing.assert_allclose(vy, -slip["x_icr"] * yaw, rtol=0, atol=1e-15)
    back = m.inverse(vx, yaw)
    np.testing.assert_allclose(back[0], wR, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back[1], wL, rtol=0, atol=1e-12)


def test_the_power_expansion_and_its_derivatives():
    """χ(0) = 1 exactly; far from 0, χ = 1 + c(|Δω|^p − δ^p) up to c·p·δ²|Δω|^(p−2)/2 (the
    regularisation's tail), even in Δω; its two derivatives equal central differences (1e-7)."""
    m = SlipMap.from_parameters(rp.default_parameters().with_overrides({"slip": POWER}))
    chi, d1, _ = m.expansion(np.array([0.0, 0.5, -2.0, 6.0, 2.0]))
    assert chi[0] == 1.0 and d1[0] == 0.0
    assert chi[2] == chi[4] and d1[2] == -d1[4]
    c, p, d = POWER["power_gain"], POWER["power_exponent"], POWER_DELTA
    for i, dw in ((1, 0.5), (3, 6.0)):
        tail = c * p * d * d * dw ** (p - 2) / 2
        assert abs(chi[i] - (1 + c * (dw ** p - d ** p))) <= 1.01 * tail
    h = 1e-5
    dw = np.array([0.3, -1.1, 4.0])
    up, dn = m.expansion(dw + h), m.expansion(dw - h)
    np.testing.assert_allclose(m.expansion(dw)[1], (up[0] - dn[0]) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(m.expansion(dw)[2], (up[1] - dn[1]) / (2 * h), rtol=1e-7)


def test_the_slip_models_are_refused_off_flat_ground():
    """The maps are planar: on terrain the tyres roll on the surface (the springs on flat ground
    take them, docs/dynamics.md §4)."""
    p = _robot(ICR).params
    inputs = rp.PolynomialInputs([0.0, 1.0], [0.0, 1.0])
    with pytest.raises(ModeError, match="flat ground"):
        WheelDrivenMotion(p, inputs, terrain=rp.PlaneTerrain.sloping(0.1))
    assert WheelDrivenMotion(p, inputs, suspension="springs").suspension == "springs"


def test_drive_reads_the_slip_model_from_the_parameters(tmp_path):
    """robotnik-pin drive LOG.csv --parameters FILE with [slip] model = "icr": the final yaw is
    the closed form ηR(θ₆ − θ₈)/(χa) of the wheel log."""
    t = np.linspace(0.0, 4.0, 41)
    log = tmp_path / "log.csv"
    log.write_text("t,omega_6,omega_8\n" + "\n".join(f"{x:.6f},3.0,1.0" for x in t) + "\n")
    d = rp.default_parameters().to_dict()
    d["slip"].update(ICR)
    params = tmp_path / "slip.toml"
    params.write_text("\n".join(f"[{s}]\n" + "\n".join(f"{k} = {v!r}" for k, v in tab.items())
                                for s, tab in d.items()) + "\n")
    out = tmp_path / "out"
    assert main(["drive", str(log), "--out", str(out), "--parameters", str(params),
                 "--dt", "0.01"]) == 0
    csv = next(out.glob("*.csv"))
    import pandas as pd

    df = pd.read_csv(csv, comment="#")
    p = rp.default_parameters()
    expected = ICR["efficiency"] * p.wheel_radius * (3.0 - 1.0) * 4.0 / (ICR["chi"] * p.track)
    assert df["phi_1"].iloc[-1] == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("slip", [{"model": "ideal"}, ICR], ids=["ideal", "icr"])
def test_the_slip_columns_on_a_circle(slip):
    """Constant rates, steady circle. By hand: the tyre's material point at the contact A moves
    with the chassis' planar motion plus the tread, so its lateral slip velocity is
    v_y + φ̇·(A − P)·u = φ̇·((A − P)·u − x_ICR) (u the heading, P the ground point under the CM)
    and its longitudinal slip
    velocity the chassis' forward speed at the wheel's side, v_x − φ̇·y_w (y_w = ∓a/2), minus
    the tread's R·ω_w. The roll and pitch gains are 0 here: a rolled chassis cambers the wheels,
    and the rows roll the wheels' Z-X-Y spin θ̇_w, which differs from the axle spin ω·a by
    φ̇·sin(camber) (a slip ratio of ~1e-6 on this circle with the shipped gains; docs/slip.md).
    Ideal rolling: no longitudinal slip (1e-12); icr: the ratio (R ω_w − (v_x − φ̇ y_w))/max(…)
    (1e-12)."""
    robot = robot_from_parameters(rp.default_parameters().with_overrides(
        {"slip": slip, "driving": {"roll_gain": 0.0, "pitch_gain": 0.0}}))
    p = robot.params
    wR, wL = 3.0, 1.0
    motion = WheelDrivenMotion(p, rp.PolynomialInputs([0.0, wR], [0.0, wL]))
    tr = rp.simulate(robot, motion, rp.time_grid(3.0, 0.05))
    names = [f"slip_{w}" for w in (6, 7, 8, 9)] + [f"vlat_{w}" for w in (6, 7, 8, 9)]
    assert list(tr.extra_names) == names
    cols = {n: tr.column(n) for n in names}
    P, yaw = _ground_point_and_yaw(robot, tr.q)
    yaw_rate = float(np.mean(np.diff(yaw) / np.diff(tr.t)))
    u = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
    for j, w in enumerate((6, 7, 8, 9)):
        A = np.stack([tr.column(f"{c}_{10 + j}") for c in ("x", "y", "z")], axis=1)
        x_icr = slip.get("x_icr", 0.0)  # P itself moves sideways at v_y = −x_ICR φ̇
        np.testing.assert_allclose(cols[f"vlat_{w}"],
                                   yaw_rate * (np.sum((A - P) * u, axis=1) - x_icr),
                                   rtol=0, atol=1e-12)
    assert np.all(cols["vlat_6"] < 0) and np.all(cols["vlat_7"] > 0)  # rear out, front in
    R, a = p.wheel_radius, p.track
    if slip["model"] == "ideal":
        for w in (6, 7, 8, 9):
            np.testing.assert_allclose(cols[f"slip_{w}"], 0.0, rtol=0, atol=1e-12)
        return
    eta, eps = ICR["efficiency"], ICR["chi_asymmetry"]
    vx = eta * R * ((1 + eps) * wR + (1 - eps) * wL) / 2
    for w, omega, y in ((6, wR, -a / 2), (8, wL, a / 2)):
        ground = vx - yaw_rate * y
        ratio = (R * omega - ground) / max(R * omega, ground)
        np.testing.assert_allclose(cols[f"slip_{w}"], ratio, rtol=0, atol=1e-12)
    assert np.all(cols["slip_6"] > 0.05)  # the outer tread spins faster than the ground moves



@pytest.mark.parametrize("slip", [ICR, POWER], ids=["icr", "power"])
def test_free_front_wheels_roll_and_awd_pairs_turn_together(slip):
    """Constant rates ω_R = 3, ω_L = 1 rad/s, gains 0. By hand (docs/slip.md, "Drive
    configurations"): the chassis' motion is the map's in both configurations (the same poses,
    1e-12); a ``rear`` drive's free front wheels roll at their own ground speed, so their slip
    ratio is 0 (1e-12) and they spin at ρ̇ = (v_x − φ̇·y_w)/R, y_w = ∓a/2; an ``awd`` drive's
    pairs turn together, ρ₇ = ρ₆ and ρ₉ = ρ₈ (1e-12), and slip alike."""
    wR, wL = 3.0, 1.0
    runs = {}
    for conf in ("rear", "awd"):
        robot = robot_from_parameters(rp.default_parameters().with_overrides(
            {"slip": slip, "drive": {"configuration": conf},
             "driving": {"roll_gain": 0.0, "pitch_gain": 0.0}}))
        motion = WheelDrivenMotion(robot.params, rp.PolynomialInputs([0.0, wR], [0.0, wL]))
        runs[conf] = rp.simulate(robot, motion, rp.time_grid(3.0, 0.05))
        assert runs[conf].residual.max() <= 1e-10
    rear, awd = runs["rear"], runs["awd"]
    np.testing.assert_allclose(awd.q[:, :7], rear.q[:, :7], rtol=0, atol=1e-12)
    p = robot.params
    R, a = p.wheel_radius, p.track
    eta, eps = slip["efficiency"], slip["chi_asymmetry"]
    m = SlipMap.from_parameters(p)
    chi = float(m.expansion(wR - wL)[0])
    vx = eta * R * ((1 + eps) * wR + (1 - eps) * wL) / 2
    yaw_rate = eta * R * (wR - wL) / (chi * a)
    for front, rear_w, y in ((7, 6, -a / 2), (9, 8, a / 2)):
        np.testing.assert_allclose(rear.column(f"slip_{front}"), 0.0, rtol=0, atol=1e-12)
        assert np.all(np.abs(rear.column(f"slip_{rear_w}")) > 0.2)
        np.testing.assert_allclose(awd.column(f"slip_{front}"), awd.column(f"slip_{rear_w}"),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(awd.column(f"dtheta_{front}"), awd.column(f"dtheta_{rear_w}"),
                                   rtol=0, atol=1e-12)
        # ρ = q_rocker + q_wheel; its rate: the wheel's v entries
        c = robot.corner(front)
        spin = rear.v[:, c.rocker_v] + rear.v[:, c.wheel_v]
        np.testing.assert_allclose(spin, (vx - yaw_rate * y) / R, rtol=0, atol=1e-12)
        ca, cb = robot.corner(front), robot.corner(rear_w)
        rho = lambda q, cc: q[:, cc.rocker_q] + q[:, cc.wheel_q]  # noqa: E731
        np.testing.assert_allclose(rho(awd.q, ca), rho(awd.q, cb), rtol=0, atol=1e-12)


def test_the_power_maps_heading_is_the_integrated_yaw():
    """The power model's yaw φ_w(t) (quadrature of its φ̇) against the chassis yaw that the
    rolling rows integrate (RKMK4) over a run of varying rates: equal to 1e-9 rad."""
    robot = _robot(POWER)
    motion = WheelDrivenMotion(robot.params, _varying_inputs(), start=(0.0, 0.0, 0.3))
    tr = rp.simulate(robot, motion, rp.time_grid(8.0, 0.01))
    _, yaw = _ground_point_and_yaw(robot, tr.q)
    heading = motion.sample_grid(tr.t).heading[:, 0]
    np.testing.assert_allclose(heading, yaw, rtol=0, atol=1e-9)
    # the same yaw asked at other times, one at a time and out of order
    for t in (7.9, 0.37, 5.0):
        assert abs(motion.sample(t).heading[0] - np.interp(t, tr.t, heading)) < 1e-6


@pytest.mark.parametrize("slip", [ICR, POWER], ids=["icr", "power"])
def test_odometry_is_the_wheel_driven_modes_ground_point(slip):
    """Planar odometry through the map (RK4 on the poses) and the wheel-driven mode (RKMK4 of
    the rolling rows on the robot's configuration) integrate the same motion of P: equal to
    1e-8 m and rad over 6 s of varying rates, with the roll and pitch gains at 0 (the rows roll
    the wheels' spin relative to the ground, θ̇_w = ρ̇_w + the chassis' pitch rate; with the
    shipped gains the encoder odometry misses that pitch rate: 0.25 mm here, as for case D in
    docs/wheel-driven.md, the yaw unchanged, the two sides' pitch terms cancelling). At constant
    rates the odometry is the closed-form circle (1e-10)."""
    start = (0.5, 1.0, 0.2)
    times = rp.time_grid(6.0, 0.01)
    level = robot_from_parameters(rp.default_parameters().with_overrides(
        {"slip": slip, "driving": {"roll_gain": 0.0, "pitch_gain": 0.0}}))
    m = SlipMap.from_parameters(level.params)
    odo = odometry(m, _varying_inputs(), times, start)
    for robot, tol_p, tol_yaw in ((level, 1e-8, 1e-8), (_robot(slip), 5e-4, 1e-9)):
        tr = rp.simulate(robot, WheelDrivenMotion(robot.params, _varying_inputs(), start=start),
                         times)
        P, yaw = _ground_point_and_yaw(robot, tr.q)
        np.testing.assert_allclose(odo[:, :2], P[:, :2], rtol=0, atol=tol_p)
        np.testing.assert_allclose(odo[:, 2], yaw, rtol=0, atol=tol_yaw)
    wR, wL = 3.0, 1.0
    vx, vy, w = (float(c) for c in m.body_velocity(wR, wL))
    circle = odometry(m, rp.PolynomialInputs([0.0, wR], [0.0, wL]), times, (0.0, 0.0, 0.0))
    f = w * times
    # P(t) = C + R(φ)(−x_ICR, −y_ICR), C = (x_ICR, y_ICR), with y_ICR = v_x/φ̇, x_ICR = −v_y/φ̇
    xi, yi = -vy / w, vx / w
    want = np.stack([xi - xi * np.cos(f) + yi * np.sin(f), yi - xi * np.sin(f) - yi * np.cos(f),
                     f], axis=1)
    np.testing.assert_allclose(circle, want, rtol=0, atol=1e-10)


def test_odometry_refuses_bad_times():
    m = SlipMap.from_parameters(rp.default_parameters())
    inputs = rp.PolynomialInputs([0.0, 1.0], [0.0, 1.0])
    for times, key in (([0.0, 0.0, 1.0], "times"), ([0.0, float("nan")], "times"), ([], "times")):
        with pytest.raises(rp.InputError, match="strictly increasing") as err:
            odometry(m, inputs, times)
        assert err.value.name == key
    with pytest.raises(rp.InputError, match="positive integer"):
        odometry(m, inputs, [0.0, 1.0], substeps=0)


# --------------------------------------------------------------------------------------------------
# Calibration from logs (motion.calibration)
# --------------------------------------------------------------------------------------------------

def _simulated_log(robot, rates, seconds: float, noise: float, seed: int, name: str):
    """A log whose truth is the wheel-driven mode's ground point P (the full model, RKMK4, roll
    and pitch gains 0), sampled every 0.05 s, with pose noise of ``noise`` m (yaw noise/ℓ)."""
    from robotnik_pin.motion.calibration import OdometryLog

    t = rp.time_grid(seconds, 0.05)
    tr = rp.simulate(robot, WheelDrivenMotion(robot.params, rates), t)
    P, yaw = _ground_point_and_yaw(robot, tr.q)
    rng = np.random.default_rng(seed)
    truth = np.column_stack([P[:, :2], yaw])
    truth[1:, :2] += rng.normal(0.0, noise, (t.size - 1, 2))
    truth[1:, 2] += rng.normal(0.0, noise / (robot.params.track / 2), t.size - 1)
    omega = rates.derivatives_at(t)[:, 1]
    return OdometryLog(t, omega, truth, name=name)


def _turning_rates(k: float, phase: float) -> rp.FunctionInputs:
    """Rates 3 + sin(kt + phase) (right) and 3 − sin(kt + phase) + 0.8 cos(0.7 t) (left)."""
    return rp.FunctionInputs(
        angles=lambda t: np.stack([3 * t - np.cos(k * t + phase) / k,
                                   3 * t + np.cos(k * t + phase) / k + np.sin(0.7 * t) / 0.875],
                                  axis=-1),
        rates=lambda t: np.stack([3 + np.sin(k * t + phase),
                                  3 - np.sin(k * t + phase) + 0.8 * np.cos(0.7 * t)], axis=-1),
        accelerations=lambda t: np.stack([k * np.cos(k * t + phase),
                                          -k * np.cos(k * t + phase) - 0.56 * np.sin(0.7 * t)],
                                         axis=-1))


def test_calibration_recovers_the_icr_parameters_from_logs_of_the_full_model():
    """Two logs of the wheel-driven mode (the full robot, RKMK4; the truth its ground point with
    1 mm of noise): the icr fit through the planar odometry recovers χ, ε, x_ICR, η within 4σ of
    their reported uncertainties; each log's held-out final error (a fit on the other log) is
    ≤ 1 % of its distance, where ideal rolling's odometry is off by far more."""
    from robotnik_pin.motion.calibration import calibrate

    true = {"model": "icr", "chi": 3.0, "chi_asymmetry": 0.1, "x_icr": 0.2, "efficiency": 0.9}
    robot = robot_from_parameters(rp.default_parameters().with_overrides(
        {"slip": true, "driving": {"roll_gain": 0.0, "pitch_gain": 0.0}}))
    logs = [_simulated_log(robot, _turning_rates(0.9, 0.0), 12.0, 1e-3, 1, "a"),
            _simulated_log(robot, _turning_rates(0.4, 1.0), 12.0, 1e-3, 2, "b")]
    fit = calibrate(logs, rp.default_parameters(), "icr")
    for name, value, sigma in zip(fit.names, fit.values, fit.sigma, strict=True):
        assert abs(value - true[name]) <= 4 * sigma, (name, value, sigma)
        assert sigma < 0.05 * max(abs(true[name]), 0.2), (name, sigma)
    assert fit.parameters.slip_model == "icr" and fit.parameters.slip_chi == fit.values[0]
    assert np.all(fit.held_out <= 1.0) and np.all(fit.rms_position < 3e-3)
    ideal = SlipMap.from_parameters(rp.default_parameters())
    log = logs[0]
    est = odometry(ideal, log.inputs(), log.t, tuple(log.truth[0]))
    assert 100 * np.hypot(*(est[-1, :2] - log.truth[-1, :2])) / log.distance > 20.0


def test_calibration_of_noise_free_synthetic_logs_is_exact_and_names_what_it_cannot_fit():
    """synthetic_log runs a map forward: its own parameters come back to 1e-6 (power model);
    straight runs only (ω_R = ω_L) cannot identify χ: a CalibrationError naming slip.chi."""
    from robotnik_pin.motion.calibration import CalibrationError, calibrate, synthetic_log

    true = {"model": "power", "power_gain": 1.3, "power_exponent": 0.35, "chi_asymmetry": -0.05,
            "x_icr": -0.1, "efficiency": 0.95}
    p = rp.default_parameters().with_overrides({"slip": true})
    t = rp.time_grid(10.0, 0.05)
    rates = np.column_stack([3 + np.sin(0.9 * t), 3 - np.sin(0.9 * t) + 0.8 * np.cos(0.3 * t)])
    fit = calibrate([synthetic_log(p, t, rates)], rp.default_parameters(), "power")
    np.testing.assert_allclose(fit.values, [true[n] for n in fit.names], rtol=0, atol=1e-6)
    assert fit.held_out.size == 0  # one log: no held-out error
    straight = synthetic_log(p, t, np.column_stack([2 + np.sin(t), 2 + np.sin(t)]))
    with pytest.raises(CalibrationError, match="do not identify chi") as err:
        calibrate([straight], rp.default_parameters(), "icr")
    assert err.value.name == "slip.chi"
    with pytest.raises(CalibrationError, match="at least 20 samples"):
        synthetic_log(p, t[:10], rates[:10])
    with pytest.raises(CalibrationError, match="must be one of icr, power"):
        calibrate([straight], rp.default_parameters(), "ideal")


def _write_logs(tmp_path, params, n=2):
    from robotnik_pin.motion.calibration import synthetic_log, write_odometry_log

    t = rp.time_grid(10.0, 0.05)
    paths = []
    for i in range(n):
        k = 0.5 + 0.4 * i
        rates = np.column_stack([3 + np.sin(k * t), 3 - np.sin(k * t) + 0.8 * np.cos(0.3 * t)])
        log = synthetic_log(params, t, rates, pose_noise=5e-4, yaw_noise=1e-3, seed=i)
        paths.append(write_odometry_log(tmp_path / f"log{i}.csv", log))
    return paths


def test_calibrate_command_writes_a_parameter_file_that_loads(tmp_path, capsys):
    """robotnik-pin calibrate LOG LOG --out FILE: prints each fitted value ± 1σ, the residuals
    per log and the held-out errors, tries both families (here the power law, which cannot
    express a constant χ but as p → 0, runs out of evaluations on icr logs: reported, not
    fatal) and chooses the icr fit; the file is a parameter file --parameters accepts, with the
    fitted slip (χ within 0.05 of the truth)."""
    from robotnik_pin.robot.parameters import load_parameters

    true = rp.default_parameters().with_overrides({"slip": ICR})
    logs = _write_logs(tmp_path, true)
    out = tmp_path / "fitted.toml"
    assert main(["calibrate", *map(str, logs), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "icr: held-out final error" in text
    assert "power: held-out" in text or "power: no fit" in text
    assert "slip.chi" in text and "± " in text and "chosen: icr" in text
    fitted = load_parameters(out)
    assert fitted.slip_model == "icr" and abs(fitted.slip_chi - ICR["chi"]) < 0.05
    assert main(["drive", str(tmp_path / "wheels.csv")]) == 2  # (no such file: typed error)


@pytest.mark.parametrize(("edit", "words"), [
    (lambda lines: [lines[0].replace(",phi_1", "")] + [",".join(r.split(",")[:-1])
                                                       for r in lines[1:]], "missing column"),
    (lambda lines: [*lines[:5], lines[3], *lines[6:]], "not strictly increasing"),
    (lambda lines: [*lines[:7], lines[7].replace(lines[7].split(",")[2], "nan", 1), *lines[8:]],
     "NaN"),
    (lambda lines: lines[:12], "at least 20"),
    (lambda lines: [lines[0] + ",speed"] + [r + ",1" for r in lines[1:]], "unknown column"),
])
def test_calibrate_refuses_bad_logs(tmp_path, capsys, edit, words):
    logs = _write_logs(tmp_path, rp.default_parameters().with_overrides({"slip": ICR}), n=1)
    lines = logs[0].read_text().splitlines()
    logs[0].write_text("\n".join(edit(lines)) + "\n")
    assert main(["calibrate", str(logs[0]), "--model", "icr"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robotnik-pin: error:") and words in err and "log0.csv" in err


def test_an_awd_log_needs_all_four_wheels(tmp_path, capsys):
    logs = _write_logs(tmp_path, rp.default_parameters().with_overrides({"slip": ICR}), n=1)
    assert main(["calibrate", str(logs[0]), "--configuration", "awd"]) == 2
    assert "omega_7" in capsys.readouterr().err


def _circle_log(path, slip: dict, *, rates=(3.0, 1.0), seconds=12.0, step=0.013,
                start=(1.0, -2.0, 0.4), awd=False, truth=True):
    """A log of constant side rates whose truth is the hand-derived ICR circle of the chassis
    (docs/slip.md; gains 0, so that the CM is above P), written with numpy (not our writer).
    Returns the times and the true poses."""
    p = rp.default_parameters()
    R, a = p.wheel_radius, p.track
    wR, wL = rates
    eta, eps = slip.get("efficiency", 1.0), slip.get("chi_asymmetry", 0.0)
    chi, x = slip.get("chi", 1.0), slip.get("x_icr", 0.0)
    vx = eta * R * ((1 + eps) * wR + (1 - eps) * wL) / 2
    yaw_rate = eta * R * (wR - wL) / (chi * a)
    t = np.arange(0.0, seconds + 1e-12, step)
    x0, y0, f0 = start
    y_icr = vx / yaw_rate
    rot = lambda f: np.array([[math.cos(f), -math.sin(f)], [math.sin(f), math.cos(f)]])  # noqa: E731
    centre = np.array([x0, y0]) + rot(f0) @ np.array([x, y_icr])
    yaw = f0 + yaw_rate * t
    xy = np.array([centre + rot(f) @ np.array([-x, -y_icr]) for f in yaw])
    cols = [t, np.full_like(t, wR)] + ([np.full_like(t, wR)] if awd else []) + \
        [np.full_like(t, wL)] + ([np.full_like(t, wL)] if awd else [])
    names = ["t", "omega_6"] + (["omega_7"] if awd else []) + ["omega_8"] + \
        (["omega_9"] if awd else [])
    if truth:
        cols += [xy[:, 0], xy[:, 1], np.angle(np.exp(1j * yaw))]  # the truth's yaw wrapped
        names += ["x_1", "y_1", "phi_1"]
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="",
               fmt="%.17g")
    return t, np.column_stack([xy, yaw])


def _parameter_file(path, slip: dict, configuration: str = "rear"):
    from robotnik_pin.motion.calibration import write_parameters

    return write_parameters(path, rp.default_parameters().with_overrides(
        {"slip": slip, "drive": {"configuration": configuration},
         "driving": {"roll_gain": 0.0, "pitch_gain": 0.0}}))


@pytest.mark.parametrize("awd", [False, True], ids=["rear", "awd"])
def test_drive_an_odometry_log_against_its_truth(tmp_path, capsys, awd):
    """robotnik-pin drive LOG --parameters FITTED on a log whose truth is the hand-derived icr
    circle (its samples every 13 ms, off the 10 ms grid): with the log's own parameters the pose
    error stays below 1e-6 m and 1e-9 rad (the Hermite interpolation of the solved positions is
    O(Δt⁴)); with ideal rolling it is the distance between the two hand-derived circles' points,
    to 1e-6 m, and the yaw error (k_ideal − k_icr)·Δω·t grows past π, continuous (1e-8 rad).
    The odometry table and figure are written beside the run's; the summary is printed."""
    log = tmp_path / "circle.csv"
    t, truth = _circle_log(log, ICR, awd=awd)
    conf = "awd" if awd else "rear"
    fitted = _parameter_file(tmp_path / "fitted.toml", ICR, conf)
    assert main(["drive", str(log), "--parameters", str(fitted), "--out", str(tmp_path / "a"),
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"{conf} drive, icr slip" in out and "final position error" in out
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["circle.csv", "circle.png", "circle_odometry.csv", "circle_odometry.png",
                     "circle_path.png"]
    table = np.genfromtxt(tmp_path / "a" / "circle_odometry.csv", delimiter=",", names=True)
    assert table.dtype.names == ("t", "x_true", "y_true", "phi_true", "x_est", "y_est",
                                 "phi_est", "position_error", "yaw_error", "distance")
    n = table.size
    assert n == np.count_nonzero(t <= 11.99 + 1e-9) and n > 900  # the grid ends at 11.99 s
    np.testing.assert_allclose(table["t"], t[:n], rtol=0, atol=0)
    assert table["position_error"].max() < 1e-6 and np.abs(table["yaw_error"]).max() < 1e-9
    # ideal rolling: the ideal circle's point against the icr one, both by hand
    ideal = _parameter_file(tmp_path / "ideal.toml", {"model": "ideal"}, conf)
    assert main(["drive", str(log), "--parameters", str(ideal), "--out", str(tmp_path / "b"),
                 "--quiet"]) == 0
    got = np.genfromtxt(tmp_path / "b" / "circle_odometry.csv", delimiter=",", names=True)
    other = tmp_path / "ideal_log.csv"
    _, ideal_truth = _circle_log(other, {})
    np.testing.assert_allclose(got["position_error"],
                               np.hypot(*(truth[:n, :2] - ideal_truth[:n, :2]).T),
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(got["yaw_error"], truth[:n, 2] - ideal_truth[:n, 2], rtol=0,
                               atol=1e-8)
    assert got["yaw_error"].min() < -math.pi  # past half a turn, where a wrapped one jumps
    steps = np.hypot(np.diff(truth[:n, 0]), np.diff(truth[:n, 1]))
    np.testing.assert_allclose(got["distance"], np.concatenate([[0], np.cumsum(steps)]),
                               rtol=1e-12, atol=1e-12)
    out = capsys.readouterr().out
    final = float(got["position_error"][-1])
    assert f"final position error {final:.4g} m = {100 * final / got['distance'][-1]:.3g} %" in out


def test_drive_reads_an_odometry_log_without_truth_and_refuses_half_a_truth(tmp_path, capsys):
    """An awd log of the four rates without truth drives as the rates say (no odometry files);
    a log with x_1 but not y_1, phi_1 is refused naming the column and the file; an awd drive of
    a log without omega_7 and omega_9 names what is missing."""
    from robotnik_pin.exceptions import WheelInputError

    log = tmp_path / "rates.csv"
    _circle_log(log, ICR, awd=True, truth=False)
    fitted = _parameter_file(tmp_path / "fitted.toml", ICR, "awd")
    assert main(["drive", str(log), "--parameters", str(fitted), "--out", str(tmp_path / "a"),
                 "--quiet"]) == 0
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [
        "rates.csv", "rates.png", "rates_path.png"]
    assert "odometry against" not in capsys.readouterr().out
    half = tmp_path / "half.csv"
    lines = log.read_text().splitlines()
    half.write_text("\n".join([lines[0] + ",x_1"] + [ln + ",0" for ln in lines[1:]]) + "\n")
    from robotnik_pin.motion.calibration import load_drive_log

    with pytest.raises(WheelInputError, match=r"missing column.*y_1, phi_1.*together") as err:
        load_drive_log(half, "awd")
    assert err.value.column == "y_1" and "half.csv" in str(err.value)
    rear = tmp_path / "rear.csv"
    _circle_log(rear, ICR)
    with pytest.raises(WheelInputError, match=r"omega_7, omega_9.*all four wheels"):
        load_drive_log(rear, "awd")
    assert main(["drive", str(half), "--parameters", str(fitted), "--out", str(tmp_path / "c"),
                 "--quiet"]) != 0
    assert not (tmp_path / "c").exists()


def _slip_path():
    """A line, a clothoid and an arc, with traction on the clothoid (κ and s̈ jump at joints)."""
    from robotnik_pin.motion.paths import CompositePath
    from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment

    path = CompositePath.chain([{"kind": "line", "length": 1.0},
                                {"kind": "clothoid", "length": 2.0, "curvature_end": 0.6},
                                {"kind": "arc", "length": 2.0, "curvature": 0.6}],
                               start=(0.5, 1.0), heading=0.3)
    profile = SpeedProfile([SpeedSegment(1.0), SpeedSegment(2.0, 0.2), SpeedSegment(2.0)],
                           speed=0.6)
    return path, profile


@pytest.mark.parametrize("slip", [ICR, POWER], ids=["icr", "power"])
def test_slip_path_inputs_derivatives_match_finite_differences(slip):
    """SlipPathInputs' derivatives 1..4 against central differences of the orders below
    (Richardson of h = 1e-4 and 2e-4 s, away from the joints: O(h⁴) truncation; 1e-7 of the
    largest, the power law's χ being steep near Δω = 0), and the
    inverse map: the map's body velocity at the rates is (ṡ, κṡ)."""
    from robotnik_pin.motion.slip import SlipPathInputs

    path, profile = _slip_path()
    p = rp.default_parameters().with_overrides({"slip": slip})
    inp = SlipPathInputs(p, path, profile)
    bps = inp.breakpoints()
    t = np.linspace(0.05, profile.end_time - 0.05, 97)
    t = t[np.min(np.abs(t[:, None] - bps[None]), axis=1) > 0.01]
    D = inp.derivatives_at(t)

    def central(h):
        return (inp.derivatives_at(t + h) - inp.derivatives_at(t - h)) / (2 * h)

    fd = (4 * central(1e-4) - central(2e-4)) / 3  # Richardson: O(h⁴) truncation
    for j in range(1, 5):
        np.testing.assert_allclose(D[:, j], fd[:, j - 1], rtol=0,
                                   atol=1e-7 * max(1.0, np.abs(D[:, j]).max()), err_msg=str(j))
    s_d, h_d = inp.path_derivatives(t)
    vx, _, yaw = SlipMap.from_parameters(p).body_velocity(D[:, 1, 0], D[:, 1, 1])
    np.testing.assert_allclose(vx, s_d[1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(yaw, h_d[1], rtol=0, atol=1e-12)


def test_slip_path_inputs_of_ideal_rolling_are_the_path_inputs_and_an_arc_by_hand():
    """ideal: SlipPathInputs = PathInputs (1e-12). icr on an arc of radius ρ at speed v, by
    hand: (1 + ε)ω_R + (1 − ε)ω_L = 2v/(ηR) and ω_R − ω_L = χa·v/(ρηR) (1e-12)."""
    from robotnik_pin.motion.paths import Arc
    from robotnik_pin.motion.profiles import PathInputs, SpeedProfile, SpeedSegment
    from robotnik_pin.motion.slip import SlipPathInputs

    path, profile = _slip_path()
    t = np.linspace(0.0, profile.end_time, 301)
    p = rp.default_parameters()
    np.testing.assert_allclose(SlipPathInputs(p, path, profile).derivatives_at(t),
                               PathInputs(p, path, profile).derivatives_at(t), rtol=0, atol=1e-12)
    rho, v = 1.5, 0.7
    arc, prof = Arc(length=3.0, curvature=1 / rho), SpeedProfile([SpeedSegment(3.0)], speed=v)
    pi = rp.default_parameters().with_overrides({"slip": ICR})
    R, a = pi.wheel_radius, pi.track
    eta, eps, chi = ICR["efficiency"], ICR["chi_asymmetry"], ICR["chi"]
    d = chi * a * v / (rho * eta * R)
    wL = (2 * v / (eta * R) - (1 + eps) * d) / 2
    D = SlipPathInputs(pi, arc, prof).derivatives_at(np.linspace(0, 4.0, 9))
    np.testing.assert_allclose(D[:, 1, 0], wL + d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(D[:, 1, 1], wL, rtol=0, atol=1e-12)


@pytest.mark.parametrize("slip", [ICR, POWER], ids=["icr", "power"])
def test_the_slipping_robot_follows_the_path_with_the_models_rates(slip):
    """The inverse use: the wheel-driven mode (the full robot, RKMK4) on the slipping robot fed
    SlipPathInputs from its start keeps Q = P + x_ICR·u on a clothoid at G(s(t)) and its yaw on
    the path's heading (1e-9 m, 1e-9 rad; gains 0 so that the encoders see the wheels' spin);
    fed the ideal differential drive's PathInputs it ends far off (> 0.3 m)."""
    from robotnik_pin.motion.paths import Clothoid
    from robotnik_pin.motion.profiles import PathInputs, SpeedProfile, SpeedSegment
    from robotnik_pin.motion.slip import SlipPathInputs

    path = Clothoid(length=5.0, curvature_start=0.1, curvature_end=0.6, start=(0.5, 1.0),
                    heading=0.3)
    profile = SpeedProfile([SpeedSegment(5.0)], speed=0.8)
    p = rp.default_parameters().with_overrides(
        {"slip": slip, "driving": {"roll_gain": 0.0, "pitch_gain": 0.0}})
    robot = robot_from_parameters(p)
    ends = {}
    for name, inputs in (("model", SlipPathInputs(p, path, profile)),
                         ("ideal", PathInputs(p, path, profile))):
        start = inputs.start if name == "model" else (0.5, 1.0, 0.3)
        tr = rp.simulate(robot, WheelDrivenMotion(p, inputs, start=start),
                         rp.time_grid(6.0, 0.01))
        P, yaw = _ground_point_and_yaw(robot, tr.q)
        Q = P[:, :2] + slip["x_icr"] * np.column_stack([np.cos(yaw), np.sin(yaw)])
        G = path.evaluate(0.8 * tr.t)
        ends[name] = float(np.hypot(*(Q[-1] - np.asarray(G.position)[-1])))
        if name == "model":
            np.testing.assert_allclose(Q, np.asarray(G.position), rtol=0, atol=1e-9)
            np.testing.assert_allclose(yaw, np.asarray(G.heading), rtol=0, atol=1e-9)
    assert ends["ideal"] > 0.3


def test_drive_a_scenario_through_the_slip_model(tmp_path, capsys):
    """robotnik-pin drive SCENARIO.toml --parameters FILE: the scenario's path followed through
    the map's inverse; the run's files and the wheel commands (t, theta_6, theta_8), which drive
    reads back as a wheel log and which, on the scenario's straight first section, are
    θ₆ = θ₈ = s/(ηR) by hand (1e-12)."""
    from robotnik_pin.motion.scenario import example_scenarios

    scenario = example_scenarios()["s-curve"]
    params = _parameter_file(tmp_path / "icr.toml", ICR)
    assert main(["drive", str(scenario), "--parameters", str(params), "--out",
                 str(tmp_path / "a"), "--quiet"]) == 0
    assert "icr slip" in capsys.readouterr().out
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["s-curve.csv", "s-curve.png", "s-curve_path.png", "s-curve_wheels.csv"]
    w = np.genfromtxt(tmp_path / "a" / "s-curve_wheels.csv", delimiter=",", names=True)
    line = w["t"] <= 2.0 / 0.5  # the first section: 2 m at 0.5 m/s
    R = rp.default_parameters().wheel_radius
    np.testing.assert_allclose(w["theta_6"][line], 0.5 * w["t"][line] / (0.9 * R), rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(w["theta_8"][line], w["theta_6"][line], rtol=0, atol=1e-12)
    assert main(["drive", str(tmp_path / "a" / "s-curve_wheels.csv"), "--parameters",
                 str(params), "--out", str(tmp_path / "b"), "--quiet"]) == 0
