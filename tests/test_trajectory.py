"""The chunked solver loop: any chunking gives the same trajectory, to the last bit.

Independent references: the table built the unchunked way (per-configuration point kinematics,
stacked, then ``points_table`` once with ``rotations.unwrap_angles``; the frame getters'
``point_kinematics`` for the Jacobian-based point rates of the loop), and
``rotations.unwrap_angles`` on whole series for the chunked angle unwrapper.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.core.points import (
    PointKinematics,
    contact_point_kinematics,
    empty_point_kinematics,
    fill_point_kinematics_from_jacobians,
    point_kinematics,
    points_table,
)
from robotnik_pin.core.trajectory import (
    RunningSummary,
    Trajectory,
    TrajectoryCollector,
    simulate,
    simulate_to,
    time_grid,
)
from robotnik_pin.exceptions import InputError
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import simulate_paper
from robotnik_pin.util.rotations import AngleUnwrapper, unwrap_angles

FIELDS = ("t", "q", "v", "a", "table", "iterations", "residual", "velocity_residual",
          "acceleration_residual", "sections")


def assert_same_bits(a: Trajectory, b: Trajectory) -> None:
    """Every array of ``a`` and ``b`` has the same dtype, shape and bytes."""
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape, f
        assert x.tobytes() == y.tobytes(), f"{f} differs"
    assert list(a.modes) == list(b.modes)
    assert a.newton_history == b.newton_history
    assert a.name == b.name


@pytest.fixture(scope="module")
def case_c(robot):
    """Case C for 3 s at dt = 0.01 s (301 configurations), one chunk: the wheels' spin angles wrap
    past ±π about every second, so chunk boundaries fall around wraps."""
    spec = case_motion("C", robot.params, duration=3.0)
    times = time_grid(3.0, 0.01)
    return spec, times, simulate(robot, spec.motion, times, name="C", chunk_size=10_000)


def _per_configuration(robot, terrain, tr, *, jacobians: bool) -> PointKinematics:
    """The 17 points configuration by configuration, stacked: from the frame getters after a
    forward-kinematics pass at (q, v, a) (``point_kinematics``), or from the Jacobians and drift
    terms of a :class:`Kinematics` updated at (q, v)."""
    kin = Kinematics(robot)
    pks = []
    for q, v, a in zip(tr.q, tr.v, tr.a, strict=True):
        if jacobians:
            pk = empty_point_kinematics(())
            kin.update(q).update_velocity(v)
            fill_point_kinematics_from_jacobians(kin, a, pk, ())
            contact_point_kinematics(robot, terrain, pk)
        else:
            pk = point_kinematics(robot, terrain, q, v, a)
        pks.append(pk)
    return PointKinematics(*(np.stack([getattr(p, f) for p in pks]) for f in
                             ("position", "rotation", "velocity", "omega", "acceleration",
                              "alpha")))


def test_table_matches_the_unchunked_construction(robot, case_c):
    """The chunked table equals the per-configuration construction (frames' Jacobians and
    drifts from Pinocchio's getters): the positions and angles exactly for the points read from
    frames (1, 6–17; the loop copies the tyre points' angles from their wheels' and leaves the
    ground points' at +0, where the construction computes them and may give −0), their rates to
    1e-12 (the loop's block frames are transported from data.J and data.dJ, docs/kinematics.md,
    "Block kinematics"); to 1e-12 for the rocker CMs 2–5, which the loop transports from the
    chassis (rocker_point_kinematics) instead of reading their frames."""
    spec, times, tr = case_c
    stacked = _per_configuration(robot, spec.motion.terrain, tr, jacobians=True)
    reference = points_table(stacked, float(times[1] - times[0]))
    others = [0, *range(5, 17)]
    assert np.array_equal(reference[:, 0, others] + 0.0, tr.table[:, 0, others] + 0.0)
    np.testing.assert_allclose(tr.table[:, 1:, others], reference[:, 1:, others], rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(tr.table[:, :, 1:5], reference[:, :, 1:5], rtol=0, atol=1e-12)
    # The run crosses the ±π wrap of the wheel spin several times and stays continuous.
    theta6 = tr.column("theta_6")
    assert theta6[-1] - theta6[0] > 4 * np.pi
    assert np.max(np.abs(np.diff(theta6))) < 0.1


def test_point_rates_from_jacobians_equal_the_frame_getters(robot, case_c):
    """J·v and J·a + drift give the frame getters' velocities and accelerations (after their own
    forward-kinematics pass at (q, v, a)) of all 17 points to 1e-12, positions and rotations to
    the bit."""
    spec, _, tr = case_c
    fast = _per_configuration(robot, spec.motion.terrain, tr, jacobians=True)
    ref = _per_configuration(robot, spec.motion.terrain, tr, jacobians=False)
    assert fast.position.tobytes() == ref.position.tobytes()
    assert fast.rotation.tobytes() == ref.rotation.tobytes()
    for f in ("velocity", "omega", "acceleration", "alpha"):
        x, y = getattr(fast, f), getattr(ref, f)
        assert np.max(np.abs(x - y)) <= 1e-12, f
        assert np.max(np.abs(y)) > 0.1, f  # the case moves: the comparison is not of zeros


@pytest.mark.parametrize("chunk", [1, 7, 64])
def test_chunking_does_not_change_a_bit(robot, case_c, chunk):
    spec, times, whole = case_c
    assert_same_bits(simulate(robot, spec.motion, times, name="C", chunk_size=chunk), whole)


def test_paper_formulation_chunking_does_not_change_a_bit(robot):
    spec = case_motion("C", robot.params, duration=1.0)
    times = time_grid(1.0, 0.01)
    whole = simulate_paper(robot, spec.motion, times, name="C", chunk_size=1000)
    assert_same_bits(simulate_paper(robot, spec.motion, times, name="C", chunk_size=7), whole)


def test_angle_unwrapper_equals_unwrap_angles_on_any_split(rng):
    # A fast spin (up to ±3 rad per step, beyond π per step at times) sampled principal.
    n, dt = 500, 0.01
    rates = rng.uniform(-300.0, 300.0, size=(n, 4, 3))
    true = np.cumsum(rates * dt, axis=0)
    principal = np.angle(np.exp(1j * true))
    principal[0, 0, 0] = -0.0  # a signed zero stays as it is
    reference = unwrap_angles(principal, rates, dt)
    for splits in ([1] * 20, [0, 7, 1, 250], [499], [2, 2, 3]):
        un = AngleUnwrapper(dt)
        parts, start = [], 0
        for size in [*splits, n]:
            stop = min(start + size, n)
            parts.append(un(principal[start:stop], rates[start:stop]))
            start = stop
            if start == n:
                break
        assert np.concatenate(parts).tobytes() == reference.tobytes()


def test_collector_decimates_and_summary_streams(robot, case_c):
    spec, times, whole = case_c
    full, dec, summary = TrajectoryCollector(), TrajectoryCollector(50), RunningSummary()
    simulate_to(robot, spec.motion, times, [full, dec, summary], name="C", chunk_size=7)
    assert_same_bits(full.trajectory(), whole)
    d = dec.trajectory()
    n = times.size
    step = int(np.ceil((n - 1) / 50))
    rows = np.unique(np.append(np.arange(0, n, step), n - 1))
    assert d.t.size == rows.size <= 51 and d.t[0] == times[0] and d.t[-1] == times[-1]
    np.testing.assert_array_equal(d.table, whole.table[rows])
    np.testing.assert_array_equal(d.q, whole.q[rows])
    assert list(d.modes) == list(whole.modes[rows]) and d.newton_history == [
        whole.newton_history[i] for i in rows]
    assert summary.summary() == whole.solver_summary()


def test_memory_does_not_grow_with_the_run(robot):
    spec = case_motion("A", robot.params, duration=16.0)

    def peak(duration: float) -> int:
        tracemalloc.start()
        simulate_to(robot, spec.motion, time_grid(duration, 0.01), [RunningSummary()],
                    chunk_size=100)
        peak_bytes = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak_bytes

    short, long = peak(4.0), peak(16.0)
    # 4× the configurations (401 → 1601); an in-memory run would need ≈ 4× the memory.
    assert long < 1.25 * short + 200_000, (short, long)


def test_bad_chunk_size_is_refused(robot, case_c):
    spec, times, _ = case_c
    for bad in (0, -3, 2.5, True):
        with pytest.raises(InputError, match="chunk_size"):
            simulate(robot, spec.motion, times[:3], chunk_size=bad)


def test_a_whole_run_above_the_memory_limit_is_refused_before_the_solve(robot, case_c):
    spec, times, _ = case_c
    calls = []
    # 301 configurations × BYTES_PER_CONFIGURATION_MEMORY exceed 1 MB: refused, nothing solved.
    with pytest.raises(InputError, match="in memory"):
        simulate(robot, spec.motion, times, max_memory=1e6,
                 progress=lambda k, n: calls.append(k))
    assert calls == []
    # Streamed, the same run is accepted (its memory does not grow with its length).
    summary = RunningSummary()
    simulate_to(robot, spec.motion, times[:20], [summary])
    assert summary.configurations == 20
