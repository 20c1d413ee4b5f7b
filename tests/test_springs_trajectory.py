"""The springs closure along a trajectory (issue 10): a 5 cm, 0.6 m cosine bump under the left
wheels, crossed straight at 0.3 m/s — velocities and accelerations against finite differences of
the positions, the force unknowns' rates against differences of the forces, every wheel on the
ground per yourdfpy, and the robot's response (roll to the right side, the loads moving)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from scipy.optimize import minimize_scalar
from test_cases import REPO_URDF, _fd_check

from robotnik_pin.core.spring_formulation import FORCE_COLUMNS
from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.motion.paths import Line
from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment, drive
from robotnik_pin.terrain.contact import SurfaceTerrain
from robotnik_pin.terrain.surfaces import CosineBump

BUMP = CosineBump(0.05, 0.6, 0.5, y_min=0.0, edge=0.1)


@pytest.fixture(scope="module")
def bump_run(robot):
    motion = drive(robot.params, Line(length=2.4), SpeedProfile([SpeedSegment(2.4)], speed=0.3),
                   terrain=SurfaceTerrain(BUMP))
    return motion, simulate(robot, motion, time_grid(7.5, 0.01), name="bump")


def test_the_springs_closure_is_chosen_on_terrain(bump_run):
    motion, tr = bump_run
    assert motion.suspension == "springs" and motion.plan.prescribed == ("x", "y", "phi")
    assert set(tr.modes) == {"b.1.2.2"}
    assert tr.q.shape[1] == 22 and tr.extra_names == FORCE_COLUMNS
    assert tr.residual.max() <= 1e-12
    assert tr.velocity_residual.max() <= 1e-12 and tr.acceleration_residual.max() <= 1e-12


def test_rates_match_finite_differences_of_the_positions(bump_run):
    _fd_check(bump_run[1])


def test_force_rates_match_finite_differences(bump_run):
    """The force unknowns' rates (v, a of f̂) against central differences of f̂ (truncation
    dt²/6·|f⃛| and dt²/12·|f⁗|, estimated from the solved accelerations)."""
    tr = bump_run[1]
    dt = tr.dt
    for j in range(15, 22):
        x, v, a = tr.q[:, j], tr.v[:, j - 1], tr.a[:, j - 1]
        fd1 = (x[2:] - x[:-2]) / (2 * dt)
        fd2 = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
        jerk = np.abs(np.gradient(a, dt)).max()
        snap = np.abs(np.gradient(np.gradient(a, dt), dt)).max()
        assert np.max(np.abs(fd1 - v[1:-1])) <= 4 * dt**2 / 6 * jerk + 1e-10, j
        assert np.max(np.abs(fd2 - a[1:-1])) <= 4 * dt**2 / 12 * snap + 1e-6, j


def test_every_wheel_touches_the_bump_per_yourdfpy(robot, bump_run):
    """yourdfpy places the wheels; the lowest rim point (bounded search per rim angle) lies on
    the bump to 1e-10 m."""
    tr = bump_run[1]
    urdf = yourdfpy.URDF.load(str(REPO_URDF), load_meshes=False)
    m = robot.model
    R = robot.wheel_radius
    for k in range(0, tr.t.size, 61):
        q = tr.q[k, :15]
        urdf.update_cfg({j: q[m.joints[m.getJointId(j)].idx_q] for j in urdf.actuated_joint_names})
        base = pin.XYZQUATToSE3(q[:7]).homogeneous
        for wheel in ("wheel_rr", "wheel_fr", "wheel_rl", "wheel_fl"):
            T = base @ urdf.get_transform(wheel, "base_link")

            def psi(beta, T=T):
                P = T @ np.array([R * np.cos(beta), 0.0, R * np.sin(beta), 1.0])
                return P[2] - float(BUMP.height(P[0], P[1]))

            best = min((minimize_scalar(psi, bounds=(b - 0.6, b + 0.6), method="bounded",
                                        options={"xatol": 1e-12}) for b in
                        np.linspace(0, 2 * np.pi, 11)[:-1]), key=lambda r: r.fun)
            assert abs(best.fun) <= 1e-10, (k, wheel, best.fun)


def test_the_robot_rides_the_bump(bump_run):
    """The left wheels climb: the chassis rolls to the right (ψ > 0: left side up, REP-103)
    while the front-left wheel is on the bump, the loads move, and Σλ stays within the bump's
    tilt of m·g (the normals lean by up to atan(π h/L) ≈ 15°: 1 − cos ≈ 3.4%)."""
    tr = bump_run[1]
    psi = tr.column("psi_1")
    assert psi.max() > 0.01 and abs(psi[0]) < 1e-9
    fz = tr.extra[:, :4]
    assert np.all(fz > 0.0)
    total = fz.sum(axis=1)
    assert np.abs(total / total[0] - 1.0).max() < 0.034
    z9 = tr.column("z_13") - tr.column("z_13")[0]  # the front-left contact point rises
    assert z9.max() == pytest.approx(0.05, abs=5e-3)


TERRAIN_EXAMPLES = ("case-e", "cross-slope-10deg", "rough-heightmap", "uphill-10deg")


@pytest.fixture(scope="module")
def terrain_runs(robot):
    from robotnik_pin.core.trajectory import run_scenario
    from robotnik_pin.motion.scenario import example_scenarios

    return {n: run_scenario(example_scenarios()[n], robot=robot) for n in TERRAIN_EXAMPLES}


@pytest.mark.parametrize("name", TERRAIN_EXAMPLES)
def test_shipped_terrain_scenarios(terrain_runs, name):
    """Each shipped terrain scenario: the springs closure, residuals ≤ 1e-12, the sections'
    modes (the terrain's surface letter), the contact points 10–17 on the surface to 1e-10 m,
    the chassis CM over the path, the rates against finite differences, every λ > 0."""
    sc, tr = terrain_runs[name]
    assert sc.motion().suspension == "springs"
    assert tr.residual.max() <= 1e-12
    assert tr.velocity_residual.max() <= 1e-12 and tr.acceleration_residual.max() <= 1e-12
    assert set(tr.modes) == set(sc.modes)
    assert {m[0] for m in sc.modes} == {sc.terrain.paper_surface}
    for i in range(10, 18):
        x, y, z = (tr.column(f"{c}_{i}") for c in "xyz")
        np.testing.assert_allclose(z, sc.terrain.height(x, y), atol=1e-10)
    s, _, _ = sc.profile.evaluate(tr.t)
    target = sc.path.evaluate(s).position
    np.testing.assert_allclose(np.column_stack([tr.column("x_1"), tr.column("y_1")]), target,
                               atol=1e-9)
    jumps = [sec.t_start for sec in sc.sections[1:]]
    bump = getattr(sc.terrain, "surface", None)
    if isinstance(bump, CosineBump):  # its profile is C³: x⁗ jumps where a tyre meets its ends
        for i in range(10, 14):
            x = tr.column(f"x_{i}")
            for edge in (bump.x_start, bump.x_start + bump.length):
                jumps += list(tr.t[np.nonzero(np.diff(np.sign(x - edge)))[0]])
    _fd_check_between(tr, np.array(jumps))
    assert np.all(tr.extra[:, :4] > 0.0)


def _fd_check_between(tr, jumps):
    """Central differences of every position column against its rate, on the samples whose
    stencils (±3 steps) stay clear of the times where s̈ jumps (section joints): truncation
    2·dt²/6·|x⃛| and 2·dt²/12·|x⁗| from the solved accelerations around each sample, plus
    the positions' noise (round-off and the Newton tolerance) over dt and dt²."""
    from robotnik_pin.core.points import COORDINATES, NUM_POINTS

    t, dt = tr.t, tr.dt
    k = np.arange(3, t.size - 3)
    if jumps.size:
        k = k[np.min(np.abs(t[k][:, None] - jumps[None, :]), axis=1) > 3.5 * dt]
    eps = np.finfo(float).eps
    for i in range(1, NUM_POINTS + 1):
        for c in COORDINATES:
            x, v, a = (tr.column(f"{p}{c}_{i}") for p in ("", "d", "dd"))
            jerk, snap = np.zeros_like(a), np.zeros_like(a)
            jerk[1:-1] = np.abs(a[2:] - a[:-2]) / (2 * dt)
            snap[1:-1] = np.abs(a[2:] - 2 * a[1:-1] + a[:-2]) / dt**2
            m3 = np.max([jerk[k - 1], jerk[k], jerk[k + 1]], axis=0)
            m4 = np.max([snap[k - 1], snap[k], snap[k + 1]], axis=0)
            noise = 64 * eps * (np.abs(x[k]) + 1.0) + 1e-12
            err1 = np.abs((x[k + 1] - x[k - 1]) / (2 * dt) - v[k])
            err2 = np.abs((x[k + 1] - 2 * x[k] + x[k - 1]) / dt**2 - a[k])
            assert np.all(err1 <= 2 * dt**2 / 6 * m3 + noise / dt), (tr.name, f"d{c}_{i}")
            assert np.all(err2 <= 2 * dt**2 / 12 * m4 + 4 * noise / dt**2), (tr.name,
                                                                              f"dd{c}_{i}")


def test_leaving_the_map_names_the_wheel_the_time_and_the_position(robot, tmp_path):
    """A heightmap over x ∈ [−1, 1.5] m, a path to x = 2.4 m: the front wheels leave it first,
    a TerrainError naming the wheel, the time and the position; nothing is written."""
    from robotnik_pin.cli import main
    from robotnik_pin.exceptions import TerrainError
    from robotnik_pin.motion.scenario import load_scenario

    np.save(tmp_path / "map.npy", np.zeros((21, 26)))
    (tmp_path / "off.toml").write_text(
        'name = "off"\n[terrain]\nkind = "heightmap"\nfile = "map.npy"\nx_min = -1.0\n'
        'x_max = 1.5\ny_min = -1.0\ny_max = 1.0\n[[section]]\nkind = "line"\nlength = 2.4\n'
        'speed = 0.5\n')
    sc = load_scenario(tmp_path / "off.toml")
    with pytest.raises(TerrainError, match=r"t = 2\.\d+ s: wheel [79]: a tyre's rim point at "
                                           r"\(x, y\) = \(1\.5"):
        simulate(robot, sc.motion(), sc.times())
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "off.toml"), "--out", str(out), "--quiet"]) == 2
    assert not out.exists() or not any(p.suffix in (".csv", ".png") for p in out.iterdir())


@pytest.mark.parametrize("bad", ["nan", "int", "inverted", "missing"])
def test_a_bad_heightmap_in_a_scenario_writes_nothing(tmp_path, bad):
    """A scenario with a NaN, integer, inverted or missing heightmap: exit 2 with the file
    and what is wrong on one line, and no output file."""
    from robotnik_pin.cli import main

    Z = np.zeros((11, 11))
    if bad == "nan":
        Z[3, 4] = np.nan
    np.save(tmp_path / "map.npy", Z.astype(int) if bad == "int" else Z)
    extents = "x_min = 1.0\nx_max = -1.0\n" if bad == "inverted" else "x_min = -1.0\nx_max = 3.0\n"
    file = "nothere.npy" if bad == "missing" else "map.npy"
    (tmp_path / "s.toml").write_text(
        f'name = "s"\n[terrain]\nkind = "heightmap"\nfile = "{file}"\n{extents}y_min = -1.0\n'
        'y_max = 1.0\n[[section]]\nkind = "line"\nlength = 1.0\nspeed = 0.5\n')
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(out), "--quiet"]) == 2
    assert not out.exists() or not list(out.iterdir())


def test_case_on_the_springs_from_the_command_line(tmp_path, capsys):
    """`robotnik-pin case C --suspension springs` writes case_C_springs.csv with the force
    columns (nothing of the paper's case_C files); with the paper's formulation it is refused."""
    import pandas as pd

    from robotnik_pin.cli import main

    assert main(["case", "C", "--suspension", "springs", "--duration", "1", "--out",
                 str(tmp_path), "--quiet"]) == 0
    assert "springs closure" in capsys.readouterr().out
    frame = pd.read_csv(tmp_path / "case_C_springs.csv")
    assert list(frame.columns[-len(FORCE_COLUMNS):]) == list(FORCE_COLUMNS) and len(frame) == 101
    assert not (tmp_path / "case_C.csv").exists()
    total = frame[[f"fz_{c}" for c in (10, 11, 12, 13)]].sum(axis=1)
    assert np.allclose(total, 55.8 * 9.81, rtol=1e-3)  # flat ground: Σλ ≈ m·g (the turn's
    # lateral forces tilt nothing: the normals are vertical)
    assert main(["case", "C", "--suspension", "springs", "--formulation", "paper", "--out",
                 str(tmp_path / "x")]) == 2
    assert "no springs" in capsys.readouterr().err


def test_a_wheel_lifting_off_stops_the_run_with_its_time(robot):
    """A cross slope past the tipping angle: LiftOffError naming the uphill wheels and t."""
    from robotnik_pin.core.statics import LiftOffError
    from robotnik_pin.terrain.planes import PlaneTerrain

    motion = drive(robot.params, Line(length=1.0), SpeedProfile([SpeedSegment(1.0)], 0.5),
                   terrain=PlaneTerrain.sloping(0.0, np.radians(58.0)))
    with pytest.raises(LiftOffError, match=r"t = 0 s: wheel 8 .* and wheel 9 .*lift off"):
        simulate(robot, motion, time_grid(1.0, 0.01))


@pytest.mark.parametrize("where", ["bump", "slope"])
def test_terrain_rolling_rows_against_finite_differences(robot, where):
    """The rear tyres' no-slip rows on terrain: A(q)·v against the velocity of the wheel's
    material point at the contact (central differences of its placement, point fixed in the
    wheel) dotted with the heading t = unit(a × n), and γ against −d/dτ[A(q ⊕ τv)·v]."""
    from robotnik_pin.core.constraints import ContactConstraint
    from robotnik_pin.core.kinematics import Kinematics
    from robotnik_pin.core.wheel_rows import TerrainRollingConstraint
    from robotnik_pin.terrain.planes import PlaneTerrain

    terrain = (SurfaceTerrain(BUMP) if where == "bump" else PlaneTerrain.sloping(0.2, -0.1))
    rows = TerrainRollingConstraint(robot, ContactConstraint(robot, terrain))
    rng = np.random.default_rng(7)
    m, d = robot.model, robot.data
    for _ in range(3):
        q = robot.rest_configuration()
        q[:3] = (0.6 + rng.uniform(-0.1, 0.1), 0.1 * rng.normal(), 0.26)
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.normal(0, 0.05, 3))).coeffs()
        for c in robot.corners:
            q[c.rocker_q] = rng.uniform(-0.3, 0.3)
            q[c.wheel_q] = rng.uniform(-5, 5)
        v = rng.normal(0, 0.5, robot.nv)
        kin = Kinematics(robot).update(q)
        J = rows.jacobian(kin, None)
        geo = rows.contact._geometry(kin)
        h = 1e-6
        for j, corner in enumerate((robot.corners[0], robot.corners[2])):
            A = geo.point[2 * j]
            pin.framesForwardKinematics(m, d, q)
            local = d.oMf[corner.wheel_frame].actInv(A)
            moved = []
            for e in (1, -1):
                pin.framesForwardKinematics(m, d, pin.integrate(m, q, e * h * v))
                moved.append(d.oMf[corner.wheel_frame].act(local))
            vmat = (moved[0] - moved[1]) / (2 * h)
            n = terrain.normal(A[0], A[1])
            t = np.cross(kin.axis, n)
            t /= np.linalg.norm(t)
            assert J[j] @ v == pytest.approx(vmat @ t, abs=1e-8)
        hh = 1e-5

        def Av(tau, q=q, v=v):
            k2 = Kinematics(robot).update(pin.integrate(m, q, tau * v))
            return rows.jacobian(k2, None) @ v

        drift = (Av(hh) - Av(-hh)) / (2 * hh)
        kin = Kinematics(robot).update(q)
        kin.update_velocity(v)
        np.testing.assert_allclose(rows.gamma(kin, None), -drift, atol=1e-6)
        assert np.abs(drift[:2]).max() > 1e-3


def test_wheel_driven_up_a_slope_rolls_along_the_surface(robot):
    """Constant encoder rates ω on a 10° uphill plane, on the springs: the rear tyres roll on
    the surface, so the chassis climbs at R·ω along the slope — ẋ = R·ω·cos β, ż = R·ω·sin β —
    straight (y = 0, yaw 0), residuals at the tolerance."""
    import math

    import robotnik_pin as rp
    from robotnik_pin.terrain.planes import PlaneTerrain

    beta, w = math.radians(10.0), 3.0
    motion = rp.WheelDrivenMotion(robot.params, rp.PolynomialInputs([0, w], [0, w]),
                                  terrain=PlaneTerrain.sloping(beta))
    assert motion.suspension == "springs" and motion.plan.prescribed == ()
    tr = simulate(robot, motion, time_grid(1.0, 0.01))
    R = robot.wheel_radius
    np.testing.assert_allclose(tr.column("dx_1"), R * w * math.cos(beta), rtol=1e-10)
    np.testing.assert_allclose(tr.column("dz_1"), R * w * math.sin(beta), rtol=1e-9)
    np.testing.assert_allclose(tr.column("x_1") - tr.column("x_1")[0],
                               R * w * math.cos(beta) * tr.t, atol=1e-9)
    assert np.abs(tr.column("y_1")).max() < 1e-12 and np.abs(tr.column("phi_1")).max() < 1e-12
    assert tr.residual.max() <= 1e-12 and tr.extra[:, [4, 6]].sum(axis=1) == pytest.approx(
        55.8 * 9.81 * math.sin(beta), rel=1e-9)  # the driven wheels hold the robot on the slope


def test_wheel_driven_over_the_bump_rates_are_derivatives(robot):
    """A turning wheel-driven run over the bump on the springs: v and a against central
    differences of the configurations (pin.difference) and of the force unknowns."""
    import robotnik_pin as rp

    inputs = rp.PolynomialInputs([0.0, 3.0, 0.2], [0.0, 2.6, 0.1])
    motion = rp.WheelDrivenMotion(robot.params, inputs, terrain=SurfaceTerrain(BUMP),
                                  start=(0.2, 0.0, 0.0))
    dt = 2e-3
    tr = simulate(robot, motion, time_grid(1.6, dt))
    m = robot.model
    assert tr.residual.max() <= 1e-12
    for k in (150, 400, 700):
        vd = pin.difference(m, tr.q[k - 1, :15], tr.q[k + 1, :15]) / (2 * dt)
        np.testing.assert_allclose(vd, tr.v[k, :14], atol=2e-5)
        fd = (tr.q[k + 1, 15:] - tr.q[k - 1, 15:]) / (2 * dt)
        np.testing.assert_allclose(fd, tr.v[k, 14:], atol=2e-5)
        ad = (tr.v[k + 1] - tr.v[k - 1]) / (2 * dt)
        np.testing.assert_allclose(ad, tr.a[k], atol=5e-4)
    psi = tr.column("psi_1")
    assert psi.max() > 0.01  # the left wheels climbed the bump


def test_drive_a_wheel_log_over_a_terrain_file(tmp_path, capsys):
    """`robotnik-pin drive LOG.csv --terrain TERRAIN.toml`: the wheel-driven mode on the springs
    over the file's terrain, the force columns in the CSV; a bad terrain file writes nothing."""
    import math

    import pandas as pd

    from robotnik_pin.cli import main

    t = np.linspace(0.0, 1.0, 11)
    pd.DataFrame({"t": t, "omega_6": 3.0, "omega_8": 3.0}).to_csv(tmp_path / "log.csv",
                                                                  index=False)
    (tmp_path / "slope.toml").write_text('[terrain]\nkind = "plane"\nslope = 0.1\n')
    assert main(["drive", str(tmp_path / "log.csv"), "--terrain", str(tmp_path / "slope.toml"),
                 "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert "on the springs" in capsys.readouterr().out
    frame = pd.read_csv(tmp_path / "out" / "log.csv")
    assert list(frame.columns[-len(FORCE_COLUMNS):]) == list(FORCE_COLUMNS)
    np.testing.assert_allclose(frame["dx_1"], 0.11 * 3.0 * math.cos(0.1), rtol=1e-9)
    (tmp_path / "bad.toml").write_text('[terrain]\nkind = "plane"\nslope = 2.0\n')
    assert main(["drive", str(tmp_path / "log.csv"), "--terrain", str(tmp_path / "bad.toml"),
                 "--out", str(tmp_path / "out2"), "--quiet"]) == 2
    assert "slope" in capsys.readouterr().err and not (tmp_path / "out2").exists()
