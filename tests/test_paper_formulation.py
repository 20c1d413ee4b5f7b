"""Tests of the paper's 102-variable formulation (robotnik_pin.paper.formulation).

Independent checks: the analytic Φ_q, Φ_t and Φ̇_q·q̇ against central finite differences of Φ and
Φ_q; the solved trajectories against the Pinocchio formulation (a different set of coordinates,
constraints and solvers); the velocities and accelerations against finite differences of the
solved positions; Newton's quadratic convergence. The rank analysis and the system as printed are
tested in tests/test_paper_analysis.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from robotnik_pin.core.trajectory import csv_columns, simulate, time_grid
from robotnik_pin.exceptions import ConvergenceError, GroundReachError, InputError, ModeError
from robotnik_pin.motion.modes import PathMotion, PolynomialInputs
from robotnik_pin.motion.paths import Clothoid, Line
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import (
    DOF_INDICES,
    GROUPS,
    NUM_EQUATIONS,
    NUM_VARIABLES,
    ROW_NAMES,
    VARIABLE_NAMES,
    PaperFormulation,
    simulate_paper,
    variable_index,
    variable_names,
)
from robotnik_pin.robot.model import load_robot

DURATION = 1.0  # s
DT = 0.01  # s
FD_REL_TOL = 1e-7  # finite-difference checks: |analytic − FD| ≤ 1e-7 · max(1, |analytic|max)
AGREE_TOL = 1e-9  # paper vs Pinocchio formulation, every CSV column, every configuration


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def clothoid_motion(params, duration: float = DURATION) -> PathMotion:
    """Traction with jerk on a clothoid: pitch and roll targets vary in time (Φ_t ≠ 0).

    G travels s(t) = v t + A t²/2 + J t³/6 along κ(s) = c·s; the inputs follow exactly from
    R(θ6 + θ8)/2 = s and R(θ6 − θ8)/a = heading(s) − heading(0) = c s²/2.
    """
    v, acc, jerk, c = 0.5, 0.3, 0.2, 0.5
    R, a = params.wheel_radius, params.track
    s = Polynomial([0.0, v, acc / 2, jerk / 6])
    s2 = s * s
    th6 = s / R + (a * c / (4 * R)) * s2
    th8 = s / R - (a * c / (4 * R)) * s2
    length = float(s(duration)) + 0.5
    path = Clothoid(length=length, curvature_start=0.0, curvature_end=c * length)
    return PathMotion(params, path, PolynomialInputs(list(th6.coef), list(th8.coef)))


def motion_for(name: str, params) -> PathMotion:
    if name == "clothoid":
        return clothoid_motion(params)
    return case_motion(name, params, duration=DURATION).motion


@pytest.fixture(scope="module")
def solved(robot):
    """Both formulations on cases A, B, C and the clothoid motion, 1 s at dt = 0.01 s."""
    times = time_grid(DURATION, DT)
    out = {}
    for name in ("A", "B", "C", "clothoid"):
        motion = motion_for(name, robot.params)
        out[name] = (motion, simulate_paper(robot, motion, times, name=name),
                     simulate(robot, motion, times, name=name))
    return out


# ------------------------------------------------------------------------------------------------
# Structure
# ------------------------------------------------------------------------------------------------


def test_counts_and_layout(robot):
    assert [(g.key, g.count) for g in GROUPS] == [("a", 40), ("b", 24), ("c", 16), ("d", 16),
                                                  ("e", 4)]
    assert sum(g.count for g in GROUPS) == NUM_EQUATIONS == 100
    assert NUM_VARIABLES == 102 == len(VARIABLE_NAMES)
    assert [g.rows for g in GROUPS] == [(1, 40), (41, 64), (65, 80), (81, 96), (97, 100)]
    assert len(set(ROW_NAMES)) == NUM_EQUATIONS
    # the DOF: θ of points 6 and 8 (the brief's "q[31], q[43]" are y6 and y8)
    assert DOF_INDICES == (34, 46)
    assert VARIABLE_NAMES[34] == "theta_6" and VARIABLE_NAMES[46] == "theta_8"
    assert VARIABLE_NAMES[31] == "y_6" and VARIABLE_NAMES[43] == "y_8"
    assert variable_index(17, "psi") == 101
    with pytest.raises(InputError):
        variable_index(18, "x")


def test_variable_names():
    """The 102 names, point-major x, y, z, φ, θ, ψ: the position columns of the CSV, in order."""
    names = variable_names()
    positions = [c for c in csv_columns()[1:] if not c.startswith("d")]
    assert names == positions and len(names) == NUM_VARIABLES == len(set(names))
    assert names[:7] == ["x_1", "y_1", "z_1", "phi_1", "theta_1", "psi_1", "x_2"]
    assert names[-1] == "psi_17"
    assert [names[i] for i in DOF_INDICES] == ["theta_6", "theta_8"]
    for i, name in enumerate(names):
        coord, point = name.rsplit("_", 1)
        assert variable_index(int(point), coord) == i


def test_roundoff_stall_is_a_convergence_error(robot):
    """tol = 1e-17 without the scale term: Newton stalls at ~1e-16 on rows of O(1) metres.

    A ConvergenceError that says round-off and names the rows, not a GroundReachError; with the row
    scales (the default) the same tolerance is met.
    """
    spec = case_motion("C", robot.params, duration=DURATION)
    pf = PaperFormulation(robot, spec.motion)
    guess = pf.initial_guess(0.5)
    with pytest.raises(ConvergenceError) as err:
        pf.solve_position(guess, 0.5, tol=1e-17, roundoff=0.0, raise_on_failure=True)
    assert not isinstance(err.value, GroundReachError)
    msg = str(err.value)
    assert "stalled at the round-off level of rows" in msg and "cannot reach" not in msg
    assert err.value.rows and all(r in ROW_NAMES and r in msg for r in err.value.rows)
    assert np.max(np.abs(pf.residual(err.value.q, 0.5))) < 1e-15
    assert pf.solve_position(guess, 0.5, tol=1e-17, raise_on_failure=True).converged


def test_row_scale_grows_with_the_distance(robot):
    """Rows that subtract positions or spins scale with them; the axes rows stay O(1)."""
    spec = case_motion("A", robot.params, duration=1000.0)
    pf = PaperFormulation(robot, spec.motion)
    t = 900.0
    q = pf.solve_position(pf.initial_guess(t), t, raise_on_failure=True).q
    sc = pf.row_scale(q, t)
    x1, theta = robot.params.wheel_radius * 6.0 * t, 6.0 * t  # closed forms of case A
    row = {n: i for i, n in enumerate(ROW_NAMES)}
    assert 2 * x1 <= sc[row["revolute_C2_x"]] <= 2 * x1 + 2.0  # x1 + x2 + rotated vectors
    assert 2 * theta <= sc[row["rolling_7"]] <= 2 * theta + 1e-9  # θ7 + θ6
    assert 2 * theta <= sc[row["tyre_10_theta"]] <= 2 * theta + 1e-9  # θ6 − θ of point 10
    assert sc[row["revolute_B6_axis1"]] <= 2.0


def test_geometry_comes_from_the_model(robot):
    pf = PaperFormulation(robot, case_motion("A", robot.params, duration=DURATION).motion)
    p = robot.params
    np.testing.assert_allclose(pf.rocker_length, p.rocker_length, rtol=1e-12)
    np.testing.assert_allclose(pf._cCr, [[p.rocker_length / 2, 0, 0]] * 4, atol=1e-15)
    np.testing.assert_allclose(pf._bBr, [[-p.rocker_length / 2, 0, 0]] * 4, atol=1e-15)
    np.testing.assert_allclose(pf._kC1, [[0, 1, 0]] * 4, atol=1e-15)
    assert pf.radius == robot.wheel_radius


# ------------------------------------------------------------------------------------------------
# Derivatives against finite differences
# ------------------------------------------------------------------------------------------------


def _near_solution(pf: PaperFormulation, t: float, seed: int) -> np.ndarray:
    q = pf.solve_position(pf.initial_guess(t), t, max_iterations=40, raise_on_failure=True).q
    rng = np.random.default_rng(seed)
    q = q + 0.1 * rng.standard_normal(NUM_VARIABLES)
    q[list(DOF_INDICES)] += 0.1 * rng.standard_normal(2)  # s(q) ≠ s(t): the path is evaluated
    return q


def _fd_jacobian(pf: PaperFormulation, q: np.ndarray, t: float, h: float = 1e-6) -> np.ndarray:
    J = np.zeros((NUM_EQUATIONS, NUM_VARIABLES))
    for j in range(NUM_VARIABLES):
        dq = np.zeros(NUM_VARIABLES)
        dq[j] = h
        J[:, j] = (pf.residual(q + dq, t) - pf.residual(q - dq, t)) / (2 * h)
    return J


@pytest.mark.parametrize("name", ["C", "clothoid"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobian_against_finite_differences(robot, name, seed):
    pf = PaperFormulation(robot, motion_for(name, robot.params))
    t = 0.6
    q = _near_solution(pf, t, seed)
    J = pf.jacobian(q, t)
    Jfd = _fd_jacobian(pf, q, t)
    err = np.max(np.abs(J - Jfd))
    print(f"{name} seed {seed}: max |Φ_q − FD| = {err:.2e}")
    assert err <= FD_REL_TOL * max(1.0, np.max(np.abs(J)))
    assert np.count_nonzero(J) > 300  # not a trivially sparse/zero Jacobian


SOLVE_REL_TOL = 1e-12  # elimination of points 10..17 against the dense 100 × 100 solve


@pytest.mark.parametrize("name", ["C", "clothoid"])
@pytest.mark.parametrize("seed", [0, 1])
def test_elimination_solve_matches_dense_solve(robot, name, seed):
    """The 52 × 52 solve with points 10..17 eliminated gives the solution of the full reduced
    100 × 100 system (numpy.linalg.solve), for right-hand sides nonzero in every row."""
    pf = PaperFormulation(robot, motion_for(name, robot.params))
    t = 0.6
    q = _near_solution(pf, t, seed)
    J = pf.jacobian(q, t)
    dof, dep = list(DOF_INDICES), [i for i in range(NUM_VARIABLES) if i not in DOF_INDICES]
    rng = np.random.default_rng(10 + seed)
    b, known = rng.standard_normal(NUM_EQUATIONS), rng.standard_normal(2)
    truth = np.empty(NUM_VARIABLES)
    truth[dof] = known
    truth[dep] = np.linalg.solve(J[:, dep], b - J[:, dof] @ known)
    jac = pf._jac_of_full(J[None])
    np.testing.assert_array_equal(pf._full(jac.vals)[0], J)
    lus, rcond = pf._factor_block(jac, np.array([True]))
    assert lus[0] is not None and rcond[0] > 1e-8
    x = pf._reduced_solve(jac, lus, b[None], known[None])[0]
    err = np.max(np.abs(x - truth))
    print(f"{name} seed {seed}: max |x − dense| = {err:.2e} (|x| ≤ {np.max(np.abs(truth)):.2e})")
    assert err <= SOLVE_REL_TOL * max(1.0, np.max(np.abs(truth)))
    assert np.max(np.abs(J @ x - b)) <= SOLVE_REL_TOL * max(1.0, np.max(np.abs(b)))


def test_solve_velocity_matches_dense_solve(robot):
    """solve_velocity (elimination) against numpy.linalg.solve of eq. 30 with the full Φ_q."""
    pf = PaperFormulation(robot, motion_for("C", robot.params))
    t = 0.6
    q = pf.solve_position(pf.initial_guess(t), t, max_iterations=40, raise_on_failure=True).q
    J = pf.jacobian(q, t)
    dof, dep = list(DOF_INDICES), [i for i in range(NUM_VARIABLES) if i not in DOF_INDICES]
    rates = pf.dof(t)[1]
    truth = np.empty(NUM_VARIABLES)
    truth[dof] = rates
    truth[dep] = np.linalg.solve(J[:, dep], -pf.phi_t(q, t) - J[:, dof] @ rates)
    v = pf.solve_velocity(q, t).v
    assert np.max(np.abs(v - truth)) <= SOLVE_REL_TOL * max(1.0, np.max(np.abs(truth)))


def test_phi_t_against_finite_differences(robot):
    pf = PaperFormulation(robot, clothoid_motion(robot.params))
    t, h = 0.6, 1e-5
    q = _near_solution(pf, t, 3)
    fd = (pf.residual(q, t + h) - pf.residual(q, t - h)) / (2 * h)
    pt = pf.phi_t(q, t)
    print("Φ_t rows ≠ 0:", {ROW_NAMES[i]: pt[i] for i in np.nonzero(pt)[0]})
    assert np.max(np.abs(pt)) > 1e-3  # the clothoid motion is rheonomic
    assert np.max(np.abs(pt - fd)) <= FD_REL_TOL


@pytest.mark.parametrize("name", ["C", "clothoid"])
def test_quadratic_term_against_finite_differences(robot, solved, name):
    """Φ̇_q·q̇ (analytic) against the central difference of Φ_q along q̇, on solved states."""
    motion, tr, _ = solved[name]
    pf = PaperFormulation(robot, motion)
    for k in (10, 55, 100):
        t, q, qd = tr.t[k], tr.q[k], tr.v[k]
        h = 1e-6 / np.max(np.abs(qd))
        Jdot = (pf.jacobian(q + h * qd, t) - pf.jacobian(q - h * qd, t)) / (2 * h)
        ref = Jdot @ qd
        got = pf.quadratic_term(q, qd, t)
        assert np.max(np.abs(got - ref)) <= FD_REL_TOL * max(1.0, np.max(np.abs(got)))


@pytest.mark.parametrize("seed", [0, 1])
def test_quadratic_term_random_state(robot, seed):
    """Φ̇_q·q̇ against the difference of Φ_q along q̇, at a random q and a random q̇."""
    pf = PaperFormulation(robot, clothoid_motion(robot.params))
    t = 0.6
    q = _near_solution(pf, t, 10 + seed)
    qd = np.random.default_rng(seed).standard_normal(NUM_VARIABLES)
    h = 1e-6
    ref = (pf.jacobian(q + h * qd, t) - pf.jacobian(q - h * qd, t)) / (2 * h) @ qd
    got = pf.quadratic_term(q, qd, t)
    assert np.max(np.abs(got - ref)) <= FD_REL_TOL * max(1.0, np.max(np.abs(got)))


def test_gamma_against_finite_differences_of_velocity(robot):
    """Φ_q·q̈_FD − γ = 0, q̈_FD from velocities solved at t ± h (clothoid: Φ_t, Φ_tt ≠ 0)."""
    pf = PaperFormulation(robot, clothoid_motion(robot.params))
    t, h = 0.6, 1e-5
    qs = {}
    for tt in (t - h, t, t + h):
        q = pf.solve_position(pf.initial_guess(tt), tt, max_iterations=40,
                              raise_on_failure=True).q
        qs[tt] = (q, pf.solve_velocity(q, tt).v)
    q, qd = qs[t]
    qdd_fd = (qs[t + h][1] - qs[t - h][1]) / (2 * h)
    qd_fd = (qs[t + h][0] - qs[t - h][0]) / (2 * h)
    acc = pf.solve_acceleration(q, qd, t)
    g = pf.gamma(q, qd, t)
    J = pf.jacobian(q, t)
    print(f"|Φ_q q̈_FD − γ|∞ = {np.max(np.abs(J @ qdd_fd - g)):.2e}, "
          f"|q̈ − q̈_FD|∞ = {np.max(np.abs(acc.a - qdd_fd)):.2e}")
    assert np.max(np.abs(qd - qd_fd)) < 1e-8
    assert np.max(np.abs(J @ qdd_fd - g)) < 1e-6
    assert np.max(np.abs(acc.a - qdd_fd)) < 1e-6 * max(1.0, np.max(np.abs(acc.a)))
    assert acc.residual_norm < 1e-12


@pytest.mark.parametrize("name", ["A", "B", "C", "clothoid"])
def test_trajectory_rates_against_finite_differences(solved, name):
    """The solved q̇, q̈ against central differences of the solved q and q̇ (error O(dt²)).

    The truncation error is dt²/6 times the third derivative; the largest is in the clothoid
    motion's rocker pitch at the onset of the jerk (7e-4, and 2e-4 at dt = 0.005 s).
    """
    _, tr, _ = solved[name]
    vd = (tr.q[2:] - tr.q[:-2]) / (2 * DT)
    ad = (tr.v[2:] - tr.v[:-2]) / (2 * DT)
    assert np.max(np.abs(vd - tr.v[1:-1])) < 10 * DT**2
    assert np.max(np.abs(ad - tr.a[1:-1])) < 10 * DT**2


# ------------------------------------------------------------------------------------------------
# Solutions
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_residual_zero_at_every_configuration(robot, solved, name):
    motion, tr, _ = solved[name]
    pf = PaperFormulation(robot, motion)
    worst = max(np.max(np.abs(pf.residual(q, t))) for t, q in zip(tr.t, tr.q, strict=True))
    print(f"case {name}: max ‖Φ‖∞ = {worst:.2e}, solver summary {tr.solver_summary()}")
    assert worst <= 1e-10
    assert np.max(tr.residual) <= 1e-10
    assert np.max(tr.velocity_residual) <= 1e-10 and np.max(tr.acceleration_residual) <= 1e-10


@pytest.mark.parametrize("name", ["A", "B", "C", "clothoid"])
def test_agrees_with_pinocchio_formulation(solved, name):
    _, paper, pino = solved[name]
    a, b = paper.to_csv_frame(), pino.to_csv_frame()
    assert list(a.columns) == csv_columns() == list(b.columns)
    diff = (a - b).abs().max()
    print(f"{name}: max |paper − Pinocchio| = {diff.max():.2e} ({diff.idxmax()})")
    assert diff.max() <= AGREE_TOL
    assert list(paper.modes) == list(pino.modes)
    assert np.array_equal(paper.sections, pino.sections)


def test_agrees_with_pinocchio_case_d(robot):
    """Case D's first 7 s: lines and curves, traction, constant speed, clothoid joints."""
    spec = case_motion("D", robot.params, duration=7.0)
    times = spec.times(DT)
    paper = simulate_paper(robot, spec.motion, times)
    pino = simulate(robot, spec.motion, times)
    diff = (paper.to_csv_frame() - pino.to_csv_frame()).abs().max()
    print(f"D (7 s, modes {sorted(set(paper.modes))}): max |paper − Pinocchio| = "
          f"{diff.max():.2e} ({diff.idxmax()}), max ‖Φ‖∞ = {paper.residual.max():.1e}")
    assert len(set(paper.modes)) >= 4
    assert diff.max() <= AGREE_TOL
    assert paper.residual.max() <= 1e-10


@pytest.mark.parametrize(("name", "dt"), [("C", 0.25), ("D", 0.2)])
def test_agrees_with_pinocchio_at_large_time_steps(robot, name, dt):
    """At large steps the block predictor reaches back up to 16·dt: the blocks shrink where
    Newton needs three steps or more, and the result still agrees with the Pinocchio formulation
    (every CSV column, every configuration) to 1e-9."""
    spec = case_motion(name, robot.params)
    times = spec.times(dt)
    paper = simulate_paper(robot, spec.motion, times)
    pino = simulate(robot, spec.motion, times)
    diff = (paper.to_csv_frame() - pino.to_csv_frame()).abs().max()
    print(f"{name} at dt = {dt} s: max |paper − Pinocchio| = {diff.max():.2e}, iterations "
          f"{paper.iterations[1:].mean():.2f} on average, at most {paper.iterations.max()}")
    assert diff.max() <= AGREE_TOL
    assert paper.iterations.max() <= 8


def test_path_state_from_sample_matches_the_path(robot):
    """The fast path (G, heading, κ, κ′ from the motion sample) equals evaluating the path."""
    spec = case_motion("D", robot.params)
    pf = PaperFormulation(robot, spec.motion)
    for t in np.linspace(0.0, spec.duration, 23):
        sm = pf.sample(float(t))
        q = np.zeros(NUM_VARIABLES)
        q[list(DOF_INDICES)] = sm.wheel_angles
        fast = pf._path_state(q, sm)
        P = spec.motion.path.evaluate(min(max(fast.s, 0.0), spec.motion.path.length))
        np.testing.assert_allclose(fast.G, np.asarray(P.position).reshape(2), atol=1e-12)
        assert abs(fast.heading - float(P.heading)) < 1e-12
        assert abs(fast.kappa - float(P.curvature)) < 1e-12
        assert abs(fast.dkappa - float(P.dcurvature)) < 1e-12


def test_trajectory_layout(solved):
    _, tr, _ = solved["C"]
    N = tr.t.size
    assert tr.q.shape == tr.v.shape == tr.a.shape == (N, 102)
    assert tr.table.shape == (N, 3, 17, 6)
    np.testing.assert_array_equal(tr.table[:, 0].reshape(N, -1), tr.q)
    np.testing.assert_array_equal(tr.table[:, 2].reshape(N, -1), tr.a)
    assert len(tr.newton_history) == N and tr.name == "C"
    assert set(tr.modes) == {"a.2.2"}
    # angles are variables: the wheel spin is continuous, θ6 = θ̇6 t
    th6 = tr.column("theta_6")
    np.testing.assert_allclose(th6, tr.column("dtheta_6") * tr.t, rtol=1e-12, atol=1e-12)


def test_newton_converges_quadratically(robot, solved):
    motion, tr, _ = solved["C"]
    pf = PaperFormulation(robot, motion)
    t, q = tr.t[50], tr.q[50]
    rng = np.random.default_rng(7)
    guess = q + 1e-2 * rng.standard_normal(NUM_VARIABLES)
    res = pf.solve_position(guess, t, raise_on_failure=True)
    e = res.history
    print("‖Φ‖∞ per iteration:", " → ".join(f"{x:.2e}" for x in e))
    assert res.converged and res.iterations <= 6
    assert np.max(np.abs(res.q - q)) < 1e-12
    steps = [(e[k], e[k + 1]) for k in range(len(e) - 1) if e[k + 1] > 1e-13]
    assert len(steps) >= 2
    for ek, ek1 in steps:
        assert ek1 <= 10.0 * ek * ek, (ek, ek1)


def test_solve_step_satisfies_the_three_problems(robot, solved):
    """PaperFormulation.solve from a perturbed guess: Φ = 0, Φ_q·q̇ + Φ_t = 0 and Φ_q·q̈ = γ,
    each checked with the public Φ, Φ_q, Φ_t and γ at the result; the DOF are the inputs, and
    the points are where the Pinocchio formulation puts them (1e-9)."""
    motion, tr, pino = solved["C"]
    pf = PaperFormulation(robot, motion)
    k = 40
    t = float(tr.t[k])
    guess = tr.q[k] + 1e-4 * np.random.default_rng(3).standard_normal(NUM_VARIABLES)
    step = pf.solve(guess, motion.sample(t))
    q, v, a = step.position.q, step.velocity.v, step.acceleration.a
    J = pf.jacobian(q, t)
    assert step.position.converged and step.position.iterations >= 1
    assert np.max(np.abs(pf.residual(q, t))) <= 1e-11
    assert np.max(np.abs(J @ v + pf.phi_t(q, t))) <= 1e-11
    assert np.max(np.abs(J @ a - pf.gamma(q, v, t))) <= 1e-10
    np.testing.assert_array_equal(step.position.jacobian, J)
    np.testing.assert_allclose(pf.dof(t), [q[list(DOF_INDICES)], v[list(DOF_INDICES)],
                                           a[list(DOF_INDICES)]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(q.reshape(17, 6)[:, :3], pino.table[k, 0, :, :3], rtol=0,
                               atol=AGREE_TOL)
    assert step.rocker_angles.shape == (4,)
    with pytest.raises(InputError):
        pf.solve(guess, t)
    with pytest.raises(InputError):
        pf.solve(guess[:-1], motion.sample(t))


def test_solve_block_satisfies_the_three_problems(robot, solved):
    """A block of 8 configurations solved at once (PaperFormulation.solve_block), from guesses
    perturbed by different amounts: each satisfies Φ = 0, Φ_q·q̇ + Φ_t = 0 and Φ_q·q̈ = γ,
    checked one by one with the public single-configuration Φ, Φ_q, Φ_t and γ, and its points
    are where the Pinocchio formulation puts them (1e-9)."""
    motion, tr, pino = solved["clothoid"]
    pf = PaperFormulation(robot, motion)
    k0, m = 30, 8
    grid = motion.sample_grid(tr.t)
    rng = np.random.default_rng(5)
    sizes = np.array([0.0, 1e-9, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2])[:, None]
    guesses = tr.q[k0:k0 + m] + sizes * rng.standard_normal((m, NUM_VARIABLES))
    block = pf.solve_block(guesses, grid, k0, jacobians=True)
    r = block.rates
    assert block.positions[0].iterations == 0
    assert all(p.iterations >= 1 for p in block.positions[2:])
    for i, pos in enumerate(block.positions):
        t = float(tr.t[k0 + i])
        J = pf.jacobian(pos.q, t)
        assert np.max(np.abs(pf.residual(pos.q, t))) <= 1e-11
        assert np.max(np.abs(J @ r.v[i] + pf.phi_t(pos.q, t))) <= 1e-11
        assert np.max(np.abs(J @ r.a[i] - pf.gamma(pos.q, r.v[i], t))) <= 1e-10
        np.testing.assert_allclose(r.jacobian[i], J, rtol=0, atol=1e-14)
        np.testing.assert_allclose(pos.q.reshape(17, 6)[:, :3], pino.table[k0 + i, 0, :, :3],
                                   rtol=0, atol=AGREE_TOL)
        np.testing.assert_allclose(r.v[i].reshape(17, 6), pino.table[k0 + i, 1], rtol=0,
                                   atol=AGREE_TOL)
    assert r.rocker_angles.shape == (m, 4)
    with pytest.raises(InputError):
        pf.solve_block(guesses[:, :-1], grid, k0)
    with pytest.raises(InputError):
        pf.solve_block(guesses, grid, tr.t.size - 4)  # the grid has 4 rows left, not 8
    with pytest.raises(InputError):
        pf.solve_block(guesses, motion.sample(float(tr.t[k0])))  # a sample is a block of one


@pytest.mark.parametrize("name", ["A", "C"])
def test_block_predictor(robot, name):
    """The block predictor (every configuration of a block from the latest solved one:
    q + q̇τ + ½q̈τ² + ⅙jτ³): cases A (every coordinate quadratic in t, so the guess is the solution)
    needs no Newton step after the first configuration; case C (x₁, y₁ trigonometric in t)
    exactly one, from a guess within 3e-6 of the solution (‖Φ‖∞, blocks of 16 at dt = 0.01 s),
    which that step brings below 1e-14. Without the ½q̈τ² term case B needs a step at every
    configuration (tests/test_predictor.py)."""
    spec = case_motion(name, robot.params, duration=2.0)
    tr = simulate_paper(robot, spec.motion, time_grid(2.0, DT))
    later = tr.iterations[1:]
    first = np.array([h[0] for h in tr.newton_history[2:]])  # with the jerk term (k ≥ 2)
    if name == "A":
        assert later.max() == 0 and first.max() <= 1e-12
    else:
        assert later.min() == later.max() == 1
        assert 1e-9 < first.max() <= 3e-6, first.max()
        assert max(h[-1] for h in tr.newton_history[1:]) <= 1e-14
    assert tr.residual.max() <= 1e-12


# ------------------------------------------------------------------------------------------------
# Bad inputs
# ------------------------------------------------------------------------------------------------


def test_unknown_mode_code(robot):
    with pytest.raises(ModeError):
        PathMotion(robot.params, Line(length=5.0), PolynomialInputs([0, 6], [0, 6]), mode="z.9")


def test_unequal_rear_wheels_in_straight_mode(robot):
    motion = PathMotion(robot.params, Line(length=5.0), PolynomialInputs([0, 6], [0, 6.5]),
                        mode="a.1.2.2")
    with pytest.raises(ModeError):
        simulate_paper(robot, motion, time_grid(0.1, DT))
    pf = PaperFormulation(robot, motion)
    with pytest.raises(ModeError):
        pf.solve_position(np.zeros(NUM_VARIABLES), 0.05)


def test_invalid_arguments(robot):
    motion = case_motion("A", robot.params, duration=DURATION).motion
    with pytest.raises(InputError):
        simulate_paper(robot, motion, np.array([0.0, 0.0]))
    with pytest.raises(InputError):
        simulate_paper(robot, motion, np.array([[0.0]]))
    with pytest.raises(InputError):
        PaperFormulation(robot, object())
    pf = PaperFormulation(robot, motion)
    with pytest.raises(InputError):
        pf.residual(np.zeros(101), 0.0)
    with pytest.raises(InputError):
        pf.residual(np.full(102, np.nan), 0.0)


def test_wheels_cannot_reach_the_ground(robot):
    """A chassis target far above the rest height: both formulations refuse it the same way."""
    params = robot.params.with_overrides({"chassis": {"cm_height": 0.5, "height": 0.4}})
    motion = PathMotion(params, Line(length=5.0), PolynomialInputs([0, 6], [0, 6]),
                        mode="a.1.2.2")
    pattern = r"wheel\(s\) 6, 7, 8, 9 cannot reach the ground"
    with pytest.raises(GroundReachError, match=pattern):
        simulate(robot, motion, time_grid(0.05, DT))
    with pytest.raises(GroundReachError, match=pattern) as err:
        simulate_paper(robot, motion, time_grid(0.05, DT))
    assert err.value.rows[:2] == ["ground_14_z", "ground_14_height"]
    assert "round-off" not in str(err.value)
