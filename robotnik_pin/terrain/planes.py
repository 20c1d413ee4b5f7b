"""Terrain surfaces and the contact of a thin disc (the tyre) with them.

A tyre is modelled as a thin disc of radius R, centre B (the wheel axle point), axis a (unit). Its
contact point is the disc's lowest point with respect to the surface. For a plane with unit normal n
and offset d (points x with n·x = d):

    s = n·a,  c = √(1 − s²),  u = (n − s·a)/c          (unit, in the wheel plane, towards n)
    gap(B, a) = n·B − d − R·c                            (signed distance of the lowest point)
    A = B − R·u                                          (contact point on the tyre)

with partial derivatives ∂gap/∂B = n, ∂gap/∂a = (R·s/c)·n and ∂²gap/∂a² = (R/c³)·n·nᵀ.

:class:`Terrain` is the interface: a :class:`~robotnik_pin.terrain.surfaces.Surface` (height,
gradient, Hessian, normal) with the disc contact. A plane implements it here, in closed form; the
curved surfaces of :mod:`robotnik_pin.terrain.surfaces` get their iterated contact with issue 10 §2.
"""

from __future__ import annotations

import dataclasses
import math
from abc import abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from robotnik_pin.exceptions import InputError, TerrainError
from robotnik_pin.terrain.surfaces import Surface
from robotnik_pin.util.validation import REAL_TYPES, check_number

__all__ = ["DiscContact", "FlatTerrain", "PlaneTerrain", "Terrain"]


@dataclass(frozen=True)
class DiscContact:
    """Contact geometry of k discs sharing a radius, with the derivatives a solver needs.

    Attributes:
        gap: (k,) signed distance of each disc's lowest point from the surface (m).
        point: (k, 3) contact points A on the tyres (world, m).
        normal: (k, 3) surface normals at the contact points.
        g_B: (k, 3) ∂gap/∂B.
        g_a: (k, 3) ∂gap/∂a.
        g_BB: (k, 3, 3) ∂²gap/∂B².
        g_Ba: (k, 3, 3) ∂²gap/∂B∂a.
        g_aa: (k, 3, 3) ∂²gap/∂a².
        radius: Disc radius R (m).
        axis: (k, 3) disc axes a.
        linear_in_centre: ``g_BB`` and ``g_Ba`` are zero (a plane: the gap is linear in B), so
            :meth:`second_order` skips their terms.
        centre: (k, 3) disc centres B, where the contact point's rates need them (curved
            surfaces), else None.
        u_x: (k, 3, 6) ∂u*/∂(B, a) of the contact direction u* = (A − B)/R on a curved surface
            (the KKT sensitivity), else None (a plane: closed form in :meth:`point_derivatives`).
        angles: (k,) the contact's rim angles on a curved surface (a warm start for a nearby
            configuration), else None.
        surface_gradient, surface_hessian: (k, 2) and (k, 2, 2) ∇F and ∇²F of the surface
            under the contact points on a curved surface (what the contact found them with),
            else None.
    """

    gap: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    g_B: np.ndarray
    g_a: np.ndarray
    g_BB: np.ndarray
    g_Ba: np.ndarray
    g_aa: np.ndarray
    radius: float
    axis: np.ndarray
    linear_in_centre: bool = False
    centre: np.ndarray | None = None
    u_x: np.ndarray | None = None
    angles: np.ndarray | None = None
    surface_gradient: np.ndarray | None = None
    surface_hessian: np.ndarray | None = None

    def take(self, rows: np.ndarray) -> DiscContact:
        """The contacts of the discs ``rows`` (an index array), in that order."""
        fields: dict[str, Any] = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return DiscContact(**{name: value[rows] if isinstance(value, np.ndarray) else value
                              for name, value in fields.items()})

    @staticmethod
    def join(parts: list[DiscContact]) -> DiscContact:
        """The contacts of several sets of discs (sharing a radius and a kind), one after the
        other."""
        first = parts[0]
        if len(parts) == 1:
            return first
        fields: dict[str, Any] = {
            f.name: (np.concatenate([getattr(p, f.name) for p in parts])
                     if isinstance(getattr(first, f.name), np.ndarray) else getattr(first, f.name))
            for f in dataclasses.fields(first)}
        return DiscContact(**fields)

    def point_derivatives(self) -> tuple[np.ndarray, np.ndarray]:
        """∂A/∂B and ∂A/∂a (k, 3, 3) of the contact points: how the contact point moves, sliding
        round the rim, when the disc moves (docs/suspension.md, "Newton, derivatives").

        On a plane A = B − R u, u = (n − s a)/c (s = n·a, c = √(1 − s²)), so ∂A/∂B = I and
        ∂A/∂a = −R ∂u/∂a = R[(s I + a nᵀ)/c − s u nᵀ/c²]; on a curved surface A = B + R u* and
        ∂u*/∂(B, a) is the KKT sensitivity of the lowest rim point (``u_x``).
        """
        k, R = self.point.shape[0], self.radius
        eye = np.broadcast_to(np.eye(3), (k, 3, 3))
        if self.u_x is not None:
            return eye + R * self.u_x[:, :, :3], R * self.u_x[:, :, 3:]
        n, a = self.normal, self.axis
        s = np.einsum("ki,ki->k", n, a)
        c = np.sqrt(1.0 - s * s)
        u = (n - s[:, None] * a) / c[:, None]
        du = (-(s[:, None, None] * eye + a[:, :, None] * n[:, None, :]) / c[:, None, None]
              + s[:, None, None] * u[:, :, None] * n[:, None, :] / (c * c)[:, None, None])
        return eye.copy(), -R * du

    def second_order(self, Bd: np.ndarray, ad: np.ndarray) -> np.ndarray:
        """Quadratic velocity term of the gap's second derivative, (k,).

        d²gap/dt² = g_B·B̈ + g_a·ä + Ḃᵀg_BB·Ḃ + 2·Ḃᵀg_Ba·ȧ + ȧᵀg_aa·ȧ; this returns the last three
        (only the last when ``linear_in_centre``: the others are exact zeros there).
        """
        if self.linear_in_centre:
            return np.einsum("ki,kij,kj->k", ad, self.g_aa, ad)
        return (np.einsum("ki,kij,kj->k", Bd, self.g_BB, Bd)
                + 2.0 * np.einsum("ki,kij,kj->k", Bd, self.g_Ba, ad)
                + np.einsum("ki,kij,kj->k", ad, self.g_aa, ad))


class Terrain(Surface):
    """A ground surface z = F(x, y) (:class:`~robotnik_pin.terrain.surfaces.Surface`: height,
    gradient, Hessian, normal) with the disc contact on it."""

    @abstractmethod
    def disc_contact(self, centers: np.ndarray, axes: np.ndarray, radius: float, *,
                     labels: tuple[str, ...] | None = None,
                     start: np.ndarray | None = None) -> DiscContact:
        """Contact geometry of discs with centres (k, 3), unit axes (k, 3) and a common radius
        (``labels``: the discs' names in errors, e.g. a wheel off a bounded terrain; ``start``:
        a nearby solution's ``angles``, for an iterated contact)."""

    @abstractmethod
    def contact_point_rates(
        self, contact: DiscContact, Bd: np.ndarray, Bdd: np.ndarray, ad: np.ndarray,
        add: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Time derivatives (Ȧ, Ä), each (k, 3), of the contact points on the tyres."""


def _terrain_error(key: str) -> Callable[[str], TerrainError]:
    """The error factory of ``check_number`` for a terrain key."""
    return lambda m: TerrainError(m, key=key)


class PlaneTerrain(Terrain):
    """A plane, horizontal or sloping: points x with n·x = d (the paper's surface a).

    Args:
        normal: Upward normal (3,), normalised here; its z component must be positive.
        point: Any point of the plane (3,), m.
    """

    def __init__(self, normal: ArrayLike = (0.0, 0.0, 1.0),
                 point: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        n = np.asarray(normal, dtype=float)
        p0 = np.asarray(point, dtype=float)
        if n.shape != (3,) or p0.shape != (3,) or not (np.all(np.isfinite(n))
                                                       and np.all(np.isfinite(p0))):
            raise InputError("normal and point must be finite 3-vectors", name="terrain")
        norm = np.linalg.norm(n)
        if norm == 0.0 or n[2] / norm <= 1e-6:
            raise InputError(f"normal must point upwards, got {n}", name="terrain.normal")
        self.n = n / norm
        self.d = float(self.n @ p0)
        self._nn = np.outer(self.n, self.n)  # n·nᵀ, of every disc's ∂²gap/∂a²
        self.paper_surface = "a"

    @classmethod
    def sloping(cls, slope: float = 0.0, cross_slope: float = 0.0,
                height: float = 0.0) -> PlaneTerrain:
        """The plane z = height + tan(slope)·x + tan(cross_slope)·y: ``slope`` (rad) rises along
        +x (uphill for a path along +x), ``cross_slope`` (rad) rises along +y (to the left);
        each below 60° in magnitude (docs/terrain.md, "Planes")."""
        limit = math.radians(60.0)
        values = []
        for key, v in (("slope", slope), ("cross_slope", cross_slope)):
            x = check_number(v, _terrain_error(key), types=REAL_TYPES)
            if not abs(x) < limit:
                raise TerrainError(f"must be below 60° = {limit:.6g} rad in magnitude, got {x:g}",
                                   key=key)
            values.append(x)
        h = check_number(height, lambda m: TerrainError(m, key="height"), types=REAL_TYPES)
        tx, ty = math.tan(values[0]), math.tan(values[1])
        return cls((-tx, -ty, 1.0), (0.0, 0.0, h))

    def height(self, x: Any, y: Any) -> np.ndarray:
        """z of the plane at (x, y)."""
        return (self.d - self.n[0] * np.asarray(x) - self.n[1] * np.asarray(y)) / self.n[2]

    def gradient(self, x: Any, y: Any) -> np.ndarray:
        """(−n_x/n_z, −n_y/n_z), constant, broadcast to the shape of (x, y)."""
        shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
        g = np.array([-self.n[0] / self.n[2], -self.n[1] / self.n[2]])
        return np.broadcast_to(g, (*shape, 2)).copy()

    def hessian(self, x: Any, y: Any) -> np.ndarray:
        """Zero."""
        shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
        return np.zeros((*shape, 2, 2))

    def third(self, x: Any, y: Any) -> np.ndarray:
        """Zero."""
        shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
        return np.zeros((*shape, 4))

    def normal(self, x: Any, y: Any) -> np.ndarray:
        """The constant normal, broadcast to the shape of x."""
        shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
        return np.broadcast_to(self.n, (*shape, 3)).copy()

    def disc_contact(self, centers: np.ndarray, axes: np.ndarray, radius: float, *,
                     labels: tuple[str, ...] | None = None,
                     start: np.ndarray | None = None) -> DiscContact:
        """Thin-disc contact on the plane (formulas in the module docstring; a plane has no
        bounds and needs no iteration, so ``labels`` and ``start`` are not needed)."""
        del labels, start
        n = self.n
        k = centers.shape[0]
        s = axes @ n
        c = np.sqrt(1.0 - s * s)
        u = (n[None, :] - s[:, None] * axes) / c[:, None]
        nn = np.empty((k, 3))
        nn[:] = n
        zeros = np.zeros((k, 3, 3))
        return DiscContact(
            gap=centers @ n - self.d - radius * c,
            point=centers - radius * u,
            normal=nn,
            g_B=nn.copy(),
            g_a=(radius * s / c)[:, None] * nn,
            g_BB=zeros,
            g_Ba=zeros,
            g_aa=(radius / c**3)[:, None, None] * self._nn[None],
            radius=radius,
            axis=axes,
            linear_in_centre=True,
        )

    def contact_point_rates(
        self, contact: DiscContact, Bd: np.ndarray, Bdd: np.ndarray, ad: np.ndarray,
        add: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Ȧ = Ḃ − R·u̇, Ä = B̈ − R·ü with u = w/|w|, w = n − (n·a)·a."""
        n, a, R = self.n, contact.axis, contact.radius
        s = a @ n
        sd = ad @ n
        sdd = add @ n
        w = n[None, :] - s[:, None] * a
        wd = -sd[:, None] * a - s[:, None] * ad
        wdd = -sdd[:, None] * a - 2.0 * sd[:, None] * ad - s[:, None] * add
        r = np.linalg.norm(w, axis=1)
        u = w / r[:, None]
        rd = np.einsum("ki,ki->k", u, wd)
        rdd = (np.einsum("ki,ki->k", wd, wd) + np.einsum("ki,ki->k", w, wdd) - rd**2) / r
        ud = wd / r[:, None] - w * (rd / r**2)[:, None]
        udd = (wdd / r[:, None] - 2.0 * wd * (rd / r**2)[:, None]
               - w * (rdd / r**2)[:, None] + 2.0 * w * (rd**2 / r**3)[:, None])
        return Bd - R * ud, Bdd - R * udd


class FlatTerrain(PlaneTerrain):
    """Flat horizontal ground at height ``height`` (m): the paper's surface a."""

    def __init__(self, height: float = 0.0) -> None:
        height = check_number(height, lambda m: InputError(m, name="terrain.height"),
                              types=REAL_TYPES)
        super().__init__((0.0, 0.0, 1.0), (0.0, 0.0, height))
        self.ground_height = height
