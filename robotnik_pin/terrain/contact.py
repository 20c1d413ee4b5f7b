"""The tyre's contact with a curved surface: the rim point lowest with respect to the surface
(docs/terrain.md, "Next: the tyre's contact on a curved surface").

With ψ(P) = P_z − F(P_x, P_y), a disc of centre B, unit axis a and radius R has the gap
G(B, a) = min ψ(B + R·u) over its rim (u·a = 0, |u| = 1), found by Newton on the rim angle to
R·|Δθ| ≤ 1e-12 m. Its derivatives come from the Lagrangian L = ψ(B + R u) − λ u·a − (μ/2)(u·u − 1):
∂G/∂B = ∇ψ(P*), ∂G/∂a = −λ u* (λ = R ∇ψ·a), and the second derivatives from the sensitivity of
the KKT point (u, λ, μ) to (B, a). Only the surface's Hessian enters.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotnik_pin.exceptions import TerrainError
from robotnik_pin.terrain.planes import DiscContact, Terrain
from robotnik_pin.terrain.surfaces import Surface

__all__ = ["CONTACT_TOL", "SAMPLES", "SurfaceTerrain", "as_terrain", "surface_contact_rates",
           "surface_disc_contact"]

#: The contact point is iterated until R·|Δθ| ≤ this (m).
CONTACT_TOL = 1e-12
#: Rim points sampled on the lower half of the rim to start Newton at the lowest (every 5.6°).
SAMPLES = 33


def _psi_derivatives(surface: Surface, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ψ (k,), ∇ψ (k, 3) and ∇²ψ (k, 3, 3) at the points P (k, 3)."""
    F, g, H = surface.derivatives(P[:, 0], P[:, 1])
    return (P[:, 2] - F, *_psi_gradient_hessian(g, H))


def _psi_gradient_hessian(g: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """∇ψ (k, 3) and ∇²ψ (k, 3, 3) from the surface's ∇F (k, 2) and ∇²F (k, 2, 2)."""
    grad = np.empty((g.shape[0], 3))
    grad[:, :2], grad[:, 2] = -g, 1.0
    hess = np.zeros((g.shape[0], 3, 3))
    hess[:, :2, :2] = -H
    return grad, hess


def _frame(axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors e₁, e₂ (k, 3) with (e₁, e₂, a) right-handed and orthonormal; e₁ is the
    direction of −z projected on the disc's plane (the lowest rim point of a level disc)."""
    down = np.array([0.0, 0.0, -1.0])
    e1 = down - (axes @ down)[:, None] * axes
    norm = np.linalg.norm(e1, axis=1)
    if not np.all(norm > 1e-9):
        raise TerrainError("a wheel's axis is vertical: its rim has no lowest point")
    e1 /= norm[:, None]
    return e1, np.cross(axes, e1)


def _check_rims(surface: Surface, P: np.ndarray, k: int, what: str,
                labels: tuple[str, ...] | None) -> None:
    """TerrainError naming the disc (``labels[i]``, e.g. "wheel 9") whose point of P (k·n, 3)
    left the surface's bounds."""
    try:
        surface.check_inside(P[:, 0], P[:, 1], what=what)
    except TerrainError as exc:
        if labels is None:
            raise
        x0, x1, y0, y1 = surface.bounds or (-np.inf, np.inf, -np.inf, np.inf)
        out = ~((P[:, 0] >= x0) & (P[:, 0] <= x1) & (P[:, 1] >= y0) & (P[:, 1] <= y1))
        disc = int(np.argmax(out)) // (P.shape[0] // k)
        raise TerrainError(f"{labels[disc]}: {exc.detail}", key=exc.key,
                           source=exc.source) from None


def surface_disc_contact(surface: Surface, centers: np.ndarray, axes: np.ndarray,
                         radius: float, *, max_iterations: int = 30,
                         labels: tuple[str, ...] | None = None,
                         start: np.ndarray | None = None) -> DiscContact:
    """Contact geometry of discs (centres (k, 3), unit axes (k, 3), radius R) on ``surface``.

    Returns a :class:`~robotnik_pin.terrain.planes.DiscContact`: the gap G (the vertical
    separation ψ of the lowest rim point, m), the contact point A = B + R u* on the tyre, the
    surface's normal under it, and ∂G/∂B, ∂G/∂a, ∂²G/∂B², ∂²G/∂B∂a, ∂²G/∂a².

    Args:
        labels: The discs' names for the errors (e.g. "wheel 6").
        start: (k,) rim angles of a nearby solution (the previous configuration's
            ``DiscContact.angles``): Newton starts there where it lies within one sample
            spacing of the lowest sample, else from the lowest sample (the scan still guards
            against a jump to another local minimum).

    Raises:
        TerrainError: a rim point left the surface's bounds (naming the disc), an axis is
            vertical, or the rim angle did not converge (the surface curves more sharply than
            the tyre).
    """
    B = np.asarray(centers, dtype=float)
    a = np.asarray(axes, dtype=float)
    a = a / np.linalg.norm(a, axis=1)[:, None]  # G depends on the axis' direction only
    k, R = B.shape[0], float(radius)
    e1, e2 = _frame(a)
    # the start: the lowest of SAMPLES points on the lower half of the rim (a bump under part of
    # the rim makes several local minima; Newton then refines the lowest one)
    grid = np.linspace(-0.5 * np.pi, 0.5 * np.pi, SAMPLES)
    Ps = (B[:, None] + R * (np.cos(grid)[None, :, None] * e1[:, None]
                            + np.sin(grid)[None, :, None] * e2[:, None])).reshape(-1, 3)
    _check_rims(surface, Ps, k, "a tyre's rim point", labels)
    psi0 = (Ps[:, 2] - surface.height(Ps[:, 0], Ps[:, 1])).reshape(k, SAMPLES)
    theta = grid[np.argmin(psi0, axis=1)]
    if start is not None and start.shape == theta.shape:
        near = np.abs(start - theta) <= grid[1] - grid[0]
        theta = np.where(near, start, theta)
    for _ in range(max_iterations):
        c, s = np.cos(theta), np.sin(theta)
        u = c[:, None] * e1 + s[:, None] * e2
        t = -s[:, None] * e1 + c[:, None] * e2  # du/dθ
        P = B + R * u
        _check_rims(surface, P, k, "a tyre's rim point", labels)
        _, grad, hess = _psi_derivatives(surface, P)
        d1 = R * np.einsum("ki,ki->k", grad, t)  # f'(θ)
        d2 = (R * R * np.einsum("ki,kij,kj->k", t, hess, t)
              - R * np.einsum("ki,ki->k", grad, u))  # f''(θ)
        if not np.all(d2 > 0.0):
            raise TerrainError("the rim's lowest point is not a minimum: the surface curves "
                               "more sharply than the tyre")
        step = -d1 / d2
        theta = theta + step
        if np.all(R * np.abs(step) <= CONTACT_TOL):
            break
    else:
        raise TerrainError(f"the tyre's contact point did not converge in {max_iterations} "
                           f"iterations")
    c, s = np.cos(theta), np.sin(theta)
    u = c[:, None] * e1 + s[:, None] * e2
    P = B + R * u
    _check_rims(surface, P, k, "a tyre's contact point", labels)
    F, gF, HF = surface.derivatives(P[:, 0], P[:, 1])
    psi = P[:, 2] - F
    grad, hess = _psi_gradient_hessian(gF, HF)
    # KKT sensitivity: K·dy/dx = −r_x, y = (u, λ, μ), x = (B, a); λ, μ the multipliers of u·a = 0
    # and (u·u − 1)/2
    K, rx, lam, _ = _kkt(grad, hess, u, a, R)
    eye = np.eye(3)[None]
    dy = -np.linalg.solve(K, rx)  # (k, 5, 6)
    # ∇²G = ∂(∇ₓL)/∂x + ∂(∇ₓL)/∂y · dy/dx, ∇ₓL = (∇ψ(P), −λ u)
    Lxy = np.zeros((k, 6, 5))
    Lxy[:, :3, :3] = R * hess
    Lxy[:, 3:, :3] = -lam[:, None, None] * eye
    Lxy[:, 3:, 3] = -u
    G2 = Lxy @ dy
    G2[:, :3, :3] += hess
    normal = grad / np.linalg.norm(grad, axis=1)[:, None]  # (−F_x, −F_y, 1)/|…|
    return DiscContact(gap=psi, point=P, normal=normal, g_B=grad,
                       g_a=-lam[:, None] * u, g_BB=G2[:, :3, :3], g_Ba=G2[:, :3, 3:],
                       g_aa=G2[:, 3:, 3:], radius=R, axis=a, centre=B.copy(),
                       u_x=dy[:, :3, :], angles=theta, surface_gradient=gF,
                       surface_hessian=HF)


def _kkt(grad: np.ndarray, hess: np.ndarray, u: np.ndarray, a: np.ndarray,
         R: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The KKT matrix K (k, 5, 5), r_x (k, 5, 6) and the multipliers λ, μ at a contact."""
    k = u.shape[0]
    lam = R * np.einsum("ki,ki->k", grad, a)
    mu = R * np.einsum("ki,ki->k", grad, u)
    eye = np.eye(3)[None]
    K = np.zeros((k, 5, 5))
    K[:, :3, :3] = R * R * hess - mu[:, None, None] * eye
    K[:, :3, 3], K[:, :3, 4] = -a, -u
    K[:, 3, :3], K[:, 4, :3] = -a, -u
    rx = np.zeros((k, 5, 6))
    rx[:, :3, :3] = R * hess
    rx[:, :3, 3:] = -lam[:, None, None] * eye
    rx[:, 3, 3:] = -u
    return K, rx, lam, mu


def surface_contact_rates(surface: Surface, contact: DiscContact, Bd: np.ndarray,
                          Bdd: np.ndarray, ad: np.ndarray,
                          add: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ȧ and Ä (k, 3) of the contact points A = B + R u* of :func:`surface_disc_contact` for the
    discs' motion (Ḃ, B̈, ȧ, ä).

    The KKT residual r(y, x) = 0 (y = (u, λ, μ), x = (B, a)) holds along the motion, so
    K ẏ = −r_x ẋ and K ÿ = −(r_x ẍ + Q), with the second-order terms
    Q = (R ∇³ψ[Ṗ, Ṗ] − 2λ̇ ȧ − 2μ̇ u̇, −2 u̇·ȧ, −u̇·u̇), Ṗ = Ḃ + R u̇; then Ȧ = Ḃ + R u̇ and
    Ä = B̈ + R ü. ∇³ψ holds the surface's third derivatives (docs/terrain.md).
    """
    if contact.centre is None:
        raise TerrainError("the contact has no disc centres (not from surface_disc_contact)")
    R, a = contact.radius, contact.axis
    P = contact.point
    u = (P - contact.centre) / R
    if contact.surface_hessian is not None and contact.surface_gradient is not None:
        grad, hess = _psi_gradient_hessian(contact.surface_gradient, contact.surface_hessian)
    else:
        _, grad, hess = _psi_derivatives(surface, P)
    K, rx, _, _ = _kkt(grad, hess, u, a, R)
    xd = np.concatenate([Bd, ad], axis=1)
    xdd = np.concatenate([Bdd, add], axis=1)
    yd = -np.linalg.solve(K, np.einsum("kij,kj->ki", rx, xd)[..., None])[..., 0]
    ud, lamd, mud = yd[:, :3], yd[:, 3], yd[:, 4]
    Pd = Bd + R * ud
    T = surface.third(P[:, 0], P[:, 1])  # F_xxx, F_xxy, F_xyy, F_yyy
    vx, vy = Pd[:, 0], Pd[:, 1]
    t3 = np.zeros_like(Pd)  # ∇³ψ[Ṗ, Ṗ] = −∇³F[Ṗ, Ṗ] in x and y
    t3[:, 0] = -(T[:, 0] * vx * vx + 2.0 * T[:, 1] * vx * vy + T[:, 2] * vy * vy)
    t3[:, 1] = -(T[:, 1] * vx * vx + 2.0 * T[:, 2] * vx * vy + T[:, 3] * vy * vy)
    Q = np.zeros((P.shape[0], 5))
    Q[:, :3] = R * t3 - 2.0 * lamd[:, None] * ad - 2.0 * mud[:, None] * ud
    Q[:, 3] = -2.0 * np.einsum("ki,ki->k", ud, ad)
    Q[:, 4] = -np.einsum("ki,ki->k", ud, ud)
    ydd = -np.linalg.solve(K, (np.einsum("kij,kj->ki", rx, xdd) + Q)[..., None])[..., 0]
    return Bd + R * ud, Bdd + R * ydd[:, :3]


class SurfaceTerrain(Terrain):
    """A curved :class:`~robotnik_pin.terrain.surfaces.Surface` as a :class:`Terrain`: the same
    surface for the contact rows and for every view, with the iterated contact
    (:func:`surface_disc_contact`, :func:`surface_contact_rates`).

    Args:
        surface: The surface.
    """

    def __init__(self, surface: Surface) -> None:
        self.surface = surface
        self.bounds = surface.bounds
        self.paper_surface = surface.paper_surface

    def height(self, x: Any, y: Any) -> np.ndarray:
        return self.surface.height(x, y)

    def gradient(self, x: Any, y: Any) -> np.ndarray:
        return self.surface.gradient(x, y)

    def hessian(self, x: Any, y: Any) -> np.ndarray:
        return self.surface.hessian(x, y)

    def third(self, x: Any, y: Any) -> np.ndarray:
        return self.surface.third(x, y)

    def derivatives(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.surface.derivatives(x, y)

    def normal(self, x: Any, y: Any) -> np.ndarray:
        return self.surface.normal(x, y)

    def check_inside(self, x: Any, y: Any, *, what: str = "a point") -> None:
        self.surface.check_inside(x, y, what=what)

    def disc_contact(self, centers: np.ndarray, axes: np.ndarray, radius: float, *,
                     labels: tuple[str, ...] | None = None,
                     start: np.ndarray | None = None) -> DiscContact:
        """:func:`surface_disc_contact` on the surface (``labels`` name the discs in errors;
        ``start``: the rim angles of a nearby solution)."""
        return surface_disc_contact(self.surface, centers, axes, radius, labels=labels,
                                    start=start)

    def contact_point_rates(self, contact: DiscContact, Bd: np.ndarray, Bdd: np.ndarray,
                            ad: np.ndarray, add: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`surface_contact_rates` on the surface."""
        return surface_contact_rates(self.surface, contact, Bd, Bdd, ad, add)


def as_terrain(surface: Surface) -> Terrain:
    """A surface as a :class:`Terrain`: planes keep their closed-form contact, any other
    surface gets the iterated one (:class:`SurfaceTerrain`)."""
    return surface if isinstance(surface, Terrain) else SurfaceTerrain(surface)
