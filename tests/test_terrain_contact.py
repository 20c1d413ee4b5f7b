"""The tyre's contact on curved surfaces (issue 10 §2's geometry): the lowest rim point against
brute force, the gap on a plane against the closed form, and every derivative against central
differences.

Independent truth: 2·10⁴ rim points per wheel (the lowest of them brackets the contact), the
plane's closed-form contact (terrain.planes), and finite differences of the gap and of its first
derivatives.
"""

from __future__ import annotations

import numpy as np
import pytest

from robotnik_pin.exceptions import TerrainError
from robotnik_pin.terrain.contact import SurfaceTerrain, surface_disc_contact
from robotnik_pin.terrain.planes import PlaneTerrain
from robotnik_pin.terrain.surfaces import CosineBump, Heightmap, Ramp, Waves

R = 0.11
SURFACES = {
    "bump": CosineBump(0.05, 0.6, 0.0, y_min=-0.2, edge=0.1),
    "waves": Waves(0.02, 0.8, 0.01, 1.3, phase_x=0.3, phase_y=-1.1),
    "ramp": Ramp(0.08, 0.1, 0.4, 0.2),
}


def _poses(surface, k=40, seed=0):
    """k wheels over the surface: centres about R above it (±1 cm), axes tilted about y."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-0.1, -0.4], [0.7, 0.4], (k, 2))
    axes = np.column_stack([rng.normal(0, 0.2, k), np.ones(k), rng.normal(0, 0.2, k)])
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    B = np.column_stack([xy, surface.height(xy[:, 0], xy[:, 1]) + R
                         + rng.uniform(-0.01, 0.01, k)])
    return B, axes


@pytest.mark.parametrize("name", list(SURFACES))
def test_contact_against_brute_force(name):
    """The gap is the lowest vertical separation ψ = z − F(x, y) of 2·10⁴ rim points to within
    their spacing's error (R(Δθ)²/2 times the rim's curvature in ψ, ≤ 1e-8 m), never above it,
    and the contact point is within a spacing (R·2π/2·10⁴ = 3.5e-5 m) of the best rim point."""
    surf = SURFACES[name]
    B, axes = _poses(surf)
    got = surface_disc_contact(surf, B, axes, R)
    theta = np.linspace(0.0, 2.0 * np.pi, 20000, endpoint=False)
    for i in range(B.shape[0]):
        a = axes[i]
        e1 = np.array([0.0, 0.0, -1.0]) + a[2] * a  # any orthonormal frame of the rim's plane
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        P = B[i] + R * (np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2)
        psi = P[:, 2] - surf.height(P[:, 0], P[:, 1])
        j = int(np.argmin(psi))
        assert got.gap[i] <= psi[j] + 1e-15
        assert psi[j] - got.gap[i] <= 1e-8
        assert np.linalg.norm(P[j] - got.point[i]) <= R * 2 * np.pi / theta.size
    np.testing.assert_allclose(got.normal, surf.normal(got.point[:, 0], got.point[:, 1]),
                               atol=1e-15)


def test_on_a_plane_the_closed_form():
    """On a sloping plane the iterated contact is the closed form's point, and its gap the
    closed form's normal gap divided by n_z (the vertical separation), to 1e-14."""
    plane = PlaneTerrain.sloping(0.2, -0.1, 0.05)
    B, axes = _poses(plane)
    it = surface_disc_contact(plane, B, axes, R)
    closed = plane.disc_contact(B, axes, R)
    np.testing.assert_allclose(it.point, closed.point, rtol=0, atol=1e-14)
    np.testing.assert_allclose(it.gap, closed.gap / plane.n[2], rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", list(SURFACES))
def test_derivatives_against_differences(name):
    """∂G/∂B, ∂G/∂a against central differences of the gap (step 1e-6), to 1e-9; the second
    derivatives against central differences of the first, to 1e-7 (the bump's edge curves the
    most). G depends on the axis' direction only (the axes are normalised), so a perturbed axis
    a′ gives the gradient ∂G/∂a/|a′|."""
    surf = SURFACES[name]
    B, axes = _poses(surf, k=25, seed=3)
    c = surface_disc_contact(surf, B, axes, R)
    h = 1e-6
    eye = np.eye(3)

    def gap(Bv, av):
        return surface_disc_contact(surf, Bv, av, R).gap

    fdB = np.stack([(gap(B + h * eye[d], axes) - gap(B - h * eye[d], axes)) / (2 * h)
                    for d in range(3)], axis=1)
    fda = np.stack([(gap(B, axes + h * eye[d]) - gap(B, axes - h * eye[d])) / (2 * h)
                    for d in range(3)], axis=1)
    np.testing.assert_allclose(c.g_B, fdB, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.g_a, fda, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ki,ki->k", c.g_a, axes), 0.0, atol=1e-15)

    def first(Bv, av):
        d = surface_disc_contact(surf, Bv, av, R)
        return np.concatenate([d.g_B, d.g_a / np.linalg.norm(av, axis=1)[:, None]], axis=1)

    H = np.zeros((B.shape[0], 6, 6))
    H[:, :3, :3], H[:, :3, 3:] = c.g_BB, c.g_Ba
    H[:, 3:, :3], H[:, 3:, 3:] = np.transpose(c.g_Ba, (0, 2, 1)), c.g_aa
    fd = np.zeros_like(H)
    for d in range(6):
        e = h * np.eye(6)[d]
        fd[:, :, d] = (first(B + e[:3], axes + e[3:]) - first(B - e[:3], axes - e[3:])) / (2 * h)
    np.testing.assert_allclose(H, fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(H, np.transpose(H, (0, 2, 1)), atol=1e-14)


def test_contact_errors():
    """A rim leaving a heightmap, and a vertical axis, are TerrainErrors saying so."""
    x = np.linspace(0.0, 1.0, 11)
    hm = Heightmap(np.zeros((x.size, x.size)), 0.0, 1.0, 0.0, 1.0)
    with pytest.raises(TerrainError, match=r"a tyre's rim point at .* is outside the terrain"):
        surface_disc_contact(hm, np.array([[0.05, 0.5, R]]), np.array([[0.0, 1.0, 0.0]]), R)
    with pytest.raises(TerrainError, match="axis is vertical"):
        surface_disc_contact(SURFACES["waves"], np.array([[0.0, 0.0, 0.2]]),
                             np.array([[0.0, 0.0, 1.0]]), R)


@pytest.mark.parametrize("name", list(SURFACES))
def test_contact_point_rates_against_finite_differences(name):
    """Ȧ and Ä of the contact point along B(τ) = B + Ḃτ + ½B̈τ², a(τ) = a + ȧτ + ½äτ²: central
    differences of the iterated contact points, Richardson-extrapolated from h = 1e-3 s and h/2
    (truncation O(h⁴): the plain differences' errors, ~h²·A⁽³⁾/6, fall by 4 per halving; with
    the extrapolation they are ≤ 1e-8 m/s and ≤ 1e-6 m/s² here)."""
    surf = SURFACES[name]
    B, axes = _poses(surf, k=12, seed=3)
    rng = np.random.default_rng(4)
    Bd, Bdd = rng.normal(0, 0.5, B.shape), rng.normal(0, 0.5, B.shape)
    w, wd = rng.normal(0, 0.5, B.shape), rng.normal(0, 0.5, B.shape)
    # a rigid rotation of the axis: ȧ = ω × a, ä = ω̇ × a + ω × ȧ (the gap sees the direction only)
    ad = np.cross(w, axes)
    add = np.cross(wd, axes) + np.cross(w, ad)

    def point(tau):
        a = axes + ad * tau + 0.5 * add * tau * tau
        return surface_disc_contact(surf, B + Bd * tau + 0.5 * Bdd * tau * tau, a, R).point

    def differences(h):
        p, m, z = point(h), point(-h), point(0.0)
        return (p - m) / (2 * h), (p - 2 * z + m) / h**2

    terrain = SurfaceTerrain(surf)
    got_d, got_dd = terrain.contact_point_rates(terrain.disc_contact(B, axes, R), Bd, Bdd, ad, add)
    (d1, dd1), (d2, dd2) = differences(1e-3), differences(5e-4)
    assert np.max(np.abs(got_d - (4 * d2 - d1) / 3)) <= 1e-8
    assert np.max(np.abs(got_dd - (4 * dd2 - dd1) / 3)) <= 1e-6
    assert np.max(np.abs(dd1)) > 0.5  # the contact point does accelerate
    # on a plane, the same call against the plane's closed form
    plane = PlaneTerrain((0.1, -0.2, 1.0), (0.0, 0.0, 0.05))
    sp = SurfaceTerrain(plane)  # the iterated contact on the plane
    Bp = B.copy()
    Bp[:, 2] = plane.height(B[:, 0], B[:, 1]) + R + 0.01
    want = plane.contact_point_rates(plane.disc_contact(Bp, axes, R), Bd, Bdd, ad, add)
    got = sp.contact_point_rates(sp.disc_contact(Bp, axes, R), Bd, Bdd, ad, add)
    np.testing.assert_allclose(got[0], want[0], atol=1e-12)
    np.testing.assert_allclose(got[1], want[1], atol=1e-11)


def _robot_over(robot, surface, rng):
    """A configuration of the robot with its chassis over the bump (joints perturbed)."""
    import pinocchio as pin

    q = robot.rest_configuration()
    q[:3] = (0.25 + rng.uniform(-0.05, 0.05), 0.0 + rng.uniform(-0.05, 0.05),
             robot.params.cm_height + 0.02)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.normal(0, 0.05, 3))).coeffs()
    for c in robot.corners:
        q[c.rocker_q] = rng.uniform(-0.3, 0.3)
        q[c.wheel_q] = rng.uniform(-20, 20)
    return q


def test_contact_rows_on_a_curved_surface_against_finite_differences(robot):
    """ContactConstraint on the bump: Φ_q against central differences with pin.integrate, and γ
    against d²Φ/dτ² along q(τ) = q ⊕ (vτ + ½aτ²) (Φ_q·a − γ = d²Φ/dτ²)."""
    import pinocchio as pin

    from robotnik_pin.core.constraints import ConstraintSet, ContactConstraint
    from robotnik_pin.core.kinematics import Kinematics
    from robotnik_pin.paper.cases import case_motion

    rng = np.random.default_rng(11)
    bump = CosineBump(0.05, 0.6, 0.0, y_min=0.0, edge=0.1)  # under the left wheels
    cs = ConstraintSet([ContactConstraint(robot, SurfaceTerrain(bump))])
    sample = case_motion("A", robot.params).motion.sample(0.0)
    kin = Kinematics(robot)
    for _ in range(6):
        q = _robot_over(robot, bump, rng)
        J = cs.jacobian(kin.update(q), sample)
        h = 1e-6
        fd = np.zeros_like(J)
        for j in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[j] = h
            fd[:, j] = (cs.residual(kin.update(pin.integrate(robot.model, q, dq)), sample)
                        - cs.residual(kin.update(pin.integrate(robot.model, q, -dq)), sample)
                        ) / (2 * h)
        assert np.max(np.abs(J - fd)) <= 1e-8, np.max(np.abs(J - fd))
        v, a = rng.normal(0, 0.5, robot.nv), rng.normal(0, 0.5, robot.nv)

        def phi(tau, q=q, v=v, a=a):
            qt = pin.integrate(robot.model, q, v * tau + 0.5 * a * tau * tau)
            return cs.residual(kin.update(qt), sample)

        hh = 1e-4
        second = (phi(hh) - 2 * phi(0.0) + phi(-hh)) / hh**2
        kin.update(q)
        J = cs.jacobian(kin, sample)
        kin.update_velocity(v)
        gamma = cs.gamma(kin, sample)
        assert np.max(np.abs(J @ a - gamma - second)) <= 1e-5 * (1 + np.max(np.abs(second)))
        assert np.max(np.abs(second)) > 1e-3  # the rows do curve
