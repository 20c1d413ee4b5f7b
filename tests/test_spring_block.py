"""The springs closure in blocks (issue 10, speed): the batched rows of k configurations against
the single-configuration rows (which tests/test_statics.py checks against finite differences
and hand-derived equilibria), and whole runs in blocks against runs one configuration at a
time."""

from __future__ import annotations

import numpy as np
import pytest

from robotnik_pin.core.kinematics import BlockKinematics
from robotnik_pin.core.spring_formulation import (
    SpringFormulation,
    _SpringBlock,
    ground_targets,
    ground_targets_grid,
)
from robotnik_pin.core.statics import spring_frames
from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.motion.paths import Arc, Line
from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment, drive
from robotnik_pin.terrain.contact import SurfaceTerrain
from robotnik_pin.terrain.planes import PlaneTerrain
from robotnik_pin.terrain.surfaces import CosineBump, Heightmap

BUMP = CosineBump(0.05, 0.6, 0.5, y_min=0.0, edge=0.1)


def _bump_heightmap(step: float = 0.02) -> Heightmap:
    x = np.arange(-1.0, 3.5 + 1e-9, step)
    y = np.arange(-1.0, 1.0 + 1e-9, step)
    X, Y = np.meshgrid(x, y)
    return Heightmap(BUMP.height(X, Y), x[0], x[-1], y[0], y[-1])


TERRAINS = {
    "flat": None,
    "slope": PlaneTerrain.sloping(0.12, -0.07),
    "bump": SurfaceTerrain(BUMP),
    "heightmap": SurfaceTerrain(_bump_heightmap()),
}


def _motion(robot, name, path=None, speed=0.3):
    path = Line(length=2.4) if path is None else path
    profile = SpeedProfile([SpeedSegment(path.length, acceleration=0.1)], speed=speed)
    terrain = TERRAINS[name]
    if terrain is None:
        return drive(robot.params, path, profile, suspension="springs")
    return drive(robot.params, path, profile, terrain=terrain)


@pytest.mark.parametrize("rule", ["distribution", "law"])
@pytest.mark.parametrize("name", list(TERRAINS))
def test_block_rows_are_the_single_rows(robot, name, rule):
    """At five perturbed configurations and forces of a run (accelerating, on the bump's flank
    for the curved ground), Φ, the row scales, Φ_x, Φ_t and γ of the batched rows equal the
    single-configuration rows to round-off (1e-12 of each row's magnitude); the friction law's
    rule with an awd robot on an arc, its yaw rate growing with the speed."""
    path = None
    if rule == "law":
        from robotnik_pin.robot.model import robot_from_parameters

        robot = robot_from_parameters(robot.params.with_overrides(
            {"drive": {"configuration": "awd"}, "slip": {"model": "icr", "chi": 2.5}}))
        path = Arc(length=2.4, curvature=0.2)  # within the heightmap's bounds
    motion = _motion(robot, name, path)
    times = np.array([1.5, 2.2, 2.9, 3.4, 4.0])
    tr = simulate(robot, motion, time_grid(4.0, 0.1))
    form = SpringFormulation(robot, motion.terrain, motion.plan)
    c = form.closure
    assert c.tangential == rule
    rng = np.random.default_rng(7)
    rows = [round(float(t) / 0.1) for t in times]
    Q = tr.q[rows].copy()
    Q[:, 7:15] += rng.normal(0.0, 0.01, (5, 8))  # rockers and wheels off the solution
    Q[:, 15:] *= 1.0 + rng.normal(0.0, 0.05, (5, 7))
    V = tr.v[rows] + rng.normal(0.0, 0.05, (5, 21))
    grid = ground_targets_grid(motion.sample_grid(times), robot.params.cm_height)
    kin = BlockKinematics(robot, 5, spring_frames(robot))
    kin.update(Q[:, :15], list(range(5)))
    st = c.block_state(Q, kin.H, kin.J, grid)
    H5, J5 = kin.H[:, :5], kin.J[:, :5]
    phi = c.block_residual(st, H5, grid)
    scale = c.block_scale(st, H5, grid)
    jac = c.block_jacobian(st, H5, J5)
    phi_t = c.block_phi_t(st, grid)
    kin.update_velocity(Q[:, :15], V[:, :14], list(range(5)))
    Vf = np.einsum("kfin,kn->kfi", kin.J, V[:, :14])
    gamma = c.block_gamma(st, H5, Vf, kin.A0, V, grid)
    for j, t in enumerate(times):
        sample = ground_targets(motion.sample(float(t)), robot.params.cm_height)
        q, f = Q[j, :15], Q[j, 15:]
        s = c._state(q, f, sample)
        want = {"phi": c.residual(q, f, sample), "jac": c.jacobian(q, f, sample),
                "phi_t": c.phi_t(q, f, sample), "gamma": c.gamma(q, f, V[j], sample),
                "scale": np.concatenate([c.kinematic.scale(s.kin, sample), np.ones(10)])}
        got = {"phi": phi[j], "jac": jac[j], "phi_t": phi_t[j], "gamma": gamma[j],
               "scale": scale[j]}
        for key, w in want.items():
            size = np.abs(w).max(axis=-1, keepdims=True) + 1e-300
            assert np.all(np.abs(got[key] - w) <= 1e-12 * np.maximum(size, 1.0)), (key, t)


@pytest.mark.parametrize("name,path", [("bump", None), ("heightmap", None),
                                       ("slope", Arc(length=1.6, curvature=0.5))])
def test_runs_in_blocks_equal_runs_one_at_a_time(robot, monkeypatch, name, path):
    """A run in blocks (the batched rows, up to 64 configurations) and the same run one
    configuration at a time (the single rows) give the same positions, rates and forces: both
    solve every configuration to the solver's tolerance (1e-12), so they agree to 1e-9 (the
    regression's tolerance), the forces to 1e-7 N."""
    motion = _motion(robot, name, path)
    times = time_grid(3.0, 0.02)
    sizes: list[int] = []
    batched = SpringFormulation.update_block

    def spy(self, block, Q, inputs, active):
        sizes.append(Q.shape[0] if isinstance(block, _SpringBlock) else 0)
        batched(self, block, Q, inputs, active)

    monkeypatch.setattr(SpringFormulation, "update_block", spy)
    blocks = simulate(robot, motion, times)
    assert blocks.residual.max() <= 1e-12
    assert max(sizes) >= 16 and sum(sizes) > 0.9 * times.size  # most of the run in blocks
    sizes.clear()
    monkeypatch.setattr(SpringFormulation, "create_block_data",
                        lambda self, m: super(SpringFormulation, self).create_block_data(m))
    monkeypatch.setattr(SpringFormulation, "grid_inputs",
                        lambda self, g, s, m: self.inputs_of([g.row(s + i) for i in range(m)]))
    single = simulate(robot, motion, times)
    assert sizes and max(sizes) == 0  # one configuration at a time
    np.testing.assert_allclose(blocks.q, single.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(blocks.v, single.v, rtol=0, atol=1e-8)
    np.testing.assert_allclose(blocks.a, single.a, rtol=0, atol=1e-7)
    np.testing.assert_allclose(blocks.extra, single.extra, rtol=0, atol=1e-7)
    np.testing.assert_allclose(blocks.table, single.table, rtol=0, atol=1e-7)


@pytest.mark.parametrize("chunk", [7, 64])
def test_chunked_springs_runs_give_the_same_bits(robot, chunk):
    """Chunks of 7 and 64 rows (blocks straddle the chunk boundaries: their last rows' frames
    and forces carry over to the next chunk) give the bits of one chunk for the whole run."""
    motion = _motion(robot, "bump")
    times = time_grid(3.0, 0.01)
    whole = simulate(robot, motion, times, chunk_size=10_000)
    part = simulate(robot, motion, times, chunk_size=chunk)
    for name in ("q", "v", "a", "table", "extra"):
        assert np.array_equal(getattr(part, name), getattr(whole, name)), name
