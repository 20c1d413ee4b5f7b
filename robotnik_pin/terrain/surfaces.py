"""Ground surfaces z = F(x, y) with their gradients and Hessians (docs/terrain.md).

One surface serves the contacts and every view. Each class gives ``height``, ``gradient``,
``hessian`` and ``normal``, vectorised over any shape of (x, y), and its ``bounds``; the analytic
ones are C² in closed form (with their third derivatives), the heightmaps an interpolating
biquintic spline (``scipy.interpolate.RectBivariateSpline``, kx = ky = 5). Planes are
:class:`~robotnik_pin.terrain.planes.PlaneTerrain` (closed-form tyre contact).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, RectBivariateSpline

from robotnik_pin.exceptions import TerrainError
from robotnik_pin.util.validation import REAL_TYPES, check_number

__all__ = [
    "CosineBump",
    "Heightmap",
    "Ramp",
    "Step",
    "Surface",
    "Waves",
    "smooth_step",
    "smooth_step_third",
]


def _xy(x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """x, y as float arrays broadcast to one shape."""
    return tuple(np.broadcast_arrays(np.asarray(x, dtype=float),  # type: ignore[return-value]
                                     np.asarray(y, dtype=float)))


class Surface(ABC):
    """A ground surface z = F(x, y) (world frame, m).

    Attributes:
        bounds: (x_min, x_max, y_min, y_max) where the surface is defined, or None (everywhere).
    """

    bounds: tuple[float, float, float, float] | None = None
    #: The paper's surface letter of the driving-mode codes: a (flat, horizontal or sloping),
    #: b (smooth curved), c (flat but uneven: ramps and steps), d (rough and irregular: maps).
    paper_surface: str = "b"

    @abstractmethod
    def height(self, x: Any, y: Any) -> np.ndarray:
        """F(x, y) (m), the shape of the broadcast (x, y)."""

    @abstractmethod
    def gradient(self, x: Any, y: Any) -> np.ndarray:
        """(F_x, F_y), shape (…, 2)."""

    @abstractmethod
    def hessian(self, x: Any, y: Any) -> np.ndarray:
        """[[F_xx, F_xy], [F_xy, F_yy]], shape (…, 2, 2) (1/m)."""

    @abstractmethod
    def third(self, x: Any, y: Any) -> np.ndarray:
        """(F_xxx, F_xxy, F_xyy, F_yyy), shape (…, 4) (1/m²): the contact point's acceleration
        needs them."""

    def derivatives(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, ∇F, ∇²F) at once, the shapes of :meth:`height`, :meth:`gradient` and
        :meth:`hessian` (the contact's inner loop; surfaces override it to share their work)."""
        return self.height(x, y), self.gradient(x, y), self.hessian(x, y)

    def normal(self, x: Any, y: Any) -> np.ndarray:
        """Unit upward normal (−F_x, −F_y, 1)/√(1 + F_x² + F_y²), shape (…, 3)."""
        g = self.gradient(x, y)
        n = np.concatenate([-g, np.ones((*g.shape[:-1], 1))], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def check_inside(self, x: Any, y: Any, *, what: str = "a point") -> None:
        """Raise TerrainError when a point (x, y) is outside :attr:`bounds` (naming ``what``)."""
        if self.bounds is None:
            return
        xs, ys = _xy(x, y)
        x0, x1, y0, y1 = self.bounds
        if xs.size and x0 <= xs.min() and xs.max() <= x1 and y0 <= ys.min() and ys.max() <= y1:
            return  # (NaN fails these comparisons and is reported below)
        out = ~((xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1))
        if out.any():
            i = np.unravel_index(int(np.argmax(out)), out.shape)
            raise TerrainError(f"{what} at (x, y) = ({float(xs[i]):.6g}, {float(ys[i]):.6g}) m is "
                               f"outside the terrain, x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] m")


def _stack2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a, b], axis=-1)


def _hess(fxx: np.ndarray, fxy: np.ndarray, fyy: np.ndarray) -> np.ndarray:
    out = np.empty((*fxx.shape, 2, 2))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = fxx, fxy, fxy, fyy
    return out


def smooth_step(t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S(t) = 6t⁵ − 15t⁴ + 10t³ on t clipped to [0, 1], with S' and S'' (0 outside)."""
    t = np.asarray(t, dtype=float)
    inside = (t > 0.0) & (t < 1.0)
    c = np.clip(t, 0.0, 1.0)
    s = c ** 3 * (c * (6.0 * c - 15.0) + 10.0)
    ds = np.where(inside, 30.0 * c ** 2 * (1.0 - c) ** 2, 0.0)
    dds = np.where(inside, 60.0 * c * (1.0 - c) * (1.0 - 2.0 * c), 0.0)
    return s, ds, dds


def smooth_step_third(t: Any) -> np.ndarray:
    """S‴(t) = 60(1 − 6t + 6t²) inside (0, 1), 0 outside (it jumps at 0 and 1: S is C²)."""
    t = np.asarray(t, dtype=float)
    return np.where((t > 0.0) & (t < 1.0), 60.0 * (1.0 + 6.0 * t * (t - 1.0)), 0.0)


def _number(value: Any, key: str, **checks: Any) -> float:
    return check_number(value, lambda m: TerrainError(m, key=key), types=REAL_TYPES, **checks)


class CosineBump(Surface):
    """A bump of ``height`` and ``length`` along x from ``x_start``, limited across y to
    [``y_min``, ``y_max``] by smooth edges of width ``edge`` (docs/terrain.md).

    F = height·P(u)·L(y), P(u) = ((1 − cos 2πu)/2)², u = (x − x_start)/length ∈ [0, 1].
    """

    def __init__(self, height: float, length: float, x_start: float = 0.0, *,
                 y_min: float = -math.inf, y_max: float = math.inf, edge: float = 0.1) -> None:
        self.h = _number(height, "height")
        self.length = _number(length, "length", positive=True)
        self.x_start = _number(x_start, "x_start")
        self.edge = _number(edge, "edge", positive=True)
        self.y_min = (-math.inf if y_min == -math.inf else _number(y_min, "y_min"))
        self.y_max = (math.inf if y_max == math.inf else _number(y_max, "y_max"))
        if not self.y_max > self.y_min:
            raise TerrainError(f"must exceed y_min = {self.y_min:g}, got {self.y_max:g}",
                               key="y_max")

    def _along(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = (x - self.x_start) / self.length
        inside = (u > 0.0) & (u < 1.0)
        w = 2.0 * np.pi * np.clip(u, 0.0, 1.0)
        c, s = np.cos(w), np.sin(w)
        one = 1.0 - c
        p = np.where(inside, 0.25 * one * one, 0.0)
        dp = np.where(inside, np.pi * s * one, 0.0) / self.length
        ddp = np.where(inside, 2.0 * np.pi ** 2 * (s * s + c * one), 0.0) / self.length ** 2
        return p, dp, ddp

    def _across(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        one = np.ones_like(y)
        lo = (smooth_step((y - self.y_min) / self.edge + 0.5) if math.isfinite(self.y_min)
              else (one, 0.0 * one, 0.0 * one))
        hi = (smooth_step((self.y_max - y) / self.edge + 0.5) if math.isfinite(self.y_max)
              else (one, 0.0 * one, 0.0 * one))
        e = self.edge
        a, da, dda = lo[0], lo[1] / e, lo[2] / e ** 2
        b, db, ddb = hi[0], -hi[1] / e, hi[2] / e ** 2
        return a * b, da * b + a * db, dda * b + 2.0 * da * db + a * ddb

    def height(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        return self.h * self._along(xs)[0] * self._across(ys)[0]

    def gradient(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        p, dp, _ = self._along(xs)
        q, dq, _ = self._across(ys)
        return self.h * _stack2(dp * q, p * dq)

    def hessian(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        p, dp, ddp = self._along(xs)
        q, dq, ddq = self._across(ys)
        return self.h * _hess(ddp * q, dp * dq, p * ddq)

    def derivatives(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xs, ys = _xy(x, y)
        p, dp, ddp = self._along(xs)
        q, dq, ddq = self._across(ys)
        h = self.h
        return (h * p * q, h * _stack2(dp * q, p * dq), h * _hess(ddp * q, dp * dq, p * ddq))

    def third(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        p, dp, ddp = self._along(xs)
        q, dq, ddq = self._across(ys)
        u = (xs - self.x_start) / self.length
        w = 2.0 * np.pi * np.clip(u, 0.0, 1.0)
        d3p = np.where((u > 0.0) & (u < 1.0),
                       4.0 * np.pi ** 3 * np.sin(w) * (4.0 * np.cos(w) - 1.0), 0.0)
        d3p = d3p / self.length ** 3
        return self.h * np.stack([d3p * q, ddp * dq, dp * ddq, p * self._across_third(ys)],
                                 axis=-1)

    def _across_third(self, y: np.ndarray) -> np.ndarray:
        """L‴ of L = A·B (the two smooth edges)."""
        e = self.edge
        one, zero = np.ones_like(y), np.zeros_like(y)
        a: tuple[np.ndarray, ...] = (one, zero, zero, zero)
        b: tuple[np.ndarray, ...] = (one, zero, zero, zero)
        if math.isfinite(self.y_min):
            t = (y - self.y_min) / e + 0.5
            s0, s1, s2 = smooth_step(t)
            a = (s0, s1 / e, s2 / e ** 2, smooth_step_third(t) / e ** 3)
        if math.isfinite(self.y_max):
            t = (self.y_max - y) / e + 0.5
            s0, s1, s2 = smooth_step(t)
            b = (s0, -s1 / e, s2 / e ** 2, -smooth_step_third(t) / e ** 3)
        return a[3] * b[0] + 3.0 * a[2] * b[1] + 3.0 * a[1] * b[2] + a[0] * b[3]


class Waves(Surface):
    """F = A_x sin(k_x x + φ_x) + A_y sin(k_y y + φ_y), k = 2π/λ (docs/terrain.md)."""

    def __init__(self, amplitude_x: float, wavelength_x: float, amplitude_y: float = 0.0,
                 wavelength_y: float = math.inf, phase_x: float = 0.0,
                 phase_y: float = 0.0) -> None:
        self.ax = _number(amplitude_x, "amplitude_x")
        self.kx = 2.0 * np.pi / _number(wavelength_x, "wavelength_x", positive=True)
        self.ay = _number(amplitude_y, "amplitude_y")
        self.ky = (0.0 if wavelength_y == math.inf
                   else 2.0 * np.pi / _number(wavelength_y, "wavelength_y", positive=True))
        self.px, self.py = _number(phase_x, "phase_x"), _number(phase_y, "phase_y")

    def height(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        return self.ax * np.sin(self.kx * xs + self.px) + self.ay * np.sin(self.ky * ys + self.py)

    def gradient(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        return _stack2(self.ax * self.kx * np.cos(self.kx * xs + self.px),
                       self.ay * self.ky * np.cos(self.ky * ys + self.py))

    def hessian(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        return _hess(-self.ax * self.kx ** 2 * np.sin(self.kx * xs + self.px), 0.0 * xs,
                     -self.ay * self.ky ** 2 * np.sin(self.ky * ys + self.py))

    def third(self, x: Any, y: Any) -> np.ndarray:
        xs, ys = _xy(x, y)
        zero = 0.0 * xs
        return np.stack([-self.ax * self.kx ** 3 * np.cos(self.kx * xs + self.px), zero, zero,
                         -self.ay * self.ky ** 3 * np.cos(self.ky * ys + self.py)], axis=-1)


class _AlongX(Surface):
    """A surface that varies along x only: F = f(x)."""

    paper_surface = "c"

    @abstractmethod
    def _profile(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """f, f', f''."""

    @abstractmethod
    def _profile_third(self, x: np.ndarray) -> np.ndarray:
        """f‴."""

    def third(self, x: Any, y: Any) -> np.ndarray:
        xs, _ = _xy(x, y)
        zero = 0.0 * xs
        return np.stack([self._profile_third(xs), zero, zero, zero], axis=-1)

    def height(self, x: Any, y: Any) -> np.ndarray:
        xs, _ = _xy(x, y)
        return self._profile(xs)[0]

    def gradient(self, x: Any, y: Any) -> np.ndarray:
        xs, _ = _xy(x, y)
        return _stack2(self._profile(xs)[1], 0.0 * xs)

    def hessian(self, x: Any, y: Any) -> np.ndarray:
        xs, _ = _xy(x, y)
        zero = 0.0 * xs
        return _hess(self._profile(xs)[2], zero, zero)

    def derivatives(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xs, _ = _xy(x, y)
        f, df, ddf = self._profile(xs)
        zero = 0.0 * xs
        return f, _stack2(df, zero), _hess(ddf, zero, zero)


class Step(_AlongX):
    """F = height·S((x − x_start)/width): a step whose edge is smoothed over ``width``."""

    def __init__(self, height: float, x_start: float, width: float) -> None:
        self.h = _number(height, "height")
        self.x_start = _number(x_start, "x_start")
        self.width = _number(width, "width", positive=True)

    def _profile(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, ds, dds = smooth_step((x - self.x_start) / self.width)
        return self.h * s, self.h * ds / self.width, self.h * dds / self.width ** 2

    def _profile_third(self, x: np.ndarray) -> np.ndarray:
        return self.h * smooth_step_third((x - self.x_start) / self.width) / self.width ** 3


class Ramp(_AlongX):
    """The linear rise of ``height`` over ``length`` from ``x_start``, its corners rounded over
    ``blend``: F = (h/L)·(ρ(x − x_start) − ρ(x − x_start − L)) (docs/terrain.md)."""

    def __init__(self, height: float, x_start: float, length: float, blend: float) -> None:
        self.h = _number(height, "height")
        self.x_start = _number(x_start, "x_start")
        self.length = _number(length, "length", positive=True)
        self.blend = _number(blend, "blend", positive=True)
        if self.blend > self.length:
            raise TerrainError(f"must not exceed the length {self.length:g} m, got "
                               f"{self.blend:g}", key="blend")

    def _rho(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b = self.blend
        t = s / b + 0.5
        c = np.clip(t, 0.0, 1.0)
        poly = b * c ** 4 * (c * (c - 3.0) + 2.5)
        rho = np.where(t >= 1.0, s, np.where(t <= 0.0, 0.0, poly))
        sm, dsm, _ = smooth_step(t)
        return rho, sm, dsm / b

    def _profile(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = self.h / self.length
        a, da, dda = self._rho(x - self.x_start)
        b, db, ddb = self._rho(x - self.x_start - self.length)
        return k * (a - b), k * (da - db), k * (dda - ddb)

    def _profile_third(self, x: np.ndarray) -> np.ndarray:
        b = self.blend  # ρ‴ = S''(t)/b², t = s/b + 1/2

        def rho3(s: np.ndarray) -> np.ndarray:
            return smooth_step(s / b + 0.5)[2] / b ** 2

        return (self.h / self.length) * (rho3(x - self.x_start)
                                         - rho3(x - self.x_start - self.length))


class Heightmap(Surface):
    """Heights Z[j, i] at x_i, y_j on a regular grid over [x_min, x_max] × [y_min, y_max],
    interpolated by a biquintic spline (C⁴, so that the contact point's acceleration has the
    surface's third derivatives; docs/terrain.md, "Heightmaps").

    Args:
        Z: (ny, nx) heights (m), finite, at least 6 × 6.
        x_min, x_max, y_min, y_max: The grid's extents (m), x_max > x_min, y_max > y_min.
        source: Where Z came from (named in the errors).

    Raises:
        TerrainError: Z not a finite float (ny ≥ 6, nx ≥ 6) array, or inverted extents.
    """

    paper_surface = "d"

    def __init__(self, Z: Any, x_min: float, x_max: float, y_min: float, y_max: float, *,
                 source: Any = None) -> None:
        def err(key: str) -> Callable[[str], TerrainError]:
            return lambda m: TerrainError(m, key=key, source=source)

        b = [check_number(v, err(k), types=REAL_TYPES)
             for k, v in (("x_min", x_min), ("x_max", x_max), ("y_min", y_min), ("y_max", y_max))]
        if not b[1] > b[0]:
            raise TerrainError(f"must exceed x_min = {b[0]:g}, got {b[1]:g} (inverted or empty "
                               f"extent)", key="x_max", source=source)
        if not b[3] > b[2]:
            raise TerrainError(f"must exceed y_min = {b[2]:g}, got {b[3]:g} (inverted or empty "
                               f"extent)", key="y_max", source=source)
        Z = np.asarray(Z)
        if Z.ndim != 2 or min(Z.shape) < 6:
            raise TerrainError(f"heights must be a 2-D array of at least 6 × 6 (ny, nx), got shape "
                               f"{Z.shape}", source=source)
        if Z.dtype.kind != "f":
            raise TerrainError(f"heights must be floating point, got dtype {Z.dtype}",
                               source=source)
        bad = ~np.isfinite(Z)
        if bad.any():
            j, i = np.unravel_index(int(np.argmax(bad)), Z.shape)
            raise TerrainError(f"height Z[{j}, {i}] is {Z[j, i]} (heights must be finite)",
                               source=source)
        self.Z = np.array(Z, dtype=float)
        self.bounds = (b[0], b[1], b[2], b[3])
        ny, nx = Z.shape
        self.x = np.linspace(b[0], b[1], nx)
        self.y = np.linspace(b[2], b[3], ny)
        self.source = source
        self._spline = RectBivariateSpline(self.x, self.y, self.Z.T, kx=5, ky=5, s=0)
        self._patches = _Patches(self._spline)

    def _jet(self, x: Any, y: Any, order: int) -> tuple[np.ndarray, tuple[int, ...]]:
        xs, ys = _xy(x, y)
        self.check_inside(xs, ys)
        return self._patches.jet(xs.ravel(), ys.ravel(), order), xs.shape

    def derivatives(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, ∇F, ∇²F): one bounds check, one pass over the spline's polynomial patches."""
        D, shape = self._jet(x, y, 2)
        return (D[:, 0, 0].reshape(shape), _stack2(D[:, 1, 0], D[:, 0, 1]).reshape(*shape, 2),
                _hess(D[:, 2, 0], D[:, 1, 1], D[:, 0, 2]).reshape(*shape, 2, 2))

    def height(self, x: Any, y: Any) -> np.ndarray:
        D, shape = self._jet(x, y, 0)
        return D[:, 0, 0].reshape(shape)

    def gradient(self, x: Any, y: Any) -> np.ndarray:
        D, shape = self._jet(x, y, 1)
        return _stack2(D[:, 1, 0], D[:, 0, 1]).reshape(*shape, 2)

    def hessian(self, x: Any, y: Any) -> np.ndarray:
        D, shape = self._jet(x, y, 2)
        return _hess(D[:, 2, 0], D[:, 1, 1], D[:, 0, 2]).reshape(*shape, 2, 2)

    def third(self, x: Any, y: Any) -> np.ndarray:
        D, shape = self._jet(x, y, 3)
        return np.stack([D[:, 3, 0], D[:, 2, 1], D[:, 1, 2], D[:, 0, 3]],
                        axis=-1).reshape(*shape, 4)

    @classmethod
    def from_npy(cls, path: str | Path, x_min: float, x_max: float, y_min: float,
                 y_max: float) -> Heightmap:
        """A float64 (ny, nx) array saved with ``numpy.save``; Z[j, i] at (x_i, y_j)."""
        path = Path(path)
        if not path.is_file():
            raise TerrainError("no such file", source=path)
        try:
            Z = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise TerrainError(f"not a NumPy .npy array ({exc})", source=path) from None
        if Z.dtype != np.float64:
            raise TerrainError(f"heights must be float64, got dtype {Z.dtype}", source=path)
        return cls(Z, x_min, x_max, y_min, y_max, source=path)

    @classmethod
    def from_png(cls, path: str | Path, x_min: float, x_max: float, y_min: float, y_max: float,
                 z_min: float, z_max: float) -> Heightmap:
        """A 16-bit greyscale PNG: 0 → z_min, 65535 → z_max; column 0 at x_min, the top row at
        y_max (the image is Z flipped upside down)."""
        from PIL import Image, UnidentifiedImageError

        path = Path(path)
        if not path.is_file():
            raise TerrainError("no such file", source=path)
        lo = check_number(z_min, lambda m: TerrainError(m, key="z_min", source=path),
                          types=REAL_TYPES)
        hi = check_number(z_max, lambda m: TerrainError(m, key="z_max", source=path),
                          types=REAL_TYPES)
        if not hi > lo:
            raise TerrainError(f"must exceed z_min = {lo:g}, got {hi:g}", key="z_max", source=path)
        try:
            with Image.open(path) as img:
                mode = img.mode
                pixels = np.array(img)
        except (OSError, UnidentifiedImageError) as exc:
            raise TerrainError(f"not a PNG image ({exc})", source=path) from None
        if mode not in ("I;16", "I;16B", "I;16L") or pixels.dtype.kind != "u":
            raise TerrainError(f"must be a 16-bit greyscale PNG, got mode {mode!r}", source=path)
        Z = lo + pixels[::-1].astype(float) * ((hi - lo) / 65535.0)
        return cls(Z, x_min, x_max, y_min, y_max, source=path)


class _Patches:
    """A tensor-product spline as its polynomial patches (docs/terrain.md, "Heightmaps").

    Between consecutive distinct knots x_I ≤ x < x_{I+1}, y_J ≤ y < y_{J+1} the biquintic is one
    polynomial, F = Σ_ab C_IJ[a, b] (x − x_I)^a (y − y_J)^b, C_IJ[a, b] = ∂ᵃ_x ∂ᵇ_y F(x_I, y_J)/(a! b!)
    (the right-sided derivatives at the patch's corner). Every derivative of any order at any
    point is then one small contraction, for all points at once, where ``ev`` takes one call per
    derivative. C is found with scipy's ``BSpline`` in two passes (the x derivatives of the
    coefficient rows at x_I, then the y derivatives of those at every y_J), one column of patches
    (one I) at a time when first needed: the memory is 36 floats per patch of the columns the
    robot has visited, at most :data:`_MAX_COLUMNS` columns (then the store starts again).
    """

    def __init__(self, spline: RectBivariateSpline) -> None:
        tx, ty = spline.get_knots()
        kx, ky = spline.degrees
        self.k = (kx, ky)
        coeffs = np.asarray(spline.get_coeffs()).reshape(len(tx) - kx - 1, len(ty) - ky - 1)
        self._x = BSpline(tx, coeffs, kx)
        self._ty = ty
        self.ux, self.uy = np.unique(tx), np.unique(ty)
        self.x0, self.y0 = self.ux[:-1], self.uy[:-1]
        self._fx = np.array([math.factorial(a) for a in range(kx + 1)], dtype=float)
        self._fy = np.array([math.factorial(b) for b in range(ky + 1)], dtype=float)
        self._slot = np.full(self.x0.size, -1, dtype=np.intp)  # column I → its slot in the store
        self._store = np.empty((0, self.y0.size, kx + 1, ky + 1))
        self._used = 0
        # d^p/du^p u^a = a!/(a−p)! u^(a−p): the falling factorials and the exponents, p ≤ 3
        self._perm = [(np.array([[math.perm(a, p) for a in range(k + 1)] for p in range(4)],
                                dtype=float),
                       np.array([[max(a - p, 0) for a in range(k + 1)] for p in range(4)]))
                      for k in (kx, ky)]

    def _column(self, i: int) -> np.ndarray:
        kx, ky = self.k
        rows = np.stack([self._x(self.x0[i], nu=a) for a in range(kx + 1)], axis=-1) / self._fx
        by = BSpline(self._ty, rows, ky)  # (ny_c, kx + 1) coefficients: a spline in y per a
        return np.stack([by(self.y0, nu=b) for b in range(ky + 1)], axis=-1) / self._fy

    def _slots(self, ix: np.ndarray) -> np.ndarray:
        slots = self._slot[ix]
        if slots.size == 0 or slots.min() >= 0:
            return slots
        missing = np.unique(ix[slots < 0])
        if missing.size:
            if self._used + missing.size > _MAX_COLUMNS:  # start the store again
                self._slot[:] = -1
                self._used = 0
                missing = np.unique(ix)
            need = self._used + missing.size
            if need > self._store.shape[0]:
                grown = np.empty((max(need, 2 * self._store.shape[0], 8), *self._store.shape[1:]))
                grown[:self._used] = self._store[:self._used]
                self._store = grown
            for i in missing.tolist():
                self._store[self._used] = self._column(i)
                self._slot[i] = self._used
                self._used += 1
            slots = self._slot[ix]
        return slots

    def _powers(self, d: np.ndarray, axis: int, order: int) -> np.ndarray:
        """T[n, p, a] = d^p/du^p u^a = a!/(a−p)! u^(a−p) at u = d[n], p ≤ order (0 for a < p)."""
        perm, expo = self._perm[axis]
        k = self.k[axis]
        u = np.empty((d.size, k + 1))
        u[:, 0] = 1.0
        u[:, 1] = d
        for a in range(2, k + 1):  # 1, d, d², … (a few products beat cumprod on short rows)
            np.multiply(u[:, a - 1], d, out=u[:, a])
        return perm[:order + 1] * u[:, expo[:order + 1]]

    def jet(self, x: np.ndarray, y: np.ndarray, order: int) -> np.ndarray:
        """D[n, p, q] = ∂ᵖ_x ∂^q_y F at (x[n], y[n]) for p, q ≤ ``order`` (≤ 3; points inside the
        knots' span, the last knot belonging to the last patch)."""
        ix = np.searchsorted(self.x0[1:], x, side="right")  # the patch I with x_I ≤ x < x_{I+1}
        iy = np.searchsorted(self.y0[1:], y, side="right")
        slots = self._slots(ix)  # before reading the store: it may grow
        C = self._store[slots, iy]
        Px = self._powers(x - self.x0[ix], 0, order)
        Py = self._powers(y - self.y0[iy], 1, order)
        return (Px @ C) @ Py.transpose(0, 2, 1)


#: The most columns of patches a heightmap keeps (a column: 36 floats per patch along y).
_MAX_COLUMNS = 4096
