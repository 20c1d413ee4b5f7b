"""Streamed outputs: the chunked CSV is byte for byte the whole-trajectory CSV; Parquet and the
figures' decimated copy carry the same numbers; the CLI's summary comes from the stream."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from robotnik_pin.core.trajectory import Trajectory, csv_columns, simulate, simulate_to, time_grid
from robotnik_pin.motion.scenario import plan_view
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import simulate_paper, simulate_paper_to
from robotnik_pin.views.outputs import (
    CsvSink,
    ParquetSink,
    run_to_files,
    write_csv,
    write_trajectory_outputs,
)


@pytest.fixture(scope="module")
def case_d(robot):
    """Case D's first 4 s (every section kind starts early; 401 configurations)."""
    spec = case_motion("D", robot.params)
    times = spec.times(0.01)[:401]
    return spec, times, simulate(robot, spec.motion, times, name="case_D")


@pytest.mark.parametrize("chunk", [1, 7, 2048])
def test_chunked_csv_is_byte_identical(robot, case_d, tmp_path, chunk):
    spec, times, whole = case_d
    write_csv(whole, tmp_path / "whole.csv")
    simulate_to(robot, spec.motion, times, [CsvSink(tmp_path / "chunked.csv")], name="case_D",
                chunk_size=chunk)
    assert (tmp_path / "chunked.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def test_csv_sink_formats_every_kind_of_double_as_pandas(tmp_path, rng):
    n = 40
    table = rng.standard_normal((n, 3, 17, 6)) * 10.0 ** rng.integers(-300, 300, (n, 3, 17, 6))
    table[0, 0, 0, :] = [-0.0, 0.0, 5e-324, -np.inf, np.inf, 1e308]
    table[1, 1, 2, 3] = 0.1
    t = np.arange(n) * 0.1
    z = np.zeros(n)
    chunk = Trajectory(t, np.zeros((n, 15)), np.zeros((n, 14)), np.zeros((n, 14)), table,
                       z.astype(int), z, z, z, np.array(["a.2.2"] * n, dtype=object),
                       z.astype(int), [[] for _ in range(n)], "x")
    np.testing.assert_array_equal(chunk.csv_array(), chunk.to_csv_frame().to_numpy())
    with_nan = Trajectory(**{**chunk.__dict__, "table": table.copy()})
    with_nan.table[5, 2, 16, 5] = np.nan
    for i, tr in enumerate((chunk, with_nan)):
        sink = CsvSink(tmp_path / f"s{i}.csv")
        sink.open(t, "x")
        sink.write(0, tr)
        sink.write(n, tr)  # two chunks: the header once
        sink.close()
        tr.to_csv_frame().pipe(lambda f: pd.concat([f, f])).to_csv(
            tmp_path / f"p{i}.csv", index=False, float_format="%.17g")
        assert (tmp_path / f"s{i}.csv").read_bytes() == (tmp_path / f"p{i}.csv").read_bytes()


def test_csv_reads_back_to_the_same_doubles(case_d, tmp_path):
    _, _, whole = case_d
    frame = pd.read_csv(write_csv(whole, tmp_path / "t.csv"), dtype=float)
    assert list(frame.columns) == csv_columns()
    # 17 significant digits read back to the same doubles (a −0 may come back as 0).
    np.testing.assert_array_equal(frame.to_numpy(), whole.to_csv_frame().to_numpy())


def test_parquet_stream_holds_the_table(robot, case_d, tmp_path):
    pytest.importorskip("pyarrow")
    spec, times, whole = case_d
    simulate_to(robot, spec.motion, times, [ParquetSink(tmp_path / "t.parquet")], chunk_size=64)
    back = pd.read_parquet(tmp_path / "t.parquet")
    pd.testing.assert_frame_equal(back, whole.to_csv_frame(), check_exact=True)


def test_run_to_files_pinocchio(robot, case_d, tmp_path):
    spec, times, whole = case_d
    write_csv(whole, tmp_path / "reference.csv")
    out = tmp_path / "out"
    res = run_to_files(simulate_to, robot, spec.motion, times, out, "case_D", title=spec.title,
                       panel="d", path=plan_view(spec.motion), chunk_size=50,
                       plot_points=40)
    assert [p.name for p in res.paths] == ["case_D.csv", "case_D.png", "case_D_path.png"]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in res.paths)
    assert (out / "case_D.csv").read_bytes() == (tmp_path / "reference.csv").read_bytes()
    for png in res.paths[1:]:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert res.summary == whole.solver_summary()
    d = res.trajectory
    assert d.t.size <= 41 and d.t[-1] == times[-1]
    rows = np.searchsorted(times, d.t)
    np.testing.assert_array_equal(d.table, whole.table[rows])
    np.testing.assert_array_equal(d.sections, whole.sections[rows])


def test_run_to_files_paper_formulation(robot, tmp_path):
    spec = case_motion("A", robot.params, duration=1.0)
    times = time_grid(1.0, 0.01)
    whole = simulate_paper(robot, spec.motion, times, name="case_A")
    write_csv(whole, tmp_path / "reference.csv")
    res = run_to_files(simulate_paper_to, robot, spec.motion, times, tmp_path / "out", "case_A",
                       chunk_size=9, parquet=False)
    assert (tmp_path / "out" / "case_A.csv").read_bytes() == \
        (tmp_path / "reference.csv").read_bytes()
    assert res.summary == whole.solver_summary()


def test_streamed_and_in_memory_outputs_are_the_same_files(robot, case_d, tmp_path):
    spec, times, whole = case_d
    path_xy = plan_view(spec.motion).xy
    mem = write_trajectory_outputs(whole, tmp_path / "mem", "case_D", title="D", panel="d",
                                   path=path_xy)
    res = run_to_files(simulate_to, robot, spec.motion, times, tmp_path / "stream", "case_D",
                       title="D", panel="d", path=path_xy, chunk_size=100)
    write_csv(whole, tmp_path / "reference.csv")
    assert mem[0].read_bytes() == (tmp_path / "reference.csv").read_bytes()
    assert res.trajectory.t.size == times.size  # nothing decimated: the same figures
    for a, b in zip(mem, res.paths, strict=True):
        assert a.name == b.name and a.read_bytes() == b.read_bytes(), a.name
