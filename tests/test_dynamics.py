"""Forces along a trajectory (docs/dynamics.md) against closed forms derived here by hand, the
URDF as yourdfpy reads it, finite differences (virtual work) and the springs closure's
equilibrium (the other formulation of the same statics)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

import robotnik_pin as rp
from robotnik_pin.core.dynamics import ContactDynamics, forces
from robotnik_pin.core.statics import SpringClosure, static_sample
from robotnik_pin.exceptions import InputError
from robotnik_pin.motion.wheel_driven import WheelDrivenMotion
from robotnik_pin.robot.model import robot_from_parameters
from robotnik_pin.terrain.planes import PlaneTerrain

REPO_URDF = Path(__file__).resolve().parents[1] / "urdf" / "robotnik.urdf"
G = 9.81
WHEEL_LINKS = ("wheel_rr", "wheel_fr", "wheel_rl", "wheel_fl")   # wheels 6, 7, 8, 9
ROCKER_LINKS = ("rocker_rr", "rocker_fr", "rocker_rl", "rocker_fl")  # rockers 2, 3, 4, 5


@pytest.fixture(scope="module")
def urdf():
    return yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)


def _bodies(urdf, q):
    """Every link's mass and CM in the world at the Pinocchio configuration q (yourdfpy's
    kinematics, the base placed by q's free-flyer)."""
    robot = rp.load_robot()
    m = robot.model
    urdf.update_cfg({j: q[m.joints[m.getJointId(j)].idx_q] for j in urdf.actuated_joint_names})
    base = pin.XYZQUATToSE3(q[:7]).homogeneous
    out = {}
    for name, link in urdf.link_map.items():
        if link.inertial is None or link.inertial.mass == 0.0:
            continue
        T = base @ urdf.get_transform(name, "base_link")
        cm = (T @ link.inertial.origin)[:3, 3]
        out[name] = (float(link.inertial.mass), cm)
    return out


def _spin_inertia(urdf) -> float:
    """The wheel's moment of inertia about its axle (its link's y axis), from the URDF."""
    link = urdf.link_map["wheel_rr"]
    R = link.inertial.origin[:3, :3]
    return float((R @ link.inertial.inertia @ R.T)[1, 1])


def _level_state(robot, speed=0.0, accel=0.0):
    q = robot.rest_configuration()
    v = np.zeros(robot.nv)
    a = np.zeros(robot.nv)
    R = robot.params.wheel_radius
    v[0], a[0] = speed, accel
    for c in robot.corners:
        v[c.wheel_v], a[c.wheel_v] = speed / R, accel / R
    return q, v, a


def _one(robot, q, v, a, terrain=None, t=0.0):
    return ContactDynamics(robot, terrain).evaluate(np.array([t]), q[None], v[None], a[None])


def test_rnea_is_crba_times_a_plus_nonlinear_effects(robot, solved_cases):
    """The generalised forces the split balances: pin.rnea = M(q)·a + h(q, v) on a solved case."""
    _, tr = solved_cases["C"]
    m, d = robot.model, robot.model.createData()
    for k in (0, 250, 999):
        q, v, a = tr.q[k], tr.v[k], tr.a[k]
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(m, d, q, v)
        tau = pin.rnea(m, d, q, v, a)
        assert np.max(np.abs(tau - (M @ a + h))) <= 1e-10 * max(1.0, np.max(np.abs(tau)))
    got = forces(tr, robot).generalized
    for k in (0, 250, 999):
        assert np.array_equal(got[k], pin.rnea(m, d, tr.q[k], tr.v[k], tr.a[k]))


def test_at_rest_on_flat_ground(robot, urdf):
    """Σλ = M g; the front/rear split from the moment balance about the CM; left = right; each
    spring torque = the moment of the wheel's load and the corner's weights about the pivot."""
    q, v, a = _level_state(robot)
    ft = _one(robot, q, v, a)
    bodies = _bodies(urdf, q)
    M = sum(mass for mass, _ in bodies.values())
    xG = sum(mass * cm[0] for mass, cm in bodies.values()) / M
    contacts = np.array([bodies[w][1] for w in WHEEL_LINKS])  # the wheel CMs are on the axles
    x_rear, x_front = contacts[0, 0], contacts[1, 0]
    front = M * G * (xG - x_rear) / (x_front - x_rear)
    lam = ft.normal[0]
    W = M * G
    assert abs(lam.sum() - W) <= 1e-9 * W
    assert abs(lam[1] + lam[3] - front) <= 1e-9 * W
    assert abs(lam[0] - lam[2]) <= 1e-9 * W and abs(lam[1] - lam[3]) <= 1e-9 * W
    assert np.max(np.abs(ft.longitudinal)) <= 1e-9 * W and np.max(np.abs(ft.lateral)) <= 1e-9 * W
    assert np.max(np.abs(ft.torque)) <= 1e-9
    # the pivots C: the rocker joints' origins (yourdfpy)
    base = pin.XYZQUATToSE3(q[:7]).homogeneous
    for i, (rocker, wheel) in enumerate(zip(ROCKER_LINKS, WHEEL_LINKS, strict=True)):
        joint = next(j for j in urdf.robot.joints if j.child == rocker)
        C = (base @ urdf.get_transform(joint.parent, "base_link") @ joint.origin)[:3, 3]
        A_x = bodies[wheel][1][0]  # the contact is under the axle on level ground
        hand = (A_x - C[0]) * lam[i] - G * sum(bodies[b][0] * (bodies[b][1][0] - C[0])
                                               for b in (rocker, wheel))
        assert abs(ft.spring_torque[0, i] - hand) <= 1e-9 * W * 0.46, i
    assert ft.feasible.all() and not ft.events()


@pytest.mark.parametrize("drive", ["rear", "awd"])
def test_straight_traction(robot, urdf, drive):
    """Στ = M α R + Σ_all I_w α/R; rear: τ₆ = τ₈ and the free wheels' ground force −I α/R²;
    awd: the same friction use F/λ on the four wheels."""
    r = robot_from_parameters(robot.params.with_overrides({"drive": {"configuration": drive}}))
    alpha, R = 1.5, r.params.wheel_radius
    q, v, a = _level_state(r, speed=1.0, accel=alpha)
    ft = _one(r, q, v, a)
    M = sum(mass for mass, _ in _bodies(urdf, q).values())
    Iw = _spin_inertia(urdf)
    total = M * alpha * R + 4 * Iw * alpha / R
    tau = ft.torque[0]
    assert abs(tau.sum() - total) <= 1e-9 * total
    F, lam = ft.longitudinal[0], ft.normal[0]
    if drive == "rear":
        assert abs(tau[0] - tau[2]) <= 1e-9 * total and tau[1] == tau[3] == 0.0
        assert np.allclose(F[[1, 3]], -Iw * alpha / R ** 2, rtol=1e-9, atol=0)
    else:
        use = F / lam
        assert np.ptp(use) <= 1e-9 * np.abs(use).max()
        assert np.allclose(tau, R * F + Iw * alpha / R, rtol=1e-9, atol=0)
    assert abs(F.sum() - M * alpha) <= 1e-9 * M * alpha


def _slope_state(robot, beta, speed):
    """The rest geometry on the plane z = tan β·x, the chassis pitched nose up by β (REP-103:
    θ = −β), moving up the slope at constant speed."""
    h = robot.params.cm_height
    Rm = pin.utils.rotate("y", -beta)
    n = np.array([-math.sin(beta), 0.0, math.cos(beta)])
    q = robot.rest_configuration()
    q[:3] = h * n
    q[3:7] = pin.Quaternion(Rm).coeffs()
    v = np.zeros(robot.nv)
    v[0] = speed
    for c in robot.corners:
        v[c.wheel_v] = speed / robot.params.wheel_radius
    return q, v, np.zeros(robot.nv)


@pytest.mark.parametrize("drive", ["rear", "awd"])
def test_uphill_at_constant_speed(robot, urdf, drive):
    """Στ = M g sin β R on a plane of slope β at constant speed."""
    r = robot_from_parameters(robot.params.with_overrides({"drive": {"configuration": drive}}))
    beta = math.radians(12.0)
    q, v, a = _slope_state(r, beta, 0.8)
    ft = _one(r, q, v, a, terrain=PlaneTerrain.sloping(beta))
    M = sum(mass for mass, _ in _bodies(urdf, q).values())
    want = M * G * math.sin(beta) * r.params.wheel_radius
    assert abs(ft.torque[0].sum() - want) <= 1e-9 * want
    # along the plane's normal (the chassis' z): the loads and the closure's force carry the
    # weight (the rigid rest geometry on a slope is not the springs' equilibrium there)
    assert abs(ft.normal[0].sum() + ft.closure[0, 0] - M * G * math.cos(beta)) <= 1e-9 * M * G
    assert ft.feasible.all()


def test_a_slope_beyond_the_friction_is_flagged(robot):
    """Rear drive standing on 30° in the springs' equilibrium there: the rear wheels hold the
    robot alone, F₆ + F₈ = M g sin β, more than μ(λ₆ + λ₈)."""
    beta = math.radians(30.0)
    terrain = PlaneTerrain.sloping(beta)
    eq = SpringClosure(robot, terrain).solve(static_sample())
    cd = ContactDynamics(robot, terrain)
    t = np.array([1.0, 1.1, 1.2])
    z = np.zeros((3, robot.nv))
    ft = cd.evaluate(t, np.tile(eq.q, (3, 1)), z, z)
    mu = robot.params.friction_coefficient
    lam = ft.normal[0]
    assert (ft.longitudinal[0, [0, 2]].sum() / (lam[0] + lam[2])) > mu  # the hand criterion
    events = ft.events()
    assert {(e.check, e.wheel) for e in events} == {("friction", 6), ("friction", 8)}
    for e in events:
        assert (e.t_start, e.t_end, e.samples) == (1.0, 1.2, 3)
        assert e.worst > 1.0
    assert not ft.feasible.any()
    assert np.all(ft.friction_use[:, [0, 2]] > 1.0) and np.all(ft.friction_use[:, [1, 3]] < 1.0)


def test_motor_limit_and_lift_off_are_flagged(robot, urdf):
    """A motor limit below the need; front rockers held far beyond their springs' neutral angle
    (what a kinematic closure may impose): the spring lifts the wheel, λ = (τ_s + weights'
    moment)/(A − C)_x < 0 by hand."""
    weak = robot_from_parameters(robot.params.with_overrides({"motor": {"torque_limit": 1.0}}))
    q, v, a = _level_state(weak, speed=1.0, accel=1.5)
    ft = _one(weak, q, v, a, t=2.5)
    assert {(e.check, e.wheel) for e in ft.events()} == {("motor", 6), ("motor", 8)}
    assert all(e.limit == 1.0 and e.t_start == 2.5 for e in ft.events())
    q, v, a = _level_state(robot)
    for c in robot.corners:
        if c.corner.wheel in (7, 9):
            q[c.rocker_q] = -0.25
    ft = _one(robot, q, v, a)
    checks = {(e.check, e.wheel) for e in ft.events()}
    assert {("lift_off", 7), ("lift_off", 9)} <= checks
    bodies = _bodies(urdf, q)
    base = pin.XYZQUATToSE3(q[:7]).homogeneous
    k = robot.params.rocker_spring_stiffness
    neutral = ContactDynamics(robot).neutral
    for i in (1, 3):
        rocker, wheel = ROCKER_LINKS[i], WHEEL_LINKS[i]
        joint = next(j for j in urdf.robot.joints if j.child == rocker)
        C = (base @ urdf.get_transform(joint.parent, "base_link") @ joint.origin)[:3, 3]
        B = bodies[wheel][1]
        A_x = B[0]  # level axle: the lowest rim point is under it
        tau_s = -k * (q[robot.corners[i].rocker_q] - neutral[i])
        weights = G * sum(bodies[b][0] * (bodies[b][1][0] - C[0]) for b in (rocker, wheel))
        hand = (tau_s + weights) / (A_x - C[0])
        assert hand < 0
        assert abs(ft.normal[0, i] - hand) <= 1e-9 * ContactDynamics(robot).weight


def _circle(robot, w_right, w_left, duration=3.0):
    motion = WheelDrivenMotion(robot.params, rp.PolynomialInputs([0.0, w_right], [0.0, w_left]))
    return rp.simulate(robot, motion, rp.time_grid(duration, 0.01))


@pytest.mark.parametrize("drive", ["rear", "awd"])
def test_constant_speed_circle(robot, urdf, drive):
    """Ideal rolling on a circle (the roll settled): the horizontal contact forces sum to
    Σ_b m_b φ̇² (c − G_b) towards the centre c, and their moment about the vertical through c
    vanishes (the angular momentum about it is constant)."""
    r = robot_from_parameters(robot.params.with_overrides({"drive": {"configuration": drive}}))
    p = r.params
    wR, wL = 9.0, 6.0
    tr = _circle(r, wR, wL)
    ft = forces(tr, r)
    R, a_track = p.wheel_radius, p.track
    vx, yaw_rate = R * (wR + wL) / 2, R * (wR - wL) / a_track
    rho = vx / yaw_rate  # the ground point P's circle (docs/slip.md), centre to the left
    cd = ContactDynamics(r)
    for k in (150, 220, 299):
        q = tr.q[k]
        yaw = float(tr.table[k, 0, 0, 3])
        R1 = pin.XYZQUATToSE3(q[:7]).rotation
        P = q[:3] - p.cm_height * R1[:, 2]  # the ground point under the CM
        centre = np.array([P[0] - rho * math.sin(yaw), P[1] + rho * math.cos(yaw)])
        bodies = _bodies(urdf, q)
        want = sum(mass * yaw_rate ** 2 * (centre - cm[:2]) for mass, cm in bodies.values())
        f_world, A_pts = _world_forces(cd, ft, tr, k)
        # the closure wrench (the paper's roll law): its force along the chassis' z at p₁, its
        # moments about the chassis' x and y
        wf = ft.closure[k, 0] * R1[:, 2]
        wm = R1 @ np.array([ft.closure[k, 1], ft.closure[k, 2], 0.0])
        total = f_world.sum(axis=0) + wf
        W = cd.weight
        assert np.max(np.abs(total[:2] - want)) <= 1e-8 * W, (k, total, want)
        arms = np.vstack([A_pts, q[:3]])
        fs = np.vstack([f_world, wf])
        moment = sum((arms[i, 0] - centre[0]) * fs[i, 1] - (arms[i, 1] - centre[1]) * fs[i, 0]
                     for i in range(5)) + wm[2]
        assert abs(moment) <= 1e-8 * W * p.wheelbase
    # the skid turn: the outer (right, faster) wheels push, the inner ones brake
    F = ft.longitudinal[-1]
    assert F[0] > 0 > F[2]
    if drive == "awd":
        assert F[1] > 0 > F[3]


def _world_forces(cd, ft, tr, k):
    """The split's contact forces of instant k in the world, λn + Ft + Ll, and their points A."""
    m, d = cd.model, cd.data
    q = tr.q[k, :cd.nq]
    pin.framesForwardKinematics(m, d, q)
    H = np.array([d.oMf[f].homogeneous for f in cd.wheel_frames])
    B, axis = H[:, :3, 3], H[:, :3, 1]
    geo = cd.terrain.disc_contact(B, axis, cd.radius)
    n = geo.normal
    t = np.cross(axis, n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    lv = np.cross(n, t)
    f = (ft.normal[k][:, None] * n + ft.longitudinal[k][:, None] * t
         + ft.lateral[k][:, None] * lv)
    return f, geo.point


def test_virtual_work_against_finite_differences(robot, solved_cases, rng):
    """Σ f_i·δA_i + τ_w·δθ_w + τ_s·δα + w·δ(z, roll, pitch) = rnea·δq for random δq, δA_i by
    central differences of the wheels' material points that touch the ground (no Jacobian of the
    code under test); the closure wrench acts on the free-flyer's body z, x and y rows."""
    _, tr = solved_cases["C"]
    ft = forces(tr, robot)
    cd = ContactDynamics(robot)
    m, d = robot.model, robot.model.createData()
    for k in (10, 500):
        q = tr.q[k]
        f, A = _world_forces(cd, ft, tr, k)
        pin.framesForwardKinematics(m, d, q)
        local = [d.oMf[fr].actInv(A[i]) for i, fr in enumerate(cd.wheel_frames)]
        tau = pin.rnea(m, d, q, tr.v[k], tr.a[k])
        for _ in range(3):
            dq = rng.normal(size=robot.nv)
            eps = 1e-6
            moved = []
            for s in (eps, -eps):
                qs = pin.integrate(m, q, s * dq)
                pin.framesForwardKinematics(m, d, qs)
                moved.append(np.array([d.oMf[fr].act(local[i])
                                       for i, fr in enumerate(cd.wheel_frames)]))
            dA = (moved[0] - moved[1]) / (2 * eps)
            work = float(np.sum(f * dA))
            for i, c in enumerate(robot.corners):
                work += ft.torque[k, i] * dq[c.wheel_v] + ft.spring_torque[k, i] * dq[c.rocker_v]
            work += float(ft.closure[k] @ dq[[2, 3, 4]])
            want = float(tau @ dq)
            assert abs(work - want) <= 1e-7 * cd.weight * np.abs(dq).max(), (k, work, want)


@pytest.mark.parametrize("slope", [0.15, -0.3])
def test_the_springs_equilibrium_is_reproduced(robot, slope):
    """Standing up or down a slope, the springs closure's equilibrium (its own Newton on q and
    the forces) is what the split finds at its q: the normal loads, the rear wheels' forces
    (equal shares of equal loads in both), no lateral force, and no closure wrench."""
    terrain = PlaneTerrain.sloping(slope)
    eq = SpringClosure(robot, terrain).solve(static_sample())
    z = np.zeros(robot.nv)
    ft = _one(robot, eq.q, z, z, terrain=terrain)
    W = ContactDynamics(robot).weight
    assert np.max(np.abs(ft.normal[0] - eq.normal)) <= 1e-8 * W
    assert np.max(np.abs(ft.longitudinal[0] - eq.longitudinal)) <= 1e-8 * W
    assert np.max(np.abs(ft.lateral[0] - eq.lateral)) <= 1e-8 * W
    assert np.max(np.abs(ft.torque[0] - eq.motor_torque)) <= 1e-8 * W * 0.11
    assert np.max(np.abs(ft.closure)) <= 1e-8 * W


@pytest.mark.parametrize("run", ["case D", "case-e"])
def test_the_warm_start_finds_each_instants_own_fixed_point(robot, run, rng):
    """The batched split starts the loads' fixed point from loads interpolated inside blocks of
    instants; each instant has one fixed point, so the batch must give what the instant alone
    gives, started from the rest loads (a batch of one has no warm start): case D (nine sections,
    the speed's jumps) and case E (the bump on the springs), on random instants and on every
    block's seams, to 1e-10 W."""
    from robotnik_pin.core.dynamics import WARM_STRIDE
    from robotnik_pin.core.trajectory import run_scenario
    from robotnik_pin.motion.scenario import example_scenarios

    terrain = None
    if run == "case D":
        tr = rp.simulate(robot, rp.case_motion("D", robot.params).motion,
                         rp.time_grid(19.89, 0.01))
    else:
        sc, tr = run_scenario(example_scenarios()["case-e"], robot=robot)
        terrain = sc.terrain
    batch = forces(tr, robot, terrain)
    cd = ContactDynamics(robot, terrain)
    W = cd.weight
    seams = np.r_[WARM_STRIDE - 1, WARM_STRIDE, 5 * WARM_STRIDE - 1, tr.t.size - 1]
    for i in np.r_[seams, rng.choice(tr.t.size, 30, replace=False)]:
        one = cd.evaluate(tr.t[i:i + 1], tr.q[i:i + 1], tr.v[i:i + 1], tr.a[i:i + 1])
        for name in ("normal", "longitudinal", "lateral"):
            assert np.max(np.abs(getattr(one, name)[0] - getattr(batch, name)[i])) <= 1e-10 * W
        assert np.max(np.abs(one.torque[0] - batch.torque[i])) <= 1e-10 * W * 0.11


def test_chunks_and_the_cli_give_the_same_table(robot, solved_cases, tmp_path):
    """forces() does not depend on its chunk; ``case C --forces`` writes the same table, the
    figure and the summary, atomically beside the run."""
    from robotnik_pin.cli import main

    _, tr = solved_cases["C"]
    a = forces(tr, robot)
    b = forces(tr, robot, chunk=37)
    for name in ("normal", "longitudinal", "lateral", "torque", "closure", "flags"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.events() == b.events()
    assert main(["case", "C", "--forces", "--duration", "2", "--out", str(tmp_path),
                 "--quiet"]) == 0
    import pandas as pd

    df = pd.read_csv(tmp_path / "case_C_forces.csv")
    n = df.shape[0]
    assert n == 201
    want = a.to_frame().iloc[:n]
    assert list(df.columns) == list(want.columns)
    num = [c for c in df.columns if c != "feasible"]
    assert np.allclose(df[num].to_numpy(), want[num].to_numpy(), rtol=1e-12, atol=1e-12)
    assert (tmp_path / "case_C_forces.png").stat().st_size > 10_000


def test_bad_states_are_refused(robot):
    cd = ContactDynamics(robot)
    q, v, a = _level_state(robot)
    q2 = q.copy()
    q2[0] = np.nan
    with pytest.raises(InputError, match=r"q is not finite at t = 0\.5 s"):
        cd.evaluate(np.array([0.5]), q2[None], v[None], a[None])
    with pytest.raises(InputError, match=r"v must be \(1, 14\)"):
        cd.evaluate(np.array([0.0]), q[None], v[None, :5], a[None])


# -- the lean of a skid turn: the friction law in the springs' equilibrium (§4) -------------


def _awd_icr(robot, **rocker):
    overrides = {"drive": {"configuration": "awd"}, "slip": {"model": "icr", "chi": 3.0}}
    if rocker:
        overrides["rocker"] = rocker
    return robot_from_parameters(robot.params.with_overrides(overrides))


def _case_c_springs(r, duration=2.0):
    motion = rp.case_motion("C", r.params).motion.with_suspension("springs")
    return rp.simulate(r, motion, rp.time_grid(duration, 0.05))


def test_the_law_is_the_default_for_awd_with_icr(robot):
    from robotnik_pin.core.statics import tangential_rule

    assert tangential_rule(robot.params) == "distribution"
    assert tangential_rule(_awd_icr(robot).params) == "law"
    rear_icr = robot.params.with_overrides({"slip": {"model": "icr", "chi": 3.0}})
    assert tangential_rule(rear_icr) == "distribution"
    forced = robot.params.with_overrides({"friction": {"tangential": "law"}})
    assert tangential_rule(forced) == "law"
    assert SpringClosure(_awd_icr(robot), PlaneTerrain()).tangential == "law"


def test_a_skid_turn_leans_into_the_turn(robot):
    """Case C (a right turn, φ̇ < 0) driven by all four wheels on the springs: the inner (right)
    treads brake and the outer ones push, by the slip map's longitudinal slip; the trailing arms
    turn that into roll to the right, into the turn (ψ > 0 lifts the left side), where the
    paper's gain law leans outwards; the lateral drag pulls the rear contacts inwards and the
    front ones outwards. Every contact within its friction cone."""
    r = _awd_icr(robot)
    tr = _case_c_springs(r)
    yaw_rate = tr.table[-1, 1, 0, 3]
    assert yaw_rate < 0
    roll = tr.table[-1, 0, 0, 5]
    assert math.radians(1.0) < roll < math.radians(6.0)
    paper = rp.simulate(r, rp.case_motion("C", r.params).motion, rp.time_grid(2.0, 0.05))
    assert paper.table[-1, 0, 0, 5] < 0  # the gain law: outwards
    fx = tr.extra[-1, 4:8]
    fy = tr.extra[-1, 8:12]
    fz = tr.extra[-1, :4]
    assert fx[0] < 0 and fx[1] < 0 and fx[2] > 0 and fx[3] > 0  # 6, 7 inner; 8, 9 outer
    assert fy[0] < 0 and fy[2] < 0 and fy[1] > 0 and fy[3] > 0  # rear towards the centre
    use = np.hypot(fx, fy) / (r.params.friction_coefficient * fz)
    assert np.all(use < 1.0)
    assert tr.residual.max() <= 1e-10


def test_rigid_springs_take_the_lean_away(robot):
    """The lean is the springs' compliance: ψ → 0 as k → ∞, as 1/k."""
    rolls = {}
    for k in (1.0e4, 1.0e5):
        tr = _case_c_springs(_awd_icr(robot, spring_stiffness=k), duration=1.0)
        rolls[k] = tr.table[-1, 0, 0, 5]
    soft = _case_c_springs(_awd_icr(robot), duration=1.0).table[-1, 0, 0, 5]
    assert abs(rolls[1.0e5]) < 2e-3 * abs(soft)
    assert abs(rolls[1.0e4] / rolls[1.0e5] - 10.0) < 0.5


def test_law_run_rates_are_the_differences_of_its_positions(robot):
    """Case D (clothoids, speed changes: the filtered yaw rate and the lean moving) on the
    springs with the friction law: v and a of the solve against central differences of its
    configurations (pin.difference). Truncation dt²/6·|x⃛| (first) and dt²/12·|x⁗| (second),
    the higher derivatives estimated from the solved accelerations by differences, × 4; plus the
    positions' noise (Newton to 1e-12) over dt and dt²."""
    r = _awd_icr(robot)
    spec = rp.case_motion("D", r.params)
    dt = 0.01
    times = spec.times(dt)[400:700]
    tr = rp.simulate(r, spec.motion.with_suspension("springs"), times)
    m = r.model
    nv = r.nv
    d = np.array([pin.difference(m, tr.q[k - 1, :15], tr.q[k + 1, :15])
                  for k in range(1, times.size - 1)]) / (2 * dt)
    dd = np.array([pin.difference(m, tr.q[k, :15], tr.q[k + 1, :15])
                   - pin.difference(m, tr.q[k - 1, :15], tr.q[k, :15])
                   for k in range(1, times.size - 1)]) / dt ** 2
    a = tr.a[:, :nv]
    jerk = np.abs(np.diff(a, axis=0)).max(axis=0) / dt
    snap = np.abs(np.diff(a, 2, axis=0)).max(axis=0) / dt ** 2
    noise = 1e-11
    # the joints (rockers, wheels): the suspension's own motion. (The free-flyer's rows of
    # pin.difference, the log of the relative placement, carry a further O(dt²) Magnus term
    # [ν, ν̇]·dt²/3 in a turn, which this bound does not hold.)
    tol_v = 4 * dt ** 2 / 6 * jerk + noise / dt
    tol_a = 4 * dt ** 2 / 12 * snap + 4 * noise / dt ** 2
    # The wheels' θ̈ jumps where case D's speed profile changes section (the paper's): their
    # second differences there are not bounded by x⁗; the rockers' (the lean) are C².
    joints = slice(6, nv)
    rockers = [c.rocker_v for c in r.corners]
    ev = np.abs(d - tr.v[1:-1, :nv]).max(axis=0)[joints]
    ea = np.abs(dd - a[1:-1]).max(axis=0)[rockers]
    assert np.all(ev <= tol_v[joints]), (ev, tol_v[joints])
    assert np.all(ea <= tol_a[rockers]), (ea, tol_a[rockers])
    assert np.ptp(tr.q[:, [c.rocker_q for c in r.corners]]) > 0.05  # the lean moves


@pytest.mark.parametrize("drive,tol", [("rear", 1e-3), ("awd", 4e-2)])
def test_the_split_of_a_law_run_is_near_its_equilibrium(robot, drive, tol):
    """On a springs run under the friction law (case C), the split finds the closure's own
    normal and longitudinal forces: the same law, the same corrections (ν_x − ν_ψ y on the driven
    wheels, ν_y + ν_ψ x sideways, in proportion to the loads), the same springs. Rear drive to
    1e-3 W; all-wheel drive to 4e-2 W, where each trailing arm feeds its wheel's traction back
    into its load (a loop gain of ~0.7) and so amplifies the small difference of the two lateral
    slips: the trajectory's own against the closure's nominal contact positions. The closure
    wrench is then below 4 % of W·ℓ, where the paper's gain law needs 15 %."""
    r = robot_from_parameters(robot.params.with_overrides(
        {"drive": {"configuration": drive}, "slip": {"model": "icr", "chi": 3.0},
         "friction": {"tangential": "law"}}))
    tr = _case_c_springs(r, duration=1.0)
    ft = forces(tr, r)
    W = ContactDynamics(r).weight
    Wl = W * r.params.wheelbase
    assert np.max(np.abs(ft.normal - tr.extra[:, :4])) <= tol * W
    assert np.max(np.abs(ft.longitudinal - tr.extra[:, 4:8])) <= tol * W
    # the driving torques of every wheel (torque_6 … torque_9; a rear drive's free wheels none)
    assert np.max(np.abs(ft.torque - tr.extra[:, 12:16])) <= tol * W * r.params.wheel_radius
    assert np.all((tr.extra[:, [13, 15]] == 0.0) == (drive == "rear"))
    assert np.max(np.abs(ft.closure[:, 1:])) <= 0.04 * Wl
    paper = rp.simulate(r, rp.case_motion("C", r.params).motion, rp.time_grid(1.0, 0.05))
    assert np.max(np.abs(forces(paper, r).closure[:, 1])) > 0.15 * Wl


def test_the_forces_need_the_pinocchio_state(robot):
    """A trajectory of the paper's 102 variables is refused with the way out named."""
    c = rp.case_motion("B", robot.params)
    tr = rp.simulate_paper(robot, c.motion, rp.time_grid(0.2, 0.1))
    with pytest.raises(InputError, match="Pinocchio formulation"):
        forces(tr, robot)


def test_parquet_table_is_the_csv(robot, tmp_path):
    """--forces --parquet: the same table in both files (feasible as booleans in Parquet)."""
    pytest.importorskip("pyarrow")
    import pandas as pd

    from robotnik_pin.cli import main

    assert main(["case", "B", "--forces", "--parquet", "--duration", "1", "--out",
                 str(tmp_path), "--quiet"]) == 0
    a = pd.read_csv(tmp_path / "case_B_forces.csv")
    b = pd.read_parquet(tmp_path / "case_B_forces.parquet")
    assert list(a.columns) == list(b.columns) and b["feasible"].dtype == bool
    num = [c for c in a.columns if c != "feasible"]
    assert np.array_equal(a[num].to_numpy(), b[num].to_numpy())
    assert (a["feasible"].astype(bool) == b["feasible"]).all()


def test_case_c_rates_driven_on_the_springs_through_the_slip_map(robot):
    """The physics engine's experiment: all four wheels turning at case C's rates, the icr map
    at χ = 3, the springs with the friction law on flat ground (the wheel-driven mode). The
    chassis' ground point runs on the map's circle, radius χ(a/2)(ω_R + ω_L)/(ω_R − ω_L) by hand
    (the lag settled; the roll moves the CM's circle by h·sin ψ: to 1e-6 m, the pitch's share is
    (h sin θ)²/2R ~ 1e-8 m); it leans into this left turn
    (ψ < 0: the left side down), where the paper's gain law leans it outwards; the joints' rates
    are the differences of their positions."""
    r = _awd_icr(robot)
    p = r.params
    R, a = p.wheel_radius, p.track
    v, Rc = 0.66, 2.0
    wR, wL = v * (1 + a / (2 * Rc)) / R, v * (1 - a / (2 * Rc)) / R
    inputs = rp.PolynomialInputs([0.0, wR], [0.0, wL])
    dt = 0.01
    tr = rp.simulate(r, WheelDrivenMotion(p, inputs, suspension="springs"),
                     rp.time_grid(3.0, dt))
    assert tr.residual.max() <= 1e-10
    radius = 3.0 * (a / 2) * (wR + wL) / (wR - wL)
    k = slice(150, None)
    yaw_rate = tr.table[k, 1, 0, 3]
    speed = np.hypot(tr.table[k, 1, 0, 0], tr.table[k, 1, 0, 1])
    roll = tr.table[k, 0, 0, 5]
    # the CM at h along the chassis' z over P, R_x(ψ)e_z = (0, −sin ψ, cos ψ): ψ < 0 moves it
    # towards the centre (left), its circle's radius is radius + h·sin ψ
    assert np.allclose(speed / yaw_rate, radius + p.cm_height * np.sin(roll), rtol=0, atol=1e-6)
    assert math.radians(-4.0) < roll[-1] < math.radians(-1.0)
    paper = rp.simulate(r, WheelDrivenMotion(p, inputs), rp.time_grid(3.0, 0.05))
    assert paper.table[-1, 0, 0, 5] > 0
    d = np.array([pin.difference(r.model, tr.q[j - 1, :15], tr.q[j + 1, :15])
                  for j in range(1, tr.t.size - 1)]) / (2 * dt)
    jerk = np.abs(np.diff(tr.a[:, :r.nv], axis=0)).max(axis=0) / dt
    tol = 4 * dt ** 2 / 6 * jerk + 1e-11 / dt
    joints = slice(6, r.nv)
    assert np.all(np.abs(d - tr.v[1:-1, :r.nv]).max(axis=0)[joints] <= tol[joints])
