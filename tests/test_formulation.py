"""One formulation interface, one Newton, one velocity and acceleration step (issue 9 §3).

Independent truth: central finite differences taken with the formulation's own ``integrate`` (the
Jacobian, Φ_t, γ), the closed form of Newton's quadratic convergence, and the other formulation.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import robotnik_pin as rp
from robotnik_pin.core.pinocchio_formulation import PinocchioFormulation
from robotnik_pin.core.solvers import newton, newton_block, solve_rates, velocity_at
from robotnik_pin.exceptions import ConvergenceError
from robotnik_pin.motion.wheel_driven import WheelDrivenMotion


@pytest.fixture(scope="module")
def robot():
    return rp.load_robot()


def _formulations(robot):
    """(formulation, motion, a solved trajectory) for a path-driven and a wheel-driven motion."""
    spec = rp.case_motion("D", robot.params)
    wheels = WheelDrivenMotion(robot.params, rp.PolynomialInputs([0.0, 2.0, 0.3, 0.02],
                                                                 [0.0, 2.5, -0.1, 0.01]))
    out = []
    for motion, times in ((spec.motion, spec.times(0.1)), (wheels, rp.time_grid(3.0, 0.01))):
        form = PinocchioFormulation(robot, motion.terrain, motion.plan)
        out.append((form, motion, rp.simulate(robot, motion, times)))
    return out


def _sample(motion, traj, k):
    """The sample the loop solved configuration k with (x, y, φ targets of a rolling plan from
    the solved pose)."""
    s = motion.sample(float(traj.t[k]))
    if motion.plan.planar is None:
        return s
    import dataclasses
    yaw = float(traj.column("phi_1")[k])
    pos = np.array([traj.q[k, 0], traj.q[k, 1], s.position[2]])
    return dataclasses.replace(s, position=pos, euler=np.array([yaw, s.euler[1], s.euler[2]]))


def test_newton_and_the_rates_step_reproduce_the_loop(robot):
    """From a perturbed guess, newton + solve_rates land on the trajectory's q, v, a (1e-12)."""
    for form, motion, traj in _formulations(robot):
        data = form.create_data()
        for k in range(1, traj.t.size, max(1, traj.t.size // 7)):
            s = _sample(motion, traj, k)
            res = newton(form, data, form.integrate(traj.q[k], np.full(form.nv, 1e-4)), s,
                         tol=1e-13, raise_on_failure=True)
            vel, acc = solve_rates(form, data, s)
            assert np.abs(form.difference(traj.q[k], res.q)).max() < 1e-12
            np.testing.assert_allclose(vel.v, traj.v[k], atol=1e-11)
            np.testing.assert_allclose(acc.a, traj.a[k], atol=1e-9)
            assert vel.converged and acc.converged


def test_newton_converges_quadratically(robot):
    """‖Φ‖ after each step ≤ C·‖Φ‖² before it, from a guess 1e-2 away, with one C ≤ 10 for
    every step (units of Φ: m and rad, O(1) curvature of the rows) while ‖Φ‖ > 1e-11 (a linearly
    converging iteration, ‖Φ‖ shrinking by a constant factor, breaks the bound within two
    steps)."""
    for form, motion, traj in _formulations(robot):
        data = form.create_data()
        k = traj.t.size // 2
        s = _sample(motion, traj, k)
        rng = np.random.default_rng(5)
        res = newton(form, data, form.integrate(traj.q[k], rng.normal(0, 1e-2, form.nv)), s,
                     tol=1e-14, raise_on_failure=True)
        h = [e for e in res.history if e > 1e-11]
        assert len(h) >= 3, res.history
        ratios = [b / (a * a) for a, b in itertools.pairwise(h)]
        print(form.name, h, ratios)
        assert max(ratios) <= 10.0, (h, ratios)
        assert res.history[-1] < 1e-12


def _block_cases(robot):
    """(formulation, samples, solved q) of 6 configurations: the Pinocchio formulation (its
    default block methods, one FormulationData each) and the paper's (its batched internals)."""
    from robotnik_pin.paper.formulation import PaperFormulation

    form, motion, traj = _formulations(robot)[0]
    ks = range(2, traj.t.size, max(1, traj.t.size // 6))[:6]
    out = [(form, [_sample(motion, traj, k) for k in ks], traj.q[list(ks)])]
    spec = rp.case_motion("C", robot.params)
    times = rp.time_grid(2.0, 0.1)
    paper = rp.simulate_paper(robot, spec.motion, times)
    ks = range(1, times.size, 3)[:6]
    pf = PaperFormulation(robot, spec.motion)
    out.append((pf.system, [spec.motion.sample(float(times[k])) for k in ks], paper.q[list(ks)]))
    return out


def test_block_newton_equals_the_single_newton_on_each_configuration(robot):
    """newton_block on a block of 6 configurations, from guesses 0 to 3e-2 away (they converge
    after different numbers of steps, so the active set shrinks), gives each configuration what
    newton gives it alone (q 1e-12, the same iterations), lands on the solved trajectory (1e-10)
    and converges quadratically: ‖Φ‖ after each step ≤ C·‖Φ‖² before it, C = 10 (as in
    test_newton_converges_quadratically). A NaN guess in the block (in a joint: the Pinocchio
    formulation sets the free-flyer of its guesses to the mode's chassis pose) fails alone, with
    the single Newton's error."""
    rng = np.random.default_rng(11)
    for form, samples, solved in _block_cases(robot):
        m = len(samples)
        sizes = [0.0, 1e-6, 1e-4, 1e-3, 1e-2, 3e-2][:m]
        guesses = np.array([form.integrate(q, rng.normal(0, e, form.nv))
                            for q, e in zip(solved, sizes, strict=True)])
        inputs = form.inputs_of(samples)
        block = newton_block(form, form.create_block_data(m), guesses, inputs, tol=1e-13)
        assert block.first_failure() == m and block.errors == [None] * m
        iterations = [p.iterations for p in block.positions]
        assert len(set(iterations)) >= 3, iterations
        for i, pos in enumerate(block.positions):
            one = newton(form, form.create_data(), guesses[i], samples[i], tol=1e-13,
                         raise_on_failure=True)
            assert pos.converged and pos.iterations == one.iterations
            assert np.abs(form.difference(one.q, pos.q)).max() < 1e-12
            np.testing.assert_allclose(pos.history, one.history, rtol=1e-6, atol=1e-14)
            assert np.abs(form.difference(solved[i], pos.q)).max() < 1e-10
            np.testing.assert_allclose(pos.jacobian, one.jacobian, atol=1e-12)
            assert block.checked[i] == (pos.iterations > 0)
            h = [e for e in pos.history if e > 1e-11]
            assert all(b <= 10.0 * a * a for a, b in itertools.pairwise(h)), h
        assert max(iterations) >= 3  # the 3e-2 guess shows at least two quadratic steps
        bad = guesses.copy()
        bad[2, 9] = np.nan
        block = newton_block(form, form.create_block_data(m), bad, inputs, tol=1e-13)
        assert block.first_failure() == 2 and block.errors[2] is ConvergenceError
        assert "not finite" in block.positions[2].message
        assert all(block.positions[i].converged for i in range(m) if i != 2)
        with pytest.raises(ConvergenceError, match="not finite"):
            block.raise_for(2, samples[2].t)


@pytest.mark.parametrize("which", [0, 1])
def test_formulation_jacobian_and_phi_t_against_differences(robot, which):
    """Φ_q·dq = (Φ(q ⊕ ε·dq) − Φ(q ⊖ ε·dq))/2ε and Φ_t = (Φ(q, t + ε) − Φ(q, t − ε))/2ε on the
    position system (1e-7); the velocity system's Φ_q·v + Φ_t = 0 along the solved trajectory."""
    form, motion, traj = _formulations(robot)[which]
    data = form.create_data()
    k = traj.t.size // 3
    s = _sample(motion, traj, k)
    q = traj.q[k]
    dq = np.random.default_rng(1).normal(0, 1.0, form.nv)
    eps = 1e-6
    form.calc(data, q, s)
    J = data.jacobian.copy()
    form.calc(data, form.integrate(q, eps * dq), s)
    plus = data.phi.copy()
    form.calc(data, form.integrate(q, -eps * dq), s)
    minus = data.phi.copy()
    np.testing.assert_allclose(J @ dq, (plus - minus) / (2 * eps), atol=1e-7)
    form.calc(data, q, s)
    form.calc_velocity(data, s)
    np.testing.assert_allclose(data.velocity_jacobian @ traj.v[k], -data.phi_t, atol=1e-10)


def test_velocity_at_an_integrator_stage(robot):
    """velocity_at solves the velocity system at any q: at a solved configuration it is the
    trajectory's v (1e-11)."""
    form, motion, traj = _formulations(robot)[1]
    data = form.create_data()
    k = 120
    np.testing.assert_allclose(velocity_at(form, data, traj.q[k], _sample(motion, traj, k)),
                               traj.v[k], atol=1e-11)


def test_integrate_and_difference_are_inverse(robot):
    form, _, traj = _formulations(robot)[0]
    dq = np.random.default_rng(2).normal(0, 0.3, form.nv)
    q1 = form.integrate(traj.q[3], dq)
    np.testing.assert_allclose(form.difference(traj.q[3], q1), dq, atol=1e-12)
    J = form.integrate_jacobian(traj.q[3], dq)
    eps = 1e-6
    e = np.random.default_rng(3).normal(0, 1.0, form.nv)
    fd = form.difference(q1, form.integrate(traj.q[3], dq + eps * e)) / eps
    np.testing.assert_allclose(J @ e, fd, atol=1e-5)


# --------------------------------------------------------------------------------------------------
# The paper's formulation on the same interface, solved by the same Newton
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["A", "C", "D"])
def test_the_one_newton_solves_the_paper_formulation(robot, case):
    """newton + solve_rates on PaperSystem (102 rows: the paper's 100 and the DOF rows) land on
    simulate_paper's block solutions (q 1e-10, v and a 1e-9) from guesses 1e-4 away, converge
    quadratically, and agree with the Pinocchio formulation's table (1e-9)."""
    from robotnik_pin.paper.formulation import PaperFormulation, PaperSystem

    spec = rp.case_motion(case, robot.params)
    times = spec.times(0.2) if case == "D" else rp.time_grid(2.0, 0.2)
    paper = rp.simulate_paper(robot, spec.motion, times)
    pin_traj = rp.simulate(robot, spec.motion, times)
    form = PaperSystem(PaperFormulation(robot, spec.motion))
    assert (form.nq, form.nv, len(form.row_names)) == (102, 102, 102)
    data = form.create_data()
    rng = np.random.default_rng(0)
    for k in range(0, times.size, 4):
        s = spec.motion.sample(float(times[k]))
        res = newton(form, data, paper.q[k] + rng.normal(0, 1e-4, 102), s, tol=1e-13,
                     raise_on_failure=True)
        vel, acc = solve_rates(form, data, s)
        assert np.abs(res.q - paper.q[k]).max() < 1e-10  # both within their row tolerances
        np.testing.assert_allclose(vel.v, paper.v[k], atol=1e-9)
        np.testing.assert_allclose(acc.a, paper.a[k], atol=1e-9)
        h = [e for e in res.history if e > 1e-12]
        assert all(b <= 100 * a * a for a, b in itertools.pairwise(h)), res.history
        table = res.q.reshape(17, 6)  # the paper's variables are the table's positions
        np.testing.assert_allclose(table[:, :3], pin_traj.table[k, 0, :, :3], atol=1e-9)


def test_the_paper_system_jacobian_against_differences(robot):
    """The paper system's dense Φ_q (100 paper rows + DOF selectors) against central differences
    of its Φ (1e-7), and its elimination solve against numpy.linalg.solve of that Φ_q (1e-10)."""
    from robotnik_pin.paper.formulation import PaperFormulation, PaperSystem

    spec = rp.case_motion("C", robot.params)
    pf = PaperFormulation(robot, spec.motion)
    form = PaperSystem(pf)
    data = form.create_data()
    s = spec.motion.sample(0.7)
    q = newton(form, data, pf.initial_guess(0.7), s, tol=1e-13, raise_on_failure=True).q
    dq = np.random.default_rng(4).normal(0, 1.0, 102)
    eps = 1e-6
    form.calc(data, q, s)
    J = form.jacobian_matrix(data).copy()
    rhs = np.random.default_rng(5).normal(0, 1.0, 102)
    factors, rcond = form.factor(data, check=True)
    assert rcond > 1e-12
    np.testing.assert_allclose(form.solve(factors, rhs), np.linalg.solve(J, rhs), atol=1e-10)
    form.calc(data, q + eps * dq, s)
    plus = data.phi.copy()
    form.calc(data, q - eps * dq, s)
    np.testing.assert_allclose(J @ dq, (plus - data.phi) / (2 * eps), atol=1e-7)


def test_the_one_loop_solves_the_pinocchio_formulation_in_blocks(robot):
    """The one simulate loop is the same for every formulation and block size. The Pinocchio
    formulation's default run goes in blocks of up to 16 on its batched block methods
    (core.block_rows); the same formulation with ``max_block`` = 1 goes one configuration at a
    time, and with its batched rows switched off (``block_rows`` = None) in blocks of 16 on the
    interface's default block methods (each configuration's state reloaded for its rates and its
    table). All three land on the same trajectory: q to 1e-10, v, a and the table to 1e-9 (each
    Newton solution is within tol = 1e-13 of Φ = 0, the rates are linear in them), with chunks of
    37 that blocks straddle. The blocks' predictor reaches back m steps: more Newton steps."""
    spec = rp.case_motion("D", robot.params)  # lines, clothoids and an arc
    times = spec.times(0.02)
    motion = spec.motion

    def run(max_block, batched=True):
        form = PinocchioFormulation(robot, motion.terrain, motion.plan)
        if not batched:
            form.block_rows = None
        form.max_block = max_block
        return rp.simulate(robot, motion, times, formulation=form, chunk_size=37)

    default = rp.simulate(robot, motion, times)
    one, unbatched = run(1), run(16, batched=False)
    for other in (default, unbatched):
        np.testing.assert_allclose(other.q, one.q, rtol=0, atol=1e-10)
        for got, want in ((other.v, one.v), (other.a, one.a), (other.table, one.table)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        assert list(other.modes) == list(one.modes)
    print(f"{times.size} configurations: Newton steps {default.iterations.sum()} in batched "
          f"blocks, {unbatched.iterations.sum()} in default blocks, {one.iterations.sum()} one "
          f"at a time")
    assert default.iterations.sum() > one.iterations.sum() + 50


def test_a_failed_block_is_solved_again_one_configuration_at_a_time(robot):
    """When a block of m > 1 fails (here: its batched rates are made to raise), the loop solves
    its configurations again one at a time, each predicted from the one before; the run lands on
    the one-at-a-time run (q 1e-10) and an error would be the configuration's own. A block of one
    that fails still raises."""
    from robotnik_pin.exceptions import SingularJacobianError

    spec = rp.case_motion("C", robot.params, duration=1.0)
    times = rp.time_grid(1.0, 0.01)
    motion = spec.motion

    class Flaky(PinocchioFormulation):
        failures = 0

        def rates_block(self, block, result, inputs, n, *, jacobians=False):
            if n > 1 and Flaky.failures < 5:
                Flaky.failures += 1
                raise SingularJacobianError("made to fail", time=0.0)
            return super().rates_block(block, result, inputs, n, jacobians=jacobians)

    form = Flaky(robot, motion.terrain, motion.plan)
    got = rp.simulate(robot, motion, times, formulation=form)
    one = PinocchioFormulation(robot, motion.terrain, motion.plan)
    one.max_block = 1
    want = rp.simulate(robot, motion, times, formulation=one)
    assert Flaky.failures == 5
    np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(got.table, want.table, rtol=0, atol=1e-9)

    class Broken(PinocchioFormulation):  # every configuration after 0.5 s fails
        def rates_block(self, block, result, inputs, n, *, jacobians=False):
            if n > 1 and float(inputs.t[n - 1]) > 0.5:
                raise SingularJacobianError("a block made to fail", time=0.5)
            return super().rates_block(block, result, inputs, n, jacobians=jacobians)

        def check_limits(self, q, t):
            if t > 0.5:
                raise SingularJacobianError("made to fail at t > 0.5 s", time=t)

    with pytest.raises(SingularJacobianError, match=r"made to fail at t > 0\.5 s"):
        rp.simulate(robot, motion, times, formulation=Broken(robot, motion.terrain, motion.plan))
