"""Terrain surfaces (issue 10 §1): closed forms, finite differences, heightmaps against analytic
surfaces, the file formats and every bad input.

Independent truth: values derived by hand here (the bump's peak, the ramp's mid-height, a plane's
tan β), central differences of the heights and gradients, and heightmaps sampled from analytic
surfaces compared with those surfaces.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from robotnik_pin.exceptions import TerrainError
from robotnik_pin.terrain.loading import load_terrain, terrain_from_table
from robotnik_pin.terrain.planes import PlaneTerrain
from robotnik_pin.terrain.surfaces import CosineBump, Heightmap, Ramp, Step, Waves

SURFACES = {
    "bump": CosineBump(0.05, 0.6, 1.0, y_min=0.0, edge=0.1),
    "band": CosineBump(0.03, 0.4, -0.5, y_min=-0.3, y_max=0.2, edge=0.05),
    "waves": Waves(0.02, 0.8, 0.01, 1.3, phase_x=0.3, phase_y=-1.1),
    "ramp": Ramp(0.1, 0.5, 1.0, 0.2),
    "step": Step(0.04, 0.2, 0.1),
    "plane": PlaneTerrain.sloping(0.1, -0.05, 0.02),
}


def _points(n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    return rng.uniform(-1.0, 2.5, n), rng.uniform(-0.6, 0.6, n)


@pytest.mark.parametrize("name", list(SURFACES))
def test_gradient_and_hessian_against_differences(name):
    """(F_x, F_y) against central differences of F (step 1e-5 m) to 1e-7, the O(h²) truncation
    of these surfaces' third derivatives (≤ 1e3 /m²) and the round-off ε·|F|/h; the Hessian
    against central differences of the gradient to 1e-6 + 1e-6·|F''| (the smooth step's fourth
    derivative reaches 1.4e5 /m³ over its 0.1 m edge); the third derivatives against central
    differences of the Hessian to 1e-4 + 1e-5·|F‴|."""
    surf = SURFACES[name]
    x, y = _points()
    h = 1e-5
    g = surf.gradient(x, y)
    fd = np.stack([(surf.height(x + h, y) - surf.height(x - h, y)) / (2 * h),
                   (surf.height(x, y + h) - surf.height(x, y - h)) / (2 * h)], axis=-1)
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-7)
    H = surf.hessian(x, y)
    fdx = (surf.gradient(x + h, y) - surf.gradient(x - h, y)) / (2 * h)
    fdy = (surf.gradient(x, y + h) - surf.gradient(x, y - h)) / (2 * h)
    np.testing.assert_allclose(H[..., 0, :], fdx, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(H[..., 1, :], fdy, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(H[..., 0, 1], H[..., 1, 0])
    T = surf.third(x, y)  # (F_xxx, F_xxy, F_xyy, F_yyy) against differences of the Hessian
    fhx = (surf.hessian(x + h, y) - surf.hessian(x - h, y)) / (2 * h)
    fhy = (surf.hessian(x, y + h) - surf.hessian(x, y - h)) / (2 * h)
    fd3 = np.stack([fhx[..., 0, 0], fhx[..., 0, 1], fhx[..., 1, 1], fhy[..., 1, 1]], axis=-1)
    np.testing.assert_allclose(T, fd3, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(fhy[..., 0, 0], T[..., 1], rtol=1e-5, atol=1e-4)
    n = surf.normal(x, y)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-15)
    # the normal is perpendicular to both tangents (1, 0, F_x) and (0, 1, F_y)
    np.testing.assert_allclose(n[:, 0] + n[:, 2] * g[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(n[:, 1] + n[:, 2] * g[:, 1], 0.0, atol=1e-15)


@pytest.mark.parametrize(("name", "joints"), [
    ("bump", [(1.0, 0.3), (1.6, 0.3), (1.3, -0.05), (1.3, 0.05)]),
    ("band", [(-0.5, 0.0), (-0.1, 0.0), (-0.3, -0.325), (-0.3, -0.275), (-0.3, 0.175),
              (-0.3, 0.225)]),
    ("ramp", [(0.4, 0.0), (0.6, 0.0), (1.4, 0.0), (1.6, 0.0)]),
    ("step", [(0.2, 0.0), (0.3, 0.0)]),
])
def test_c2_at_the_joints(name, joints):
    """F, its gradient and its Hessian are continuous where the pieces meet: their values a
    nanometre to either side differ by at most what the next derivative gives over 2 nm (the
    third derivatives reach 1.5e4 /m² on the narrowest edge)."""
    surf = SURFACES[name]
    e = 1e-9
    for x0, y0 in joints:
        for dx, dy in ((e, 0.0), (0.0, e)):
            for fn, tol in ((surf.height, 1e-9), (surf.gradient, 1e-7), (surf.hessian, 1e-4)):
                a, b = fn(x0 - dx, y0 - dy), fn(x0 + dx, y0 + dy)
                assert np.abs(a - b).max() <= tol, (name, x0, y0, fn.__name__, a, b)


def test_closed_forms():
    """Values derived by hand: the bump's peak (height at u = ½ inside the band, 0 outside
    [x_start, x_start + length] and across the band's edge), the ramp (h/2 in the middle, slope
    h/L there, h after it), the step (h/2 at its middle), the waves, the sloping plane
    (tan β, tan γ)."""
    bump = SURFACES["bump"]
    assert bump.height(1.3, 0.5) == pytest.approx(0.05, abs=1e-15)
    assert bump.height(0.99, 0.5) == 0.0 and bump.height(1.61, 0.5) == 0.0
    assert bump.height(1.3, -0.06) == 0.0  # right of the band's edge (y_min − edge/2)
    assert bump.height(1.3, 0.0) == pytest.approx(0.025, abs=1e-15)  # the edge's middle: S(½)
    assert bump.height(1.15, 0.5) == pytest.approx(0.05 * 0.25, abs=1e-15)  # u = ¼: ((1−0)/2)²
    ramp = SURFACES["ramp"]
    assert ramp.height(1.0, 0.0) == pytest.approx(0.05, abs=1e-15)
    assert ramp.gradient(1.0, 0.0)[0] == pytest.approx(0.1, abs=1e-14)
    assert ramp.height(3.0, 0.0) == pytest.approx(0.1, abs=1e-15)
    assert ramp.height(0.0, 0.0) == 0.0
    assert SURFACES["step"].height(0.25, 1.0) == pytest.approx(0.02, abs=1e-15)
    waves = SURFACES["waves"]
    want = 0.02 * math.sin(2 * math.pi * 0.7 / 0.8 + 0.3) + 0.01 * math.sin(
        2 * math.pi * -0.2 / 1.3 - 1.1)
    assert waves.height(0.7, -0.2) == pytest.approx(want, abs=1e-15)
    plane = SURFACES["plane"]
    assert plane.height(2.0, -3.0) == pytest.approx(0.02 + 2 * math.tan(0.1) + 3 * math.tan(0.05),
                                                    abs=1e-14)
    np.testing.assert_allclose(plane.gradient(0.0, 0.0), [math.tan(0.1), math.tan(-0.05)],
                               atol=1e-15)


def _grid(step: float, x0=-1.0, x1=3.0, y0=-1.0, y1=1.0):
    x = np.linspace(x0, x1, round((x1 - x0) / step) + 1)
    y = np.linspace(y0, y1, round((y1 - y0) / step) + 1)
    return x, y, *np.meshgrid(x, y)


def test_a_heightmap_of_a_plane_is_the_plane():
    """Sampled from a sloping plane on a 5 cm grid (Z[j, i] at x_i, y_j), the biquintic spline
    gives the plane's height and slope to 1e-9 and no curvature (1e-7 /m)."""
    plane = PlaneTerrain.sloping(0.15, 0.08, 0.3)
    x, y, X, Y = _grid(0.05)
    hm = Heightmap(plane.height(X, Y), x[0], x[-1], y[0], y[-1])
    px, py = _points(2000)
    np.testing.assert_allclose(hm.height(px, py), plane.height(px, py), rtol=0, atol=1e-9)
    np.testing.assert_allclose(hm.gradient(px, py), plane.gradient(px, py), rtol=0, atol=1e-9)
    assert np.abs(hm.hessian(px, py)).max() < 1e-7


def test_a_heightmap_of_the_bump_is_the_bump_to_its_interpolation_error():
    """Sampled from case E's bump (5 cm high, 0.6 m long, its left edge over 0.1 m) the biquintic
    spline's error falls as h⁴ away from the edge's joints (h³ there: the smooth step's third
    derivative jumps): on a 1 cm grid ≤ 1e-5 m in height and ≤ 5e-3 in slope, and halving the
    step from 2 cm divides the height error by more than 10."""
    bump = SURFACES["bump"]
    px, py = np.random.default_rng(2).uniform([0.0, -1.0], [3.0, 1.0], (20000, 2)).T
    errors = []
    for step in (0.02, 0.01):
        x, y, X, Y = _grid(step)
        hm = Heightmap(bump.height(X, Y), x[0], x[-1], y[0], y[-1])
        errors.append((np.abs(hm.height(px, py) - bump.height(px, py)).max(),
                       np.abs(hm.gradient(px, py) - bump.gradient(px, py)).max()))
    (h2, _), (h1, g1) = errors
    print(f"bump heightmap errors: 2 cm {errors[0]}, 1 cm {errors[1]}")
    assert h1 <= 1e-5 and g1 <= 5e-3
    assert h2 / h1 > 10.0


def test_heightmap_patches_are_the_spline(monkeypatch):
    """The heightmap evaluates its spline as polynomial patches: every derivative up to the third
    agrees with scipy's own evaluation of the same spline (``RectBivariateSpline.ev``) at random
    points, on the knots, at the corners and edges, to rounding (1e-11 of each derivative's
    scale); with the store of patch columns capped at three (it starts again) the values do not
    change."""
    from robotnik_pin.terrain import surfaces

    rng = np.random.default_rng(5)
    x = np.linspace(-0.4, 1.1, 23)
    y = np.linspace(-0.3, 0.5, 17)
    Z = rng.normal(0.0, 0.01, (y.size, x.size))
    hm = Heightmap(Z, x[0], x[-1], y[0], y[-1])
    tx, ty = hm._spline.get_knots()
    px = np.concatenate([rng.uniform(x[0], x[-1], 3000), tx, np.full(ty.size, x[0]),
                         [x[0], x[-1], x[-1], x[0]]])
    py = np.concatenate([rng.uniform(y[0], y[-1], 3000), rng.uniform(y[0], y[-1], tx.size), ty,
                         [y[0], y[0], y[-1], y[-1]]])
    order = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3))
    want = {d: hm._spline.ev(px, py, dx=d[0], dy=d[1]) for d in order}
    F, g, H = hm.derivatives(px, py)
    T = hm.third(px, py)
    got = {(0, 0): F, (1, 0): g[:, 0], (0, 1): g[:, 1], (2, 0): H[:, 0, 0], (1, 1): H[:, 0, 1],
           (0, 2): H[:, 1, 1], (3, 0): T[:, 0], (2, 1): T[:, 1], (1, 2): T[:, 2], (0, 3): T[:, 3]}
    for d in order:
        scale = np.abs(want[d]).max()
        assert np.abs(got[d] - want[d]).max() <= 1e-11 * scale, (d, np.abs(got[d] - want[d]).max() / scale)
    np.testing.assert_array_equal(H[:, 0, 1], H[:, 1, 0])
    for one, all_ in ((hm.height(px, py), F), (hm.gradient(px, py), g), (hm.hessian(px, py), H)):
        np.testing.assert_allclose(one, all_, rtol=0, atol=1e-11 * np.abs(all_).max())
    grid = hm.height(px[:3000].reshape(60, 50), py[:3000].reshape(60, 50))
    assert grid.shape == (60, 50)
    monkeypatch.setattr(surfaces, "_MAX_COLUMNS", 3)
    capped = Heightmap(Z, x[0], x[-1], y[0], y[-1])
    for i in range(0, px.size, 2):  # a few points at a time: the store fills and starts again
        np.testing.assert_allclose(capped.height(px[i:i + 2], py[i:i + 2]), F[i:i + 2],
                                   rtol=0, atol=1e-11 * np.abs(F).max())
    assert capped._patches._used <= 3


def test_npy_and_png_heightmaps(tmp_path):
    """An NPY file holds Z[j, i] at (x_i, y_j); a 16-bit PNG holds it flipped upside down (its top
    row is y_max), 0 → z_min, 65535 → z_max: both give the heights they were made from (the PNG
    to its quantisation, (z_max − z_min)/65535/2)."""
    _, _, X, Y = _grid(0.1, 0.0, 2.0, -0.5, 0.5)
    Z = 0.1 * X + 0.3 * Y + 0.05 * np.sin(3 * X)  # rises towards +y: the orientation shows
    np.save(tmp_path / "z.npy", Z)
    npy = terrain_from_table({"kind": "heightmap", "file": "z.npy", "x_min": 0.0, "x_max": 2.0,
                              "y_min": -0.5, "y_max": 0.5}, tmp_path)
    np.testing.assert_allclose(npy.height(X, Y), Z, rtol=0, atol=1e-12)
    z_min, z_max = float(Z.min()) - 0.01, float(Z.max()) + 0.01
    pixels = np.round((Z - z_min) / (z_max - z_min) * 65535).astype(np.uint16)[::-1]
    Image.fromarray(pixels).save(tmp_path / "z.png")
    png = terrain_from_table({"kind": "heightmap", "file": "z.png", "x_min": 0.0, "x_max": 2.0,
                              "y_min": -0.5, "y_max": 0.5, "z_min": z_min, "z_max": z_max},
                             tmp_path)
    np.testing.assert_allclose(png.height(X, Y), Z, rtol=0,
                               atol=0.5 * (z_max - z_min) / 65535 + 1e-12)
    assert png.height(1.0, 0.5) > png.height(1.0, -0.5)  # y_max is the top row


def test_terrain_files(tmp_path):
    """``load_terrain`` reads a file holding just a [terrain] table, for every kind."""
    tables = {
        "plane": "slope = 0.1\ncross_slope = -0.05\nheight = 0.02",
        "bump": "height = 0.05\nlength = 0.6\nx_start = 1.0\ny_min = 0.0\nedge = 0.1",
        "waves": "amplitude_x = 0.02\nwavelength_x = 0.8\namplitude_y = 0.01\nwavelength_y = 1.3\n"
                 "phase_x = 0.3\nphase_y = -1.1",
        "ramp": "height = 0.1\nx_start = 0.5\nlength = 1.0\nblend = 0.2",
        "step": "height = 0.04\nx_start = 0.2\nwidth = 0.1",
    }
    px, py = _points()
    for kind, body in tables.items():
        path = tmp_path / f"{kind}.toml"
        path.write_text(f'[terrain]\nkind = "{kind}"\n{body}\n', encoding="utf-8")
        surf = load_terrain(path)
        want = SURFACES[kind]
        np.testing.assert_array_equal(surf.height(px, py), want.height(px, py))


BAD_TABLES = [
    ({"kind": "lava"}, "kind", "must be one of"),
    ({"kind": "plane", "slop": 0.1}, "slop", "unknown key"),
    ({"kind": "bump", "height": 0.05}, "length", "needs length"),
    ({"kind": "bump", "height": "high", "length": 0.6}, "height", "must be a number"),
    ({"kind": "bump", "height": 0.05, "length": -0.6}, "length", "positive"),
    ({"kind": "bump", "height": 0.05, "length": 0.6, "y_min": 1.0, "y_max": 0.0}, "y_max",
     "must exceed"),
    ({"kind": "plane", "slope": 1.2}, "slope", "60°"),
    ({"kind": "plane", "slope": float("nan")}, "slope", "finite"),
    ({"kind": "ramp", "height": 0.1, "x_start": 0.0, "length": 0.5, "blend": 0.8}, "blend",
     "must not exceed"),
    ({"kind": "heightmap", "file": "none.npy", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1},
     None, "no such file"),
    ({"kind": "heightmap", "file": "z.txt", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1},
     "file", ".npy or .png"),
    ({"kind": "heightmap", "file": "good.npy", "x_min": 1, "x_max": 0, "y_min": 0, "y_max": 1},
     "x_max", "inverted"),
    ({"kind": "heightmap", "file": "good.npy", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 0},
     "y_max", "inverted"),
    ({"kind": "heightmap", "file": "f32.npy", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1},
     None, "float64"),
    ({"kind": "heightmap", "file": "flat.npy", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1},
     None, "2-D array of at least 6 × 6"),
    ({"kind": "heightmap", "file": "small.npy", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1},
     None, "at least 6 × 6"),
    ({"kind": "heightmap", "file": "nan.npy", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1},
     None, "Z[2, 3] is nan"),
    ({"kind": "heightmap", "file": "good.npy", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1,
      "z_min": 0.0}, "z_min", "PNG heightmaps only"),
    ({"kind": "heightmap", "file": "g16.png", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1},
     "z_min", "needs z_min and z_max"),
    ({"kind": "heightmap", "file": "g16.png", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1,
      "z_min": 0.5, "z_max": 0.1}, "z_max", "must exceed"),
    ({"kind": "heightmap", "file": "g8.png", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1,
      "z_min": 0.0, "z_max": 0.1}, None, "16-bit greyscale"),
    ({"kind": "heightmap", "file": "junk.png", "x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1,
      "z_min": 0.0, "z_max": 0.1}, None, "not a PNG"),
]


@pytest.mark.parametrize(("table", "key", "words"), BAD_TABLES,
                         ids=[f"{t['kind']}-{w}" for t, _, w in BAD_TABLES])
def test_bad_terrain_tables(tmp_path, table, key, words):
    """Every bad table or heightmap is a TerrainError naming the key (where there is one), the
    file and what is wrong."""
    good = np.zeros((6, 7))
    np.save(tmp_path / "good.npy", good)
    np.save(tmp_path / "f32.npy", good.astype(np.float32))
    np.save(tmp_path / "flat.npy", np.zeros(10))
    np.save(tmp_path / "small.npy", np.zeros((5, 8)))
    nan = good.copy()
    nan[2, 3] = np.nan
    np.save(tmp_path / "nan.npy", nan)
    Image.fromarray(np.zeros((6, 7), dtype=np.uint16)).save(tmp_path / "g16.png")
    Image.fromarray(np.zeros((6, 7), dtype=np.uint8)).save(tmp_path / "g8.png")
    (tmp_path / "junk.png").write_bytes(b"not an image")
    source = tmp_path / "terrain.toml"
    with pytest.raises(TerrainError) as info:
        terrain_from_table(table, tmp_path, source)
    err = info.value
    assert words in str(err), str(err)
    assert err.key == key, (err.key, str(err))
    assert str(tmp_path) in str(err)  # the TOML file or the heightmap file


def test_terrain_file_errors(tmp_path):
    """A missing file, malformed TOML, and a file with more than the [terrain] table."""
    with pytest.raises(TerrainError, match="cannot read file"):
        load_terrain(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[terrain\nkind = 1", encoding="utf-8")
    with pytest.raises(TerrainError, match="malformed TOML"):
        load_terrain(bad)
    extra = tmp_path / "extra.toml"
    extra.write_text('[terrain]\nkind = "plane"\n[robot]\nmass = 1\n', encoding="utf-8")
    with pytest.raises(TerrainError, match=r"just a \[terrain\] table \(also: robot\)"):
        load_terrain(extra)


def test_outside_the_map_is_an_error():
    """No extrapolation: a point outside the heightmap is a TerrainError naming what was outside
    and where."""
    X = _grid(0.1, 0.0, 1.0, 0.0, 1.0)[2]
    hm = Heightmap(0.0 * X, 0.0, 1.0, 0.0, 1.0)
    assert hm.height(1.0, 1.0) == 0.0  # the edges are inside
    with pytest.raises(TerrainError, match=r"at \(x, y\) = \(1\.2, 0\.5\) m is outside"):
        hm.height(np.array([0.5, 1.2]), 0.5)
    with pytest.raises(TerrainError, match="wheel 7 at t = 2 s at"):
        hm.check_inside(0.5, -0.01, what="wheel 7 at t = 2 s")
