"""Speed profiles, path-driven wheel inputs, and the lagged roll/pitch response (modes, motion)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from robotnik_pin.core.trajectory import simulate
from robotnik_pin.exceptions import InputError, ModeError, ScenarioError
from robotnik_pin.motion.modes import PolynomialInputs
from robotnik_pin.motion.paths import CompositePath
from robotnik_pin.motion.profiles import PathInputs, SpeedProfile, SpeedSegment, drive
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.util.rotations import matrix_from_angles, omega_from_rates

V_CLOTHOID = 0.6  # m/s
L_C = 2.0  # m, clothoid length
K_C = 0.5  # 1/m, arc curvature (R_c = 2 m)


def _clothoid_path() -> CompositePath:
    """Line, clothoid 0 → +0.5, left arc, S-clothoid +0.5 → −0.5, right arc."""
    return CompositePath.chain([
        {"kind": "line", "length": 1.0},
        {"kind": "clothoid", "length": L_C, "curvature_end": K_C},
        {"kind": "arc", "length": 1.0, "curvature": K_C},
        {"kind": "clothoid", "length": 2 * L_C, "curvature_end": -K_C},
        {"kind": "arc", "length": 1.0, "curvature": -K_C},
    ])


@pytest.fixture(scope="module")
def clothoid_run(robot):
    """The clothoid path driven at a constant 0.6 m/s, solved at dt = 0.01 s."""
    path = _clothoid_path()
    profile = SpeedProfile([SpeedSegment(path.length)], V_CLOTHOID)
    motion = drive(robot.params, path, profile)
    n = math.floor(profile.end_time / 0.01 + 1e-9)
    tr = simulate(robot, motion, 0.01 * np.arange(n + 1), name="clothoid")
    return path, profile, motion, tr


def _mixed_motion(params):
    """A path with every kind of joint and a profile with traction, constant and braking."""
    path = CompositePath.chain([
        {"kind": "line", "length": 0.8},
        {"kind": "clothoid", "length": 1.0, "curvature_end": 0.6},
        {"kind": "arc", "length": 0.7, "curvature": 0.6},
        {"kind": "clothoid", "length": 1.5, "curvature_end": -0.4},
        {"kind": "arc", "length": 0.5, "curvature": -0.4},
    ])
    # Profile joints not at the path joints (1.3 m and 3.0 m), so both kinds of breakpoint occur.
    profile = SpeedProfile([SpeedSegment(1.3, 0.2), SpeedSegment(1.7), SpeedSegment(1.5, -0.15)],
                           0.4)
    return drive(params, path, profile)


# --------------------------------------------------------------------------------------------------
# Speed profile and wheel inputs
# --------------------------------------------------------------------------------------------------


def test_speed_profile_durations_are_exact():
    prof = SpeedProfile([SpeedSegment(1.0, 0.32), SpeedSegment(2.0), SpeedSegment(1.4, -0.1)], 0.0,
                        t0=1.5)
    L = np.array([1.0, 2.0, 1.4])
    a = np.array([0.32, 0.0, -0.1])
    T = np.diff(prof.times)
    v = prof.speeds[:-1]
    np.testing.assert_allclose(v * T + 0.5 * a * T**2, L, rtol=0, atol=1e-15)
    np.testing.assert_allclose(prof.speeds, [0.0, 0.8, 0.8, 0.6], atol=1e-15)
    assert prof.t0 == 1.5 and prof.duration == pytest.approx(2.5 + 2.5 + 2.0, abs=1e-14)
    s, sd, sdd = prof.evaluate(prof.times)
    np.testing.assert_allclose(s, prof.boundaries, atol=1e-15)
    np.testing.assert_allclose(sd, prof.speeds, atol=1e-15)
    np.testing.assert_array_equal(sdd, [0.32, 0.0, -0.1, -0.1])  # later segment at a joint
    t = np.linspace(prof.t0, prof.end_time, 37)
    np.testing.assert_allclose(prof.time_at(prof.evaluate(t)[0]), t, atol=1e-12)
    assert [seg.motion for seg in prof.segments] == ["traction", "constant", "braking"]


def test_speed_profile_refuses_braking_to_zero():
    with pytest.raises(ScenarioError, match=r"stops the robot after 1\.25 m") as err:
        SpeedProfile([SpeedSegment(1.0), SpeedSegment(2.0, -0.1)], 0.5)
    assert (err.value.section, err.value.key) == (1, "acceleration")
    with pytest.raises(ScenarioError) as err:  # exactly zero at the end is refused too
        SpeedProfile([SpeedSegment(1.25, -0.1)], 0.5)
    assert (err.value.section, err.value.key) == (0, "acceleration")
    with pytest.raises(ScenarioError) as err:  # at rest without traction: never moves
        SpeedProfile([SpeedSegment(1.0)], 0.0)
    assert (err.value.section, err.value.key) == (0, "speed")


def test_profile_times_outside_are_refused(robot):
    motion = _mixed_motion(robot.params)
    with pytest.raises(InputError, match="outside the speed profile"):
        motion.inputs.derivatives(motion.inputs.end_time + 1e-3)
    with pytest.raises(InputError, match="outside the speed profile"):
        motion.inputs.derivatives(-0.1)


def test_path_inputs_closed_form_and_derivatives(robot):
    """θ6, θ8 from the ideal differential drive; derivatives against finite differences."""
    p = robot.params
    motion = _mixed_motion(p)
    inputs = motion.inputs
    R, a = p.wheel_radius, p.track
    t = np.linspace(0.0, inputs.end_time, 301)
    D = inputs.derivatives_at(t)
    s, sd, sdd = inputs.profile.evaluate(t)
    P = motion.path.evaluate(s)
    dh = P.heading - float(motion.path.evaluate(0.0).heading)
    np.testing.assert_allclose(D[:, 0, 0], (s + a / 2 * dh) / R, atol=1e-13)
    np.testing.assert_allclose(D[:, 0, 1], (s - a / 2 * dh) / R, atol=1e-13)
    # The yaw check of PathMotion holds exactly: R(θ6 − θ8)/a = Δh, R(θ̇6 − θ̇8)/a = κṡ.
    np.testing.assert_allclose(R * (D[:, 0, 0] - D[:, 0, 1]) / a, dh, atol=1e-14)
    np.testing.assert_allclose(R * (D[:, 1, 0] - D[:, 1, 1]) / a, P.curvature * sd, atol=1e-14)
    np.testing.assert_allclose(R * (D[:, 2, 0] + D[:, 2, 1]) / 2, sdd, atol=1e-14)
    # Scalar and vectorised evaluation agree.
    np.testing.assert_array_equal(inputs.derivatives(float(t[17])), D[17])
    # Orders 1..4 against central differences of orders 0..3, away from the breakpoints.
    h = 1e-5
    bps = inputs.breakpoints()
    inner = t[(t > h) & (t < inputs.end_time - h)]
    inner = inner[np.min(np.abs(inner[:, None] - bps[None, :]), axis=1) > 10 * h]
    Dp, Dm = inputs.derivatives_at(inner + h), inputs.derivatives_at(inner - h)
    D0 = inputs.derivatives_at(inner)
    for k in range(1, 5):
        fd = (Dp[:, k - 1] - Dm[:, k - 1]) / (2 * h)
        # error h²/6·|θ^(k+2)| (≤ 1e-9 here) + round-off ε·|θ|/h
        np.testing.assert_allclose(fd, D0[:, k], atol=1e-8, err_msg=f"order {k}")


def test_breakpoints(robot):
    motion = _mixed_motion(robot.params)
    prof = motion.inputs.profile
    expected = np.sort(np.concatenate([prof.times[1:-1],
                                       prof.time_at(motion.path.boundaries[1:-1])]))
    np.testing.assert_allclose(motion.inputs.breakpoints(), expected, atol=0)
    assert motion.inputs.breakpoints().size == 6
    assert PolynomialInputs([0, 1], [0, 1]).breakpoints().size == 0


def test_drive_refuses_tight_curves(robot):
    a = robot.params.track
    path = CompositePath.chain([{"kind": "clothoid", "length": 1.0, "curvature_end": 2 / a}])
    with pytest.raises(ModeError, match="a/2"):
        drive(robot.params, path, SpeedProfile([SpeedSegment(1.0)], 0.5))
    with pytest.raises(ScenarioError, match="only"):
        PathInputs(robot.params, path, SpeedProfile([SpeedSegment(2.0)], 0.5))


# --------------------------------------------------------------------------------------------------
# The lagged roll/pitch response
# --------------------------------------------------------------------------------------------------


def _kernels(tau):
    def k0(sig):
        x = sig / tau
        return 30 / tau * x**2 * (1 - x) ** 2

    def k1(sig):
        x = sig / tau
        return 60 / tau**2 * x * (1 - x) * (1 - 2 * x)

    def k2(sig):
        x = sig / tau
        return 60 / tau**3 * (1 - 6 * x + 6 * x * x)

    return k0, k1, k2


def test_kernel_properties():
    tau = 0.25
    k0, k1, k2 = _kernels(tau)
    assert quad(k0, 0, tau, epsabs=1e-15)[0] == pytest.approx(1.0, abs=1e-14)
    for f in (k0, k1):
        assert f(0.0) == 0.0 and abs(f(tau)) < 1e-12
    # k' and k'' are the derivatives of k and k'.
    sig, h = np.linspace(0.01, 0.24, 9), 1e-6
    np.testing.assert_allclose((k0(sig + h) - k0(sig - h)) / (2 * h), k1(sig), rtol=1e-7,
                               atol=1e-6)
    np.testing.assert_allclose((k1(sig + h) - k1(sig - h)) / (2 * h), k2(sig), rtol=1e-7,
                               atol=1e-4)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_response_quadrature_against_adaptive_quadrature(robot):
    """PathMotion.response equals the convolution integrals to 1e-13 (windows across joints)."""
    p = robot.params
    motion = _mixed_motion(p)
    prof, path, tau = motion.inputs.profile, motion.path, p.response_time
    k = _kernels(tau)
    hist = (prof.speeds[0] ** 2 * path.sections[0].curvature_start, prof.accelerations[0],
            prof.speeds[0] * path.sections[0].curvature_start)

    def f(u, j):
        if u < prof.t0:
            return hist[j]
        s, v, acc = prof.evaluate(u)
        kappa = float(motion._curvature(np.array([s]))[0])
        return (v * v * kappa, float(acc), v * kappa)[j]  # a_lat, s̈, the yaw rate

    bps = motion.inputs.breakpoints()
    for t in [0.1, 0.3, *list(bps + 0.07), *list(bps + tau - 0.01), prof.end_time]:
        got = motion.response(t)
        pts = sorted({t - b for b in [*bps, prof.t0] if 0 < t - b < tau})
        for j in range(3):
            for order in range(3):
                def g(sig, j=j, order=order, t=t):
                    return f(t - sig, j) * k[order](sig)

                val, _ = quad(g, 0, tau, points=pts or None, epsabs=1e-16, epsrel=1e-15,
                              limit=200)
                scale = quad(lambda sig, g=g: abs(g(sig)), 0, tau, points=pts or None,
                             limit=200)[0]
                assert abs(got[order, j] - val) <= 1e-13 * max(1.0, scale), (t, j, order)


def test_response_rates_are_derivatives(robot):
    """ψ̇, ψ̈ by parts (∫a·k', ∫a·k'') are the time derivatives of ψ = ∫a·k."""
    motion = _mixed_motion(robot.params)
    h = 1e-5
    for t in np.linspace(0.05, motion.inputs.end_time - 0.05, 41):
        r0, rp, rm = motion.response(t), motion.response(t + h), motion.response(t - h)
        np.testing.assert_allclose((rp[0] - rm[0]) / (2 * h), r0[1], atol=2e-8)
        np.testing.assert_allclose((rp[1] - rm[1]) / (2 * h), r0[2], atol=2e-6)


def test_roll_and_pitch_are_c2_across_joints(robot):
    """ψ, θ and their first two derivatives are continuous where a_lat' and s̈ jump."""
    p = robot.params
    motion = _mixed_motion(p)
    eps = 1e-9
    for b in motion.inputs.breakpoints():
        lo, hi = motion.sample(b - eps), motion.sample(b + eps)
        for attr in ("euler", "euler_rate", "euler_acceleration"):
            d = getattr(hi, attr)[1:] - getattr(lo, attr)[1:]
            assert np.max(np.abs(d)) <= 1e-6, (b, attr, d)
    # The instantaneous law ψ = K_bal ṡ²κ would make the roll rate jump by K_bal ṡ³ Δκ' at the
    # clothoid → arc joint (s = 1.8 m): far above the tolerance used.
    tb = motion.inputs.profile.time_at(1.8)
    v = motion.sample(tb).speed
    assert p.roll_gain * v**3 * 0.6 / 1.0 > 1e-3


@pytest.mark.parametrize("t", [0.0, 0.1, 0.2, 0.25, 3.0, 9.9])
def test_steady_cases_keep_their_values(robot, t):
    """A constant history before t0 keeps ψ₁ = K_bal v²κ and θ₁ = −K_pitch s̈ exactly."""
    p = robot.params
    R = p.wheel_radius
    b = case_motion("B", p).motion.sample(t)
    assert b.euler[1] == -p.pitch_gain * 2 * R * 0.14 and b.euler[2] == 0.0
    np.testing.assert_array_equal(b.euler_rate[1:], 0.0)
    np.testing.assert_array_equal(b.euler_acceleration[1:], 0.0)
    c = case_motion("C", p).motion.sample(t)
    v = 6 * R
    assert c.euler[2] == pytest.approx(-p.roll_gain * v * v / 2.0, rel=1e-15, abs=0)
    assert c.euler[1] == 0.0
    np.testing.assert_array_equal(c.euler_rate[1:], 0.0)
    np.testing.assert_array_equal(c.euler_acceleration[1:], 0.0)


def test_response_time_parameter(robot):
    p = robot.params
    assert p.response_time == 0.25
    assert p.to_dict()["driving"]["response_time"] == 0.25
    slow = p.with_overrides({"driving": {"response_time": 1.0}})
    m = _mixed_motion(slow)
    t = m.inputs.breakpoints()[0]  # start of constant speed on the path: roll still lagging
    assert m._tau == 1.0 and not np.allclose(m.response(t + 0.3), _mixed_motion(p).response(t + 0.3))


# --------------------------------------------------------------------------------------------------
# Solved trajectories: clothoid (eqs. 32–36) and arcs
# --------------------------------------------------------------------------------------------------


def _ground_point_kinematics(tr, h):
    """G, Ġ, G̈ of rod 1's ground point: p₁ − h·c with c = R₁(e₁)e_z (world), from the table."""
    e = tr.point(1)[:, 3:]
    ed = tr.point(1, "velocity")[:, 3:]
    edd = tr.point(1, "acceleration")[:, 3:]
    c = matrix_from_angles(e, "zyx")[:, :, 2]
    w, al = omega_from_rates(e, ed, edd, "zyx")
    cd = np.cross(w, c)
    cdd = np.cross(al, c) + np.cross(w, cd)
    p, pd, pdd = (tr.point(1, q)[:, :3] for q in ("position", "velocity", "acceleration"))
    return p - h * c, pd - h * cd, pdd - h * cdd, w, al


def test_clothoid_normal_acceleration_grows_linearly(robot, clothoid_run):
    """Eqs. (33)–(36): along the clothoid a_n = v²·l/(R_c·l_c), l the distance from its start.

    Tested on G, the ground point under the CM: rod 1's CM acceleration (Pinocchio, solved) minus
    the acceleration of the roll/pitch shift h·R₁e_z (from the solved angles and their rates), to
    1e-9. Rod 1's CM itself differs from G by h·c̈, |c̈| ≤ |α₁| + |ω₁|² (|c| = 1), which is checked
    as the bound of its normal-acceleration error; it is dominated by the lag: the roll rate
    follows the linear growth of a_lat with a delay τ/2, and ψ̈ ≠ 0 during τ after each joint.
    """
    path, profile, motion, tr = clothoid_run
    h = robot.params.cm_height
    s = profile.evaluate(tr.t)[0]
    N = path.evaluate(s).normal
    _, _, Gdd, w, al = _ground_point_kinematics(tr, h)
    a_n = np.einsum("ij,ij->i", Gdd[:, :2], N)
    on = (s > 1.0) & (s < 1.0 + L_C)
    dist = s[on] - 1.0  # l of eq. (34)
    R_c = 1 / K_C
    np.testing.assert_allclose(a_n[on], V_CLOTHOID**2 * dist / (R_c * L_C), atol=1e-9)
    # Linear in l with the slope a_nu of eq. (33).
    slope = np.polyfit(dist, a_n[on], 1)[0]
    assert slope == pytest.approx(V_CLOTHOID**2 / R_c / L_C, rel=1e-9)
    # On the S-clothoid a_n goes linearly from +v²/R_c to −v²/R_c, on the arcs ±v²/R_c.
    on2 = (s > 4.0) & (s < 8.0)
    np.testing.assert_allclose(a_n[on2], V_CLOTHOID**2 * (K_C - 2 * K_C * (s[on2] - 4.0) / 4.0),
                               atol=1e-9)
    arc = (s > 3.0) & (s < 4.0)
    np.testing.assert_allclose(a_n[arc], V_CLOTHOID**2 * K_C, atol=1e-9)
    # Rod 1's CM: within h·(|α| + |ω|²) of the same line.
    a_cm = np.einsum("ij,ij->i", tr.point(1, "acceleration")[:, :2], N)
    bound = h * (np.linalg.norm(al, axis=1) + np.einsum("ij,ij->i", w, w))
    err = np.abs(a_cm - V_CLOTHOID**2 * motion._curvature(s))
    assert np.all(err <= bound + 1e-12)
    assert np.max(err[on]) < 0.02 * V_CLOTHOID**2 / R_c  # a small correction


def test_arcs_follow_the_ideal_differential_drive(robot, clothoid_run):
    """On arcs θ̇_inner/θ̇_outer = (1 − |κ|a/2)/(1 + |κ|a/2): left arc 8 inner, right arc 6 inner."""
    _, profile, _, tr = clothoid_run
    a = robot.params.track
    s = profile.evaluate(tr.t)[0]
    w6, w8 = tr.column("dtheta_6"), tr.column("dtheta_8")
    ratio = (1 - K_C * a / 2) / (1 + K_C * a / 2)
    left = (s > 3.0) & (s < 4.0)
    right = (s > 8.0) & (s < 9.0)
    assert left.sum() > 100 and right.sum() > 100
    np.testing.assert_allclose(w8[left] / w6[left], ratio, atol=1e-10)
    np.testing.assert_allclose(w6[right] / w8[right], ratio, atol=1e-10)
    np.testing.assert_allclose((w6 + w8) / 2 * robot.wheel_radius, V_CLOTHOID, atol=1e-10)


def test_roll_shift_on_an_arc(robot, clothoid_run):
    """After τ on the arc the roll is steady, K_bal v²κ, and the CM sits h·R₁e_z from G."""
    path, profile, _, tr = clothoid_run
    p = robot.params
    h = p.cm_height
    s = profile.evaluate(tr.t)[0]
    steady = (s > 3.0 + V_CLOTHOID * p.response_time) & (s < 4.0)
    psi = tr.column("psi_1")[steady]
    np.testing.assert_allclose(psi, p.roll_gain * V_CLOTHOID**2 * K_C, atol=1e-12)
    P = path.evaluate(s[steady])
    shift = tr.point(1)[steady, :3] - np.column_stack([P.position, np.zeros(psi.size)])
    # Outwards (to the right of a left turn) by h·sin ψ, height h·cos ψ, no longitudinal shift.
    np.testing.assert_allclose(np.einsum("ij,ij->i", shift[:, :2], P.normal), -h * np.sin(psi),
                               atol=1e-10)
    np.testing.assert_allclose(np.einsum("ij,ij->i", shift[:, :2], P.tangent), 0.0, atol=1e-10)
    np.testing.assert_allclose(shift[:, 2], h * np.cos(psi), atol=1e-10)
    assert np.all(psi > 0)
