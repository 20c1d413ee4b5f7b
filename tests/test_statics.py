"""The springs closure (issue 10 §3) against independent truth.

- the equilibrium rows' Jacobian against central differences (pin.integrate on q, + on f̂);
- their gravity part against ``pin.computeGeneralizedGravity`` (the generalised form);
- closed forms derived by hand here: rest on flat ground (the masses and their positions from
  yourdfpy), an uphill plane and a cross slope (load sums, axle loads from the moment balance about
  the contacts, stiff springs → the slope, default springs → the slope plus the springs'
  deflection under the load shift), traction on flat ground (the load transfer M·a·h/L, which
  forces applied at the chassis would not give);
- one wheel on a step: the spring and contact equilibrium written out here with yourdfpy's
  kinematics, solved with ``scipy.optimize.fsolve``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from scipy.optimize import fsolve, least_squares

from robotnik_pin.core.statics import (
    EQUILIBRIUM_ROWS,
    FORCE_NAMES,
    LiftOffError,
    SpringClosure,
    static_sample,
)
from robotnik_pin.exceptions import ParameterError
from robotnik_pin.terrain.contact import SurfaceTerrain
from robotnik_pin.terrain.planes import FlatTerrain, PlaneTerrain
from robotnik_pin.terrain.surfaces import CosineBump, Surface, smooth_step

G0 = 9.81
REPO_URDF = Path(__file__).resolve().parents[1] / "urdf" / "robotnik.urdf"


def _perturbed(robot, closure, rng, sample):
    """A configuration and forces near the equilibrium's guess (joints and pose perturbed)."""
    q = closure.initial_guess(sample)
    q[:3] += rng.normal(0, 0.01, 3)
    R = pin.Quaternion(q[3:7]).toRotationMatrix() @ pin.exp3(rng.normal(0, 0.05, 3))
    q[3:7] = pin.Quaternion(R).coeffs()
    for c in robot.corners:
        q[c.rocker_q] = rng.uniform(-0.3, 0.3)
        q[c.wheel_q] = rng.uniform(-20, 20)
    f = closure.rest_forces + rng.normal(0, 0.05, len(FORCE_NAMES))
    return q, f


TERRAINS = {
    "flat": FlatTerrain(),
    "slope": PlaneTerrain.sloping(0.15, -0.08),
    "bump": SurfaceTerrain(CosineBump(0.05, 0.6, 0.0, y_min=0.0, edge=0.1)),
}


#: The tangential rules (docs/dynamics.md §4): the terrain issue's distribution, and the
#: friction law with a rear and an all-wheel drive.
RULES = {"distribution": ("distribution", "rear"), "law-rear": ("law", "rear"),
         "law-awd": ("law", "awd")}


def _rule_closure(robot, terrain, rule):
    tangential, drive = RULES[rule]
    if drive != robot.params.drive_configuration:
        from robotnik_pin.robot.model import robot_from_parameters

        robot = robot_from_parameters(robot.params.with_overrides(
            {"drive": {"configuration": drive}}))
    return SpringClosure(robot, terrain, tangential=tangential)


@pytest.mark.parametrize("rule", list(RULES))
@pytest.mark.parametrize("name", list(TERRAINS))
def test_jacobian_against_finite_differences(robot, rng, name, rule):
    closure = _rule_closure(robot, TERRAINS[name], rule)
    sample = static_sample(0.3, 0.05, 0.2, acceleration=(0.7, -0.4), wheel_angles=(1.0, -2.0))
    # a turning yaw rate, for the friction law's lateral drag
    sample = dataclasses.replace(sample, felt_yaw_rate=np.array([0.4, 0.3, -0.5]))
    h = 1e-6
    for _ in range(4):
        q, f = _perturbed(robot, closure, rng, sample)
        J = closure.jacobian(q, f, sample)
        fd = np.zeros_like(J)
        for j in range(closure.nv):
            dq, df = np.zeros(robot.nv), np.zeros(len(f))
            if j < robot.nv:
                dq[j] = h
            else:
                df[j - robot.nv] = h
            plus = closure.residual(pin.integrate(robot.model, q, dq), f + df, sample)
            minus = closure.residual(pin.integrate(robot.model, q, -dq), f - df, sample)
            fd[:, j] = (plus - minus) / (2 * h)
        err = np.abs(J - fd)
        assert err.max() <= 1e-7 * (1 + np.abs(J).max()), (name, np.unravel_index(err.argmax(),
                                                                                   err.shape))
        assert np.abs(J[11:, :robot.nv]).max() > 0.1  # the equilibrium does depend on q


def test_gravity_part_is_pinocchio_generalized_gravity(robot, rng):
    """With f̂ = 0 and no acceleration the rows are −(gravity wrench, rocker torques): the
    free-flyer rows rotated to the world, g(q) = rnea(q, 0, 0) = −Jᵀ(m g)."""
    closure = SpringClosure(robot, FlatTerrain())
    sample = static_sample()
    W, L = closure.weight, closure.length
    for _ in range(3):
        q, _ = _perturbed(robot, closure, rng, sample)
        phi = closure.residual(q, np.zeros(len(FORCE_NAMES)), sample)[11:]
        g = pin.computeGeneralizedGravity(robot.model, robot.data, q)
        R1 = pin.Quaternion(q[3:7]).toRotationMatrix()
        o = robot.data.oMi[1].translation
        p1 = robot.data.oMf[robot.chassis_frame].translation
        np.testing.assert_allclose(o, p1, atol=1e-15)  # moments about the free-flyer's origin
        np.testing.assert_allclose(phi[:3] * W, -R1 @ g[:3], atol=1e-10)
        np.testing.assert_allclose(phi[3:6] * W * L, -R1 @ g[3:6], atol=1e-10)
        alpha = np.array([q[c.rocker_q] for c in robot.corners])
        springs = -closure.stiffness * (alpha - closure.neutral)
        np.testing.assert_allclose(phi[6:] * W * L - springs,
                                   -np.array([g[c.rocker_v] for c in robot.corners]), atol=1e-10)


def _urdf_masses(q, robot):
    """Every link's mass and world CM from yourdfpy at the Pinocchio configuration q."""
    urdf = yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)
    m = robot.model
    urdf.update_cfg({j: q[m.joints[m.getJointId(j)].idx_q] for j in urdf.actuated_joint_names})
    base = pin.XYZQUATToSE3(q[:7]).homogeneous
    out = []
    for name, link in urdf.link_map.items():
        if link.inertial is None:
            continue
        T = base @ urdf.get_transform(name, "base_link") @ link.inertial.origin
        out.append((link.inertial.mass, T[:3, 3]))
    return out


def test_rest_on_flat_ground_is_todays_geometry(robot, rng):
    """At rest, from a perturbed guess: the rest configuration to 1e-9, Σλ = m·g, and the axle
    loads from the moment balance of the masses about the rear contacts (yourdfpy)."""
    closure = SpringClosure(robot, FlatTerrain())
    q, f = _perturbed(robot, closure, rng, static_sample())
    for c in robot.corners:
        q[c.wheel_q] = rng.normal(0.0, 0.3)  # within π of the rest spin (the rows wrap it)
    eq = closure.solve(static_sample(), guess=(q, f))
    assert eq.iterations >= 3
    q0 = robot.rest_configuration()
    assert np.max(np.abs(pin.difference(robot.model, q0, eq.q))) <= 1e-9
    masses = _urdf_masses(q0, robot)
    M = sum(m for m, _ in masses)
    xg = sum(m * p[0] for m, p in masses) / M
    assert eq.normal.sum() == pytest.approx(M * G0, rel=1e-12)
    b = robot.params.wheelbase / 2  # the contacts at rest lie under the axles, x = ±b
    front = M * G0 * (xg + b) / (2 * b)  # moment about the rear contact line
    assert eq.normal[1] + eq.normal[3] == pytest.approx(front, rel=1e-10)
    assert eq.normal[0] == pytest.approx(eq.normal[2], rel=1e-12)  # left = right
    np.testing.assert_allclose(eq.longitudinal, 0.0, atol=1e-9)
    np.testing.assert_allclose(eq.lateral, 0.0, atol=1e-9)


def test_stiffness_must_be_positive(robot):
    with pytest.raises(ParameterError, match=r"rocker\.spring_stiffness"):
        SpringClosure(robot, FlatTerrain(), stiffness=0.0)


def test_rows_and_unknowns_are_square(robot):
    closure = SpringClosure(robot, FlatTerrain())
    assert len(closure.row_names) == closure.nv == robot.nv + len(FORCE_NAMES) == 21
    assert closure.row_names[-10:] == EQUILIBRIUM_ROWS


def _slope_frame_coordinates(robot, eq, beta):
    """Contact points and the robot's CM (yourdfpy) in the slope's frame: x′ up the slope, z′
    along its normal (a plane z = tan β·x through the origin)."""
    masses = _urdf_masses(eq.q, robot)
    M = sum(m for m, _ in masses)
    G = sum(m * p for m, p in masses) / M
    cb, sb = math.cos(beta), math.sin(beta)
    ex, ez = np.array([cb, 0.0, sb]), np.array([-sb, 0.0, cb])
    urdf_contacts = []
    urdf = yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)
    m = robot.model
    urdf.update_cfg({j: eq.q[m.joints[m.getJointId(j)].idx_q] for j in urdf.actuated_joint_names})
    base = pin.XYZQUATToSE3(eq.q[:7]).homogeneous
    R = robot.wheel_radius
    for wheel in ("wheel_rr", "wheel_fr", "wheel_rl", "wheel_fl"):
        T = base @ urdf.get_transform(wheel, "base_link")
        urdf_contacts.append(T[:3, 3] - R * ez)  # the disc's point along −n (a ⊥ n here)
    A = np.array(urdf_contacts)
    return M, A @ ex, A @ ez, G @ ex, G @ ez


@pytest.mark.parametrize("beta", [math.radians(10.0), math.radians(-8.0)])
def test_uphill_plane_closed_forms(robot, beta):
    """Slope β along the path, at rest (and at constant speed: the same sample): all four wheels
    touch; Σλ = m·g·cos β; the driven wheels carry Σ F = m·g·sin β; the axle loads from the
    moment balance about the rear contact line, λ_f·d = W[cos β (x′_G − x′_r) − sin β·h′_G]."""
    closure = SpringClosure(robot, PlaneTerrain.sloping(beta))
    eq = closure.solve(static_sample(0.4))
    M, xa, za, xg, zg = _slope_frame_coordinates(robot, eq, beta)
    W = M * G0
    np.testing.assert_allclose(za, 0.0, atol=1e-9)  # every wheel touches
    assert np.all(eq.normal > 0.0)
    assert eq.normal.sum() == pytest.approx(W * math.cos(beta), rel=1e-11)
    assert eq.longitudinal[[0, 2]].sum() == pytest.approx(W * math.sin(beta), rel=1e-10)
    assert np.all(eq.longitudinal[[1, 3]] == 0.0)
    np.testing.assert_allclose(eq.lateral, 0.0, atol=1e-8)
    xr, xf = xa[[0, 2]].mean(), xa[[1, 3]].mean()
    front = W * (math.cos(beta) * (xg - xr) - math.sin(beta) * (zg - za.mean())) / (xf - xr)
    assert eq.normal[[1, 3]].sum() == pytest.approx(front, rel=1e-9)
    rest = SpringClosure(robot, FlatTerrain()).solve(static_sample()).normal
    assert (eq.normal[1] - rest[1]) * beta < 0.0  # uphill unloads the front
    # motor torques: R·F on each driven wheel (the contact straight below the axle), none on the
    # free front wheels
    np.testing.assert_allclose(eq.motor_torque[[0, 2]],
                               robot.wheel_radius * eq.longitudinal[[0, 2]], rtol=1e-10)
    assert np.all(eq.motor_torque[[1, 3]] == 0.0)


def _pitch_roll(q):
    R = pin.Quaternion(q[3:7]).toRotationMatrix()
    return math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])), math.atan2(R[2, 1], R[2, 2])


def test_stiff_springs_follow_the_slope(robot):
    """With stiff springs (10⁶ N·m/rad) the chassis lies parallel to the ground: pitch → −β
    (REP-103: nose up is negative pitch), roll → β on a cross slope, to the deflection τ/k."""
    beta = math.radians(10.0)
    eq = SpringClosure(robot, PlaneTerrain.sloping(beta), stiffness=1e6).solve(static_sample())
    theta, psi = _pitch_roll(eq.q)
    assert theta == pytest.approx(-beta, abs=1e-4) and abs(psi) <= 1e-9
    closure = SpringClosure(robot, PlaneTerrain.sloping(0.0, beta), stiffness=1e6)
    eq = closure.solve(static_sample())
    theta, psi = _pitch_roll(eq.q)
    assert psi == pytest.approx(beta, abs=1e-4) and abs(theta) <= 1e-4
    W = closure.weight
    assert eq.normal.sum() == pytest.approx(W * math.cos(beta), rel=1e-11)
    assert eq.lateral.sum() == pytest.approx(W * math.sin(beta), rel=1e-10)
    # zero up to the solve's resolution: gaps to 1e-10 m against springs of 10⁶ N·m/rad
    np.testing.assert_allclose(eq.longitudinal, 0.0, atol=1e-6)
    assert eq.normal[0] + eq.normal[1] > eq.normal[2] + eq.normal[3]  # the low side (right)


def _rest_geometry(robot):
    """Chassis-frame C_i, B_i, the subtree CMs G_i and masses m_i (rocker + wheel) at rest, from
    yourdfpy; corners 6, 7, 8, 9."""
    urdf = yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)
    urdf.update_cfg({j: 0.0 for j in urdf.actuated_joint_names})
    out = []
    for corner in ("rr", "fr", "rl", "fl"):
        C = urdf.get_transform(f"rocker_{corner}", "base_link")[:3, 3]
        B = urdf.get_transform(f"wheel_{corner}", "base_link")[:3, 3]
        parts = []
        for link in (f"rocker_{corner}", f"wheel_{corner}"):
            inertial = urdf.link_map[link].inertial
            T = urdf.get_transform(link, "base_link") @ inertial.origin
            parts.append((inertial.mass, T[:3, 3]))
        m = sum(p[0] for p in parts)
        out.append((C, B, sum(mm * p for mm, p in parts) / m, m))
    return out


def test_default_springs_pitch_on_a_slope(robot):
    """The pitch on an uphill slope β is −β plus the springs' deflection under the load shift,
    derived here to first order in β. Each rocker's spring must hold
    τ_i = −[(A_i − C_i) × f_i + m_i (G_i − C_i) × g′]_y (slope frame, rest geometry;
    f_i = (F_i, 0, λ_i) with the axle loads of the moment balance, F = W sin β/2 on the rear
    wheels). The rocker turns by δα_i = −Δτ_i/(k + ∂τ_i/∂α), where
    ∂τ/∂α = (B − C)·f + m_i (G_i − C_i)·g′ (x–z) is the geometric stiffness of the preloaded arm
    (A moves with B); the axle then rises by δB_z = −δα·(B − C)_x in the chassis frame, and the
    chassis pitches by (δB_z,front − δB_z,rear)/d relative to the ground. What the first order
    leaves out (the axles' fore-aft shift δα·(B − C)_z moving load, O(δα²)) is within 3% of the
    deflection here; the rocker angles agree to 3%."""
    beta = math.radians(10.0)
    closure = SpringClosure(robot, PlaneTerrain.sloping(beta))
    eq = closure.solve(static_sample())
    k, R = closure.stiffness, robot.wheel_radius
    geo = _rest_geometry(robot)
    masses = _urdf_masses(robot.rest_configuration(), robot)
    M = sum(m for m, _ in masses)
    Gc = sum(m * p for m, p in masses) / M - robot.rest_configuration()[:3]  # chassis frame
    W = M * G0

    def loads(b):
        """Spring torques τ_i and their geometric stiffness ∂τ_i/∂α on a slope b."""
        cb, sb = math.cos(b), math.sin(b)
        g = G0 * np.array([-sb, 0.0, -cb])
        xr, xf = geo[0][1][0], geo[1][1][0]
        zc = -robot.params.cm_height  # the ground below the chassis CM, chassis frame
        front = W * (cb * (Gc[0] - xr) - sb * (Gc[2] - zc)) / (xf - xr) / 2
        rear = W * cb / 2 - front
        tau, stiff = [], []
        for i, (C, B, Gi, mi) in enumerate(geo):
            lam, F = (rear, W * sb / 2) if i in (0, 2) else (front, 0.0)
            r, rg, f = B - np.array([0.0, 0.0, R]) - C, Gi - C, np.array([F, 0.0, lam])
            tau.append(-((r[2] * F - r[0] * lam) + mi * (rg[2] * g[0] - rg[0] * g[2])))
            stiff.append((B - C) @ f + mi * (rg @ g))
        return np.array(tau), np.array(stiff)

    tau0, stiff0 = loads(0.0)
    tau1, _ = loads(beta)
    dalpha = -(tau1 - tau0) / (k + stiff0)
    dz = np.array([-da * (B - C)[0] for da, (C, B, _, _) in zip(dalpha, geo, strict=True)])
    d = robot.params.wheelbase
    predicted = -beta + (dz[[1, 3]].mean() - dz[[0, 2]].mean()) / d
    theta, _ = _pitch_roll(eq.q)
    deflection = predicted + beta
    assert abs(deflection) > 5e-3  # the springs do matter
    assert abs(theta - predicted) <= 0.03 * abs(deflection), (theta, predicted)
    alpha = np.array([eq.q[c.rocker_q] for c in robot.corners])
    np.testing.assert_allclose(alpha, dalpha, rtol=0.03)


def test_traction_moves_load_to_the_rear_through_the_contacts(robot):
    """Traction a on flat ground: Σ F = M·a on the driven wheels, and the moment balance about
    the rear contact line gives λ_f·d = W (x_G − x_r) − M·a·h_G (h_G the CM's height above the
    ground, from yourdfpy at the solved q). Forces applied at the chassis instead of the
    contacts would give M·a·(h_G − h_1)-type arms: this catches them."""
    for acc in (1.5, -2.0):
        closure = SpringClosure(robot, FlatTerrain())
        eq = closure.solve(static_sample(acceleration=(acc, 0.0)))
        masses = _urdf_masses(eq.q, robot)
        M = sum(m for m, _ in masses)
        G = sum(m * p for m, p in masses) / M
        assert eq.longitudinal[[0, 2]].sum() == pytest.approx(M * acc, rel=1e-10)
        q = eq.q
        urdf = yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)
        m = robot.model
        urdf.update_cfg({j: q[m.joints[m.getJointId(j)].idx_q] for j in urdf.actuated_joint_names})
        base = pin.XYZQUATToSE3(q[:7]).homogeneous
        x = [(base @ urdf.get_transform(f"wheel_{c}", "base_link"))[0, 3]
             for c in ("rr", "fr", "rl", "fl")]
        xr, xf = (x[0] + x[2]) / 2, (x[1] + x[3]) / 2
        front = (M * G0 * (G[0] - xr) - M * acc * G[2]) / (xf - xr)
        assert eq.normal[[1, 3]].sum() == pytest.approx(front, rel=1e-9)
        rest = SpringClosure(robot, FlatTerrain()).solve(static_sample()).normal
        assert (eq.normal[1] - rest[1]) * acc < 0.0
        theta, _ = _pitch_roll(eq.q)
        assert abs(theta) > 1e-3  # the chassis pitches under traction and braking


class _Plateau(Surface):
    """A plateau of height h for x > x0 + e and y > y0 + e (smooth edges of width e): under the
    front-left wheel only. Flat where the wheels touch, so the hand model below uses planes."""

    def __init__(self, h, x0, y0, e):
        self.h, self.x0, self.y0, self.e = h, x0, y0, e

    def _parts(self, x, y):
        sx = smooth_step((np.asarray(x, dtype=float) - self.x0) / self.e)
        sy = smooth_step((np.asarray(y, dtype=float) - self.y0) / self.e)
        return sx, sy

    def height(self, x, y):
        sx, sy = self._parts(x, y)
        return self.h * sx[0] * sy[0]

    def gradient(self, x, y):
        sx, sy = self._parts(x, y)
        return self.h * np.stack([sx[1] * sy[0] / self.e, sx[0] * sy[1] / self.e], axis=-1)

    def hessian(self, x, y):
        sx, sy = self._parts(x, y)
        e2 = self.e ** 2
        fxx, fxy, fyy = sx[2] * sy[0] / e2, sx[1] * sy[1] / e2, sx[0] * sy[2] / e2
        return self.h * np.stack([np.stack([fxx, fxy], -1), np.stack([fxy, fyy], -1)], -2)

    def third(self, x, y):
        raise NotImplementedError  # statics only


def _hand_equilibrium(robot, heights, k, x=0.0, y=0.0):
    """The spring and contact equilibrium written out with yourdfpy's kinematics: unknowns
    (z, θ, ψ, α₂…α₅, λ₆…λ₉, F₆, F₈ in units of W, κ), the wheels on horizontal planes at ``heights``; rows:
    four gaps (the disc's lowest point on its plane), the robot's force and moment balance, each
    rocker's moment about its pivot axis with the spring −k(α − α⁰). The neutral angles α⁰ from
    the rest on flat ground (zero warp), solved the same way. Returns the solution vector."""
    urdf = yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)
    corners = ("rr", "fr", "rl", "fl")
    R, g = robot.wheel_radius, np.array([0.0, 0.0, -G0])
    links = [(name, link.inertial) for name, link in urdf.link_map.items() if link.inertial]
    M = sum(i.mass for _, i in links)
    W = M * G0

    parent = {j.child: j for j in urdf.joint_map.values()}

    def link_transform(link, cfg):
        # composed here from the URDF's joint origins and axes (yourdfpy's update_cfg skips
        # joint changes below ~1e-10 rad, which stalls fsolve's difference quotients)
        T = np.eye(4)
        while link in parent:
            j = parent[link]
            Tj = j.origin @ np.eye(4)
            if j.type in ("revolute", "continuous"):
                R = np.eye(4)
                R[:3, :3] = pin.exp3(np.asarray(j.axis, dtype=float) * cfg.get(j.name, 0.0))
                Tj = Tj @ R
            T = Tj @ T
            link = j.parent
        return T

    def geometry(z, theta, psi, alpha):
        cfg = {f"rocker_{c}_joint": a for c, a in zip(corners, alpha, strict=True)}
        T0 = np.eye(4)
        T0[:3, :3] = pin.rpy.rpyToMatrix(psi, theta, 0.0)
        T0[:3, 3] = (x, y, z)
        cms = {n: (T0 @ link_transform(n, cfg) @ i.origin)[:3, 3] for n, i in links}
        G = sum(i.mass * cms[n] for n, i in links) / M
        out = []
        for c in corners:
            Tw = T0 @ link_transform(f"wheel_{c}", cfg)
            B, a = Tw[:3, 3], Tw[:3, 1]
            d = np.array([0.0, 0.0, -1.0]) + a[2] * a
            A = B + R * d / np.linalg.norm(d)
            C = (T0 @ link_transform(f"rocker_{c}", cfg))[:3, 3]
            names = (f"rocker_{c}", f"wheel_{c}")
            mi = sum(i.mass for n, i in links if n in names)
            Gi = sum(i.mass * cms[n] for n, i in links if n in names) / mi
            out.append((A, B, C, Gi, mi, a))
        return T0[:3, 3], G, out

    def balance(p1, G, parts, lam, F, kappa):
        moments = []
        total_f, total_m = M * g, M * np.cross(G - p1, g)
        for i, (A, _, C, Gi, mi, a) in enumerate(parts):
            n = np.array([0.0, 0.0, 1.0])
            t = np.cross(a, n)
            t /= np.linalg.norm(t)
            f = lam[i] * n + F[i] * t + kappa * lam[i] * np.cross(n, t)
            total_f = total_f + f
            total_m = total_m + np.cross(A - p1, f)
            moments.append(a @ (np.cross(A - C, f) + mi * np.cross(Gi - C, g)))
        return total_f, total_m, np.array(moments)

    # the neutral angles: at rest, flat ground, level, α = 0, F = κ = 0
    p1, G, parts = geometry(robot.params.cm_height, 0.0, 0.0, np.zeros(4))

    def rest(lam):
        f, m_, _ = balance(p1, G, parts, lam, np.zeros(4), 0.0)
        return [f[2], m_[0], m_[1], lam[0] - lam[1] - lam[2] + lam[3]]

    lam0 = fsolve(rest, np.full(4, W / 4), xtol=1e-14)
    neutral = -balance(p1, G, parts, lam0, np.zeros(4), 0.0)[2] / k

    def rows(u):
        z, theta, psi = u[:3]
        alpha, lam = u[3:7], W * u[7:11]  # forces in units of W (fsolve's scaling)
        F = W * np.array([u[11], 0.0, u[12], 0.0])
        p1, G, parts = geometry(z, theta, psi, alpha)
        gaps = [A[2] - h for (A, *_), h in zip(parts, heights, strict=True)]
        f, m_, mom = balance(p1, G, parts, lam, F, u[13])
        springs = mom - k * (alpha - neutral)
        return np.concatenate([gaps, f / W, m_ / W, springs / W])

    u0 = np.concatenate([[robot.params.cm_height + np.mean(heights), 0.0, 0.0], np.zeros(4),
                         lam0 / W, [0.0, 0.0, 0.0]])
    u, _, ier, msg = fsolve(rows, u0, xtol=1e-12, full_output=True)
    # polished by Levenberg–Marquardt (fsolve's hybrid method can stall near 1e-10)
    fit = least_squares(rows, u, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    u = fit.x
    assert np.max(np.abs(rows(u))) <= 1e-10, (ier, msg, fit.message, np.abs(rows(u)).max())
    u[7:13] *= W
    return u


@pytest.mark.filterwarnings("ignore:The iteration is not making good progress")
def test_one_wheel_on_a_step_against_a_hand_written_equilibrium(robot):
    """The front-left wheel on a 3 cm plateau, at rest: the chassis pose, the rocker angles and
    the normal forces agree with fsolve on the equilibrium written out here."""
    h = 0.03
    plateau = _Plateau(h, 0.08, 0.08, 0.05)
    closure = SpringClosure(robot, SurfaceTerrain(plateau))
    eq = closure.solve(static_sample())
    u = _hand_equilibrium(robot, [0.0, 0.0, 0.0, h], closure.stiffness)
    theta, psi = _pitch_roll(eq.q)
    assert eq.q[2] == pytest.approx(u[0], abs=1e-9)
    assert theta == pytest.approx(u[1], abs=1e-9) and psi == pytest.approx(u[2], abs=1e-9)
    alpha = np.array([eq.q[c.rocker_q] for c in robot.corners])
    np.testing.assert_allclose(alpha, u[3:7], atol=1e-9)
    np.testing.assert_allclose(eq.normal, u[7:11], rtol=1e-8)
    assert abs(alpha[3]) > 0.05 and psi > 1e-3  # the step is taken up by the rocker and a roll


def test_a_slope_too_steep_lifts_the_uphill_wheels(robot):
    """Past the tipping angle (tan β ≈ (a/2)/h_G ≈ 0.235/0.17, β ≈ 54°) the uphill wheels would
    need λ < 0: a LiftOffError naming them."""
    closure = SpringClosure(robot, PlaneTerrain.sloping(0.0, math.radians(58.0)))
    with pytest.raises(LiftOffError, match=r"wheel 8 .*wheel 9|lifts off"):
        closure.solve(static_sample(t=2.5))


def _motion_state(robot, closure, motion, t, rng):
    """A perturbed (q, f̂) near the guess at t, and random rates."""
    sample = motion.sample(t)
    q, f = _perturbed(robot, closure, rng, sample)
    return q, f


@pytest.mark.parametrize("rule", list(RULES))
@pytest.mark.parametrize("name", list(TERRAINS))
def test_phi_t_and_gamma_against_finite_differences(robot, rng, name, rule):
    """Along x(τ) = x ⊕ (ẋτ + ½ẍτ²) at t + τ on case C (felt accelerations and the heading
    turning) and on case D where the filtered yaw rate changes fastest (t = 6.5 and 10.9 s: the
    friction law's lateral forces move in time): dΦ/dτ = Φ_x·ẋ + Φ_t and
    d²Φ/dτ² = Φ_x·ẍ − γ (central differences, h = 1e-4 s: truncation ~h²·Φ⁽⁴⁾/12)."""
    from robotnik_pin.paper.cases import case_motion

    closure = _rule_closure(robot, TERRAINS[name], rule)
    for case, t in (("C", 3.3), ("D", 6.5), ("D", 10.9)):
        _phi_t_and_gamma_case(robot, closure, case_motion(case, robot.params).motion, t, rng,
                              name)


def _phi_t_and_gamma_case(robot, closure, motion, t, rng, name):
    for _ in range(3):
        q, f = _motion_state(robot, closure, motion, t, rng)
        xd, xdd = rng.normal(0, 0.5, closure.nv), rng.normal(0, 0.5, closure.nv)
        nq = robot.nv

        def phi(tau, q=q, f=f, xd=xd, xdd=xdd, nq=nq):
            dx = xd * tau + 0.5 * xdd * tau * tau
            return closure.residual(pin.integrate(robot.model, q, dx[:nq]), f + dx[nq:],
                                    motion.sample(t + tau))

        h = 1e-4
        first = (phi(h) - phi(-h)) / (2 * h)
        second = (phi(h) - 2 * phi(0.0) + phi(-h)) / h**2
        s = motion.sample(t)
        J = closure.jacobian(q, f, s)
        pt = closure.phi_t(q, f, s)
        gamma = closure.gamma(q, f, xd, s)
        e1 = np.abs(J @ xd + pt - first)
        e2 = np.abs(J @ xdd - gamma - second)
        assert e1.max() <= 1e-6 * (1 + np.abs(first).max()), (name, e1.argmax(), e1.max())
        assert e2.max() <= 1e-5 * (1 + np.abs(second).max()), (name, e2.argmax(), e2.max())
        assert np.abs(pt[11:]).max() > 1e-6  # the inertia loads do move in time
