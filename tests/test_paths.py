"""Tests of robotnik_pin.motion.paths against independent truth (ODE integration, closed-form circles)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from robotnik_pin.exceptions import InputError, PathError, RobotnikError
from robotnik_pin.motion.paths import Arc, Clothoid, CompositePath, Line, PathPoint, Section

# --------------------------------------------------------------------------------------------------
# Independent truth
# --------------------------------------------------------------------------------------------------


def integrate_pose(
    kappa,
    s_end: float,
    s_eval: np.ndarray,
    start: tuple[float, float] = (0.0, 0.0),
    heading: float = 0.0,
) -> np.ndarray:
    """Integrate x' = cos h, y' = sin h, h' = kappa(s) with DOP853 (rtol = atol = 1e-13).

    Returns an array (3, len(s_eval)) of x, y, h.
    """
    sol = solve_ivp(
        lambda s, y: [math.cos(y[2]), math.sin(y[2]), kappa(s)],
        (0.0, s_end),
        [start[0], start[1], heading],
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
        t_eval=s_eval,
    )
    assert sol.success
    return sol.y


def random_clothoids() -> list[tuple[str, float, float, float, float]]:
    """Seeded random clothoids: (label, length, k0, k1, start heading), covering every regime."""
    rng = np.random.default_rng(20240611)
    cases = []
    for i in range(3):
        length = rng.uniform(0.5, 6.0)
        cases.append((f"k0=0 #{i}", length, 0.0, rng.uniform(-2.0, 2.0), rng.uniform(-3, 3)))
    for i in range(3):
        k0 = rng.uniform(0.2, 2.0) * rng.choice([-1.0, 1.0])
        k1 = k0 * rng.uniform(0.1, 3.0)  # same sign
        cases.append((f"k0!=0 #{i}", rng.uniform(0.5, 6.0), k0, k1, rng.uniform(-3, 3)))
    for i in range(3):
        k0 = -rng.uniform(0.2, 2.0)
        k1 = rng.uniform(0.2, 2.0)
        if i % 2:
            k0, k1 = -k0, -k1
        cases.append((f"sign change #{i}", rng.uniform(0.5, 6.0), k0, k1, rng.uniform(-3, 3)))
    for i in range(2):
        length = rng.uniform(2.0, 8.0)
        k0 = rng.uniform(0.5, 1.5)
        c = 1e-8 * (1.0 if i == 0 else -1.0)
        cases.append((f"c=1e-8 #{i}", length, k0, k0 + c * length, rng.uniform(-3, 3)))
    cases.append(("c=1e-8, k0=0", 5.0, 0.0, 5e-8, 0.4))
    for i in range(2):
        k0 = rng.uniform(-1.0, 1.0)
        k1 = k0 - rng.uniform(0.5, 2.0)  # negative c
        cases.append((f"c<0 #{i}", rng.uniform(1.0, 6.0), k0, k1, rng.uniform(-3, 3)))
    cases.append(("long, vertex outside", 30.0, 0.5, 1.5, 0.2))  # ~4.8 turns
    cases.append(("long, from 0", 25.0, 0.0, -2.0, -1.0))  # ~4 turns
    cases.append(("long, sign change", 20.0, -1.8, 2.2, 2.0))
    cases.append(("vertex at the end", 3.0, 1.2, 0.0, 0.0))
    cases.append(("vertex far, turning", 12.0, 2.0, 2.05, 0.0))
    return cases


CLOTHOIDS = random_clothoids()


@pytest.mark.parametrize(
    ("length", "k0", "k1", "h0"),
    [case[1:] for case in CLOTHOIDS],
    ids=[case[0] for case in CLOTHOIDS],
)
def test_clothoid_matches_ode_integration(length: float, k0: float, k1: float, h0: float) -> None:
    start = (0.7, -1.3)
    clothoid = Clothoid(
        length=length, start=start, heading=h0, curvature_start=k0, curvature_end=k1
    )
    s = np.linspace(0.0, length, 9)
    truth = integrate_pose(lambda u: k0 + (k1 - k0) * u / length, length, s, start, h0)
    point = clothoid.evaluate(s)
    np.testing.assert_allclose(point.position, truth[:2].T, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(point.heading, truth[2], rtol=0.0, atol=1e-9)
    x, y, h = clothoid.end_pose()
    np.testing.assert_allclose([x, y, h], truth[:, -1], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(point.curvature, k0 + (k1 - k0) * s / length, atol=1e-12)
    np.testing.assert_allclose(point.dcurvature, (k1 - k0) / length, atol=1e-15)
    np.testing.assert_array_equal(point.ddcurvature, 0.0)


@pytest.mark.parametrize(
    ("length", "k0", "k1"),
    [(4.0, 0.0, 1.0), (7.0, -0.6, 0.9), (10.0, 1.0, 1.0 + 1e-8 * 10.0), (15.0, 0.3, 1.2)],
)
def test_clothoid_matches_quadrature_tightly(length: float, k0: float, k1: float) -> None:
    """Componentwise adaptive quadrature (split in short pieces), agreement to 1e-12 m."""
    c = (k1 - k0) / length
    clothoid = Clothoid(length=length, curvature_start=k0, curvature_end=k1)
    edges = np.linspace(0.0, length, 41)
    truth = np.zeros(2)
    for fun, j in ((math.cos, 0), (math.sin, 1)):
        for a, b in itertools.pairwise(edges):
            value, _ = quad(
                lambda u, f=fun: f(k0 * u + 0.5 * c * u * u), a, b, epsabs=1e-14, epsrel=1e-14
            )
            truth[j] += value
    np.testing.assert_allclose(clothoid.evaluate(length).position, truth, rtol=0.0, atol=1e-12)


def test_clothoid_degenerate_is_arc_and_line() -> None:
    h0, k = 0.3, -0.8
    s = np.linspace(0.0, 2.0, 5)
    as_arc = Clothoid(length=2.0, heading=h0, curvature_start=k, curvature_end=k).evaluate(s)
    centre = np.array([-math.sin(h0), math.cos(h0)]) / k
    h = h0 + k * s
    circle = centre + np.stack([np.sin(h), -np.cos(h)], axis=-1) / k
    np.testing.assert_allclose(as_arc.position, circle, atol=1e-13)
    as_line = Clothoid(length=2.0, heading=h0).evaluate(s)
    np.testing.assert_allclose(as_line.position, np.outer(s, [math.cos(h0), math.sin(h0)]))


def test_clothoid_paper_case_k0_zero() -> None:
    """R l = K^2: curvature 1/R reached after l, i.e. k0 = 0, k1 = l / K^2."""
    big_k, ell = 2.0, 3.0
    clothoid = Clothoid(length=ell, curvature_start=0.0, curvature_end=ell / big_k**2)
    s = np.array([ell])
    truth = integrate_pose(lambda u: u / big_k**2, ell, s)
    np.testing.assert_allclose(clothoid.evaluate(ell).position, truth[:2, 0], atol=1e-10)
    assert clothoid.end_pose()[2] == pytest.approx(ell**2 / (2 * big_k**2), abs=1e-14)


# --------------------------------------------------------------------------------------------------
# Lines and arcs: closed forms
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kappa", [2.0, -0.35, 1e-7, -40.0])
def test_arc_is_a_circle(kappa: float) -> None:
    start, h0, length = (1.5, -0.5), 2.4, 3.0
    arc = Arc(length=length, start=start, heading=h0, curvature=kappa)
    s = np.linspace(0.0, length, 13)
    point = arc.evaluate(s)
    h = h0 + kappa * s
    centre = np.array(start) + np.array([-math.sin(h0), math.cos(h0)]) / kappa
    circle = centre + np.stack([np.sin(h), -np.cos(h)], axis=-1) / kappa
    # The circle formula itself loses digits like eps / |kappa| for small curvature.
    atol = max(1e-12, 1e-15 / abs(kappa))
    np.testing.assert_allclose(point.position, circle, rtol=0.0, atol=atol)
    radius = np.linalg.norm(point.position - centre, axis=-1)
    np.testing.assert_allclose(radius, 1.0 / abs(kappa), rtol=1e-12)
    np.testing.assert_allclose(point.heading, h, atol=1e-14)
    np.testing.assert_array_equal(point.curvature, kappa)
    np.testing.assert_array_equal(point.dcurvature, 0.0)
    assert arc.curvature_start == arc.curvature_end == kappa


def test_line_closed_form() -> None:
    line = Line(length=4.0, start=(-1.0, 2.0), heading=-0.7)
    s = np.array([0.0, 1.0, 2.5, 4.0])
    point = line.evaluate(s)
    expected = np.array([-1.0, 2.0]) + np.outer(s, [math.cos(-0.7), math.sin(-0.7)])
    np.testing.assert_allclose(point.position, expected, atol=1e-15)
    np.testing.assert_array_equal(point.heading, -0.7)
    np.testing.assert_array_equal(point.curvature, 0.0)
    assert line.end_pose() == pytest.approx((expected[-1, 0], expected[-1, 1], -0.7), abs=1e-15)


# --------------------------------------------------------------------------------------------------
# Derivatives vs finite differences
# --------------------------------------------------------------------------------------------------

SECTIONS_FOR_FD: list[Section] = [
    Line(length=2.0, start=(0.3, 0.1), heading=0.5),
    Arc(length=3.0, start=(1.0, 1.0), heading=-1.0, curvature=-0.7),
    Clothoid(length=5.0, start=(2.0, -1.0), heading=1.0, curvature_start=-1.0, curvature_end=1.5),
    Clothoid(length=12.0, heading=0.2, curvature_start=2.0, curvature_end=2.05),
    Clothoid(length=1.0, heading=0.0, curvature_start=0.0, curvature_end=0.3),
]


@pytest.mark.parametrize("section", SECTIONS_FOR_FD, ids=lambda sec: sec.kind)
def test_derivatives_match_finite_differences(section: Section) -> None:
    s = np.linspace(0.02, section.length - 0.02, 17) * np.ones(1)
    # First derivative, central difference, step 1e-4: truncation |P'''| d^2/6 <= ~1e-8 here
    # (|P'''| = sqrt(kappa'^2 + kappa^4) <= ~17), round-off ~eps |P| / d ~ 1e-11. Tolerance 1e-7.
    d = 1e-4
    plus, minus, mid = section.evaluate(s + d), section.evaluate(s - d), section.evaluate(s)
    tangent_fd = (plus.position - minus.position) / (2 * d)
    np.testing.assert_allclose(mid.tangent, tangent_fd, rtol=0.0, atol=1e-7)
    # Heading is quadratic and curvature linear in s: central differences are exact but for
    # round-off (~eps |h| / d ~ 1e-11). Tolerance 1e-8.
    np.testing.assert_allclose(
        mid.curvature, (plus.heading - minus.heading) / (2 * d), rtol=0.0, atol=1e-8
    )
    np.testing.assert_allclose(
        mid.dcurvature, (plus.curvature - minus.curvature) / (2 * d), rtol=0.0, atol=1e-8
    )
    # Second derivative of position, step 1e-3: truncation |P''''| d^2/12 <= ~1e-5 * 1e-1,
    # round-off ~eps |P| / d^2 ~ 1e-9. d2P/ds2 = kappa N. Tolerance 1e-5.
    d = 1e-3
    plus, minus = section.evaluate(s + d), section.evaluate(s - d)
    second_fd = (plus.position - 2 * mid.position + minus.position) / d**2
    np.testing.assert_allclose(mid.curvature[:, None] * mid.normal, second_fd, rtol=0.0, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(mid.tangent, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.sum(mid.tangent * mid.normal, axis=-1), 0.0, atol=1e-15)


# --------------------------------------------------------------------------------------------------
# Composite paths
# --------------------------------------------------------------------------------------------------

LONG_SPECS = [
    {"kind": "line", "length": 2.0},
    {"kind": "clothoid", "length": 1.0, "curvature_end": 0.5},
    {"kind": "arc", "length": 1.5, "curvature": 0.5},
    {"kind": "clothoid", "length": 1.2, "curvature_end": 0.0},
    {"kind": "line", "length": 1.0},
    {"kind": "clothoid", "length": 0.8, "curvature_end": -0.9},
    {"kind": "arc", "length": 2.0, "curvature": -0.9},
    {"kind": "clothoid", "length": 2.5, "curvature_end": 0.6},  # curvature changes sign
    {"kind": "clothoid", "length": 0.6, "curvature_end": 0.0},
    {"kind": "line", "length": 0.5},
]


def curvature_profile(specs: list[dict]) -> tuple[np.ndarray, list]:
    """Boundaries and per-section curvature laws, written from the specs (independent of paths)."""
    bounds, laws, kappa = [0.0], [], 0.0
    for spec in specs:
        length = spec["length"]
        if spec["kind"] == "line":
            k0 = k1 = 0.0
        elif spec["kind"] == "arc":
            k0 = k1 = spec["curvature"]
        else:
            k0, k1 = kappa, spec["curvature_end"]
        laws.append(lambda u, k0=k0, k1=k1, length=length: k0 + (k1 - k0) * u / length)
        bounds.append(bounds[-1] + length)
        kappa = k1
    return np.array(bounds), laws


def test_composite_matches_piecewise_ode_integration() -> None:
    start, h0 = (0.5, -2.0), 0.8
    path = CompositePath.chain(LONG_SPECS, start=start, heading=h0)
    bounds, laws = curvature_profile(LONG_SPECS)
    assert len(path.sections) == len(LONG_SPECS)
    np.testing.assert_allclose(path.boundaries, bounds, atol=1e-15)
    assert path.length == pytest.approx(bounds[-1], abs=1e-15)
    assert [sec.kind for sec in path.sections] == [spec["kind"] for spec in LONG_SPECS]
    state = (start[0], start[1], h0)
    for i, law in enumerate(laws):
        length = bounds[i + 1] - bounds[i]
        local = np.linspace(0.0, length, 5)
        truth = integrate_pose(law, length, local, state[:2], state[2])
        point = path.evaluate(bounds[i] + local[:-1])  # the last one belongs to section i + 1
        np.testing.assert_allclose(point.position, truth[:2, :-1].T, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(point.heading, truth[2, :-1], rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(point.curvature, law(local[:-1]), atol=1e-12)
        np.testing.assert_array_equal(point.section, i)
        state = tuple(truth[:, -1])
    end = path.evaluate(path.length)
    np.testing.assert_allclose([*end.position, end.heading], state, atol=1e-9)
    assert path.max_abs_curvature() == pytest.approx(0.9)


def test_composite_is_continuous_at_joints() -> None:
    path = CompositePath.chain(LONG_SPECS, heading=-0.3)
    joints = path.boundaries[1:-1]
    before, after = path.evaluate(joints - 1e-9), path.evaluate(joints + 1e-9)
    # Over 2e-9 m: position moves by 2e-9 m, heading by |kappa| 2e-9, curvature by |kappa'| 2e-9.
    jump = np.linalg.norm(after.position - before.position, axis=-1)
    np.testing.assert_array_less(jump, 2.5e-9)
    np.testing.assert_allclose(after.heading, before.heading, rtol=0.0, atol=1e-8)
    np.testing.assert_allclose(after.curvature, before.curvature, rtol=0.0, atol=1e-8)
    np.testing.assert_array_equal(after.section - before.section, 1)
    at = path.evaluate(path.boundaries)
    np.testing.assert_array_equal(at.section, [*range(len(LONG_SPECS)), len(LONG_SPECS) - 1])


def test_composite_evaluate_shapes() -> None:
    path = CompositePath.chain(LONG_SPECS)
    s = np.linspace(0.0, path.length, 12).reshape(3, 4)
    point = path.evaluate(s)
    assert isinstance(point, PathPoint)
    assert point.position.shape == (3, 4, 2)
    for name in ("s", "heading", "curvature", "dcurvature", "ddcurvature", "section"):
        assert getattr(point, name).shape == (3, 4)
    assert point.tangent.shape == point.normal.shape == (3, 4, 2)
    scalar = path.evaluate(3.3)
    assert scalar.position.shape == (2,)
    assert scalar.heading.shape == ()
    np.testing.assert_allclose(scalar.position, point.position.reshape(-1, 2)[3], atol=0.4)


def test_heading_offset_by_full_turn_is_accepted_and_unwrapped() -> None:
    arc = Arc(length=math.pi, curvature=1.0)  # half circle, ends at (0, 2) heading pi
    x, y, h = arc.end_pose()
    nxt = Arc(length=1.0, start=(x, y), heading=h - 2 * math.pi, curvature=1.0)
    path = CompositePath([arc, nxt])
    joint = path.boundaries[1]
    heading = path.evaluate([joint - 1e-9, joint + 1e-9]).heading
    assert heading[1] - heading[0] == pytest.approx(0.0, abs=1e-8)


def test_discontinuous_position_names_joint_and_jump() -> None:
    a = Line(length=1.0)
    b = Line(length=1.0, start=(1.0, 0.0))
    c = Line(length=1.0, start=(2.0, 0.0032))
    with pytest.raises(PathError) as info:
        CompositePath([a, b, c])
    message = str(info.value)
    assert "joint 2 (between sections 1 and 2)" in message
    assert "position jumps by 3.2e-03 m" in message
    assert info.value.key == "position"
    assert info.value.section == 2


def test_discontinuous_heading_and_curvature() -> None:
    arc = Arc(length=1.0, curvature=0.5)
    x, y, h = arc.end_pose()
    with pytest.raises(PathError, match=r"joint 1 .*heading jumps by 1\.0e-02 rad") as info:
        CompositePath([arc, Arc(length=1.0, start=(x, y), heading=h + 0.01, curvature=0.5)])
    assert info.value.key == "heading"
    with pytest.raises(PathError, match=r"joint 1 .*curvature jumps by -5\.0e-01 1/m") as info:
        CompositePath([arc, Line(length=1.0, start=(x, y), heading=h)])
    assert info.value.key == "curvature"
    # within tolerance: accepted
    CompositePath([arc, Line(length=1.0, start=(x, y), heading=h)], tol_curvature=0.6)


@pytest.mark.parametrize(
    ("specs", "section", "key"),
    [
        ([{"kind": "line", "length": 1.0}, {"kind": "spline", "length": 1.0}], 1, "kind"),
        ([{"length": 1.0}], 0, "kind"),
        ([{"kind": "line", "length": 1.0, "curvature": 0.0}], 0, "curvature"),
        ([{"kind": "line", "length": 1.0, "radius": 2.0}], 0, "radius"),
        ([{"kind": "line", "length": 1.0}, {"kind": "line"}], 1, "length"),
        ([{"kind": "line", "length": -1.0}], 0, "length"),
        ([{"kind": "line", "length": 0.0}], 0, "length"),
        ([{"kind": "line", "length": math.nan}], 0, "length"),
        ([{"kind": "line", "length": math.inf}], 0, "length"),
        ([{"kind": "line", "length": "2"}], 0, "length"),
        ([{"kind": "line", "length": True}], 0, "length"),
        ([{"kind": "clothoid", "length": 1.0, "curvature_end": math.nan}], 0, "curvature_end"),
        ([{"kind": "clothoid", "length": 1.0}], 0, "curvature_end"),
        (
            [{"kind": "clothoid", "length": 1.0, "curvature_start": 0.2, "curvature_end": 1.0}],
            0,
            "curvature_start",
        ),
        (
            [
                {"kind": "clothoid", "length": 1.0, "curvature_end": 0.5},
                {"kind": "arc", "length": 1.0, "curvature": 0.4},
            ],
            1,
            "curvature",
        ),
        ([{"kind": "arc", "length": 1.0, "curvature": 0.0}], 0, "curvature"),
        ([{"kind": "arc", "length": 1.0}], 0, "curvature"),
        (
            [
                {"kind": "line", "length": 1.0},
                {"kind": "clothoid", "length": 1.0, "curvature_end": 0.5},
                {"kind": "line", "length": 1.0},
            ],
            2,
            "curvature",
        ),
    ],
    ids=[
        "unknown kind",
        "missing kind",
        "key not for line",
        "unknown key",
        "missing length",
        "negative length",
        "zero length",
        "NaN length",
        "infinite length",
        "string length",
        "bool length",
        "NaN curvature_end",
        "missing curvature_end",
        "curvature_start mismatch",
        "arc curvature mismatch",
        "arc zero curvature",
        "arc missing curvature",
        "line after nonzero curvature",
    ],
)
def test_bad_specs_name_section_and_key(specs: list[dict], section: int, key: str) -> None:
    with pytest.raises(PathError) as info:
        CompositePath.chain(specs)
    assert info.value.section == section
    assert info.value.key == key
    assert f"section {section} '{key}'" in str(info.value)
    assert isinstance(info.value, InputError)
    assert isinstance(info.value, RobotnikError)


def test_chain_accepts_start_on_a_curve_and_empty_is_refused() -> None:
    path = CompositePath.chain(
        [{"kind": "arc", "length": 1.0, "curvature": 0.25}], heading=0.1, curvature=0.25
    )
    assert path.sections[0].curvature_start == 0.25
    with pytest.raises(PathError):
        CompositePath.chain([])
    with pytest.raises(PathError):
        CompositePath([])
    with pytest.raises(PathError) as info:
        CompositePath([Line(length=1.0), "line"])  # type: ignore[list-item]
    assert info.value.section == 1


@pytest.mark.parametrize(
    ("factory", "key"),
    [
        (lambda: Line(length=-2.0), "length"),
        (lambda: Line(length=1.0, start=(0.0, math.nan)), "start"),
        (lambda: Line(length=1.0, start=(0.0,)), "start"),
        (lambda: Line(length=1.0, heading=math.inf), "heading"),
        (lambda: Arc(length=1.0, curvature=0.0), "curvature"),
        (lambda: Clothoid(length=1.0, curvature_end=math.nan), "curvature_end"),
    ],
)
def test_bad_sections(factory, key: str) -> None:
    with pytest.raises(PathError) as info:
        factory()
    assert info.value.key == key


def test_out_of_range_is_refused() -> None:
    clothoid = Clothoid(length=2.0, curvature_start=0.1, curvature_end=0.5)
    for bad in (2.0 + 1e-6, -1e-6, [0.5, 3.0], math.nan):
        with pytest.raises(PathError) as info:
            clothoid.evaluate(bad)
        assert info.value.key == "s"
    # a tiny slack is clipped
    np.testing.assert_allclose(clothoid.evaluate(2.0 + 1e-12).position, clothoid.end_pose()[:2])
    assert clothoid.evaluate(-1e-12).s == 0.0
    path = CompositePath.chain(LONG_SPECS)
    for bad in (path.length + 1e-6, -0.1, np.array([1.0, np.inf])):
        with pytest.raises(PathError, match="'s'"):
            path.evaluate(bad)
