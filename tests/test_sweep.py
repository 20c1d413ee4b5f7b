"""Sweeps (docs/sweeps.md): the file's checks, the combinations, a sweep against a plain loop of
single runs, a killed sweep resumed, and a real dask.distributed scheduler and worker."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import robotnik_pin as rp
from robotnik_pin.cli import main
from robotnik_pin.core.dynamics import forces
from robotnik_pin.exceptions import SweepError
from robotnik_pin.motion.scenario import scenario_from_dict
from robotnik_pin.util.io import read_toml
from robotnik_pin.views.sweep import load_sweep, read_results, run_id, sweep_figure

pytest.importorskip("distributed")

EXE = Path(sys.executable).parent / "robotnik-pin"

#: A short run over a small bump on the springs (0.6 m at 0.4 m/s, dt = 0.05 s: 31 instants).
SHORT = """name = "short"
dt = 0.05
[terrain]
kind = "bump"
height = 0.02
length = 0.3
x_start = 0.2
y_min = 0.0
edge = 0.1
[[section]]
kind = "line"
length = 0.6
speed = 0.4
"""


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _sweep_file(folder: Path, body: str, name: str = "s") -> Path:
    _write(folder, "short.toml", SHORT)
    return _write(folder, f"{name}.toml", f'name = "{name}"\nbase = "short.toml"\n{body}')


GRID = """
[[axis]]
key = "rocker.spring_stiffness"
values = [60.0, 120.0]
[[axis]]
key = "terrain.height"
values = [0.01, 0.02]
"""


@pytest.mark.parametrize("body,key,words", [
    ('[[axis]]\nkey = "rocker.colour"\nvalues = [1.0]\n', "axis.0.key", "unknown robot parameter"),
    ('[[axis]]\nkey = "ground.height"\nvalues = [1.0]\n', "axis.0.key", "no table 'ground'"),
    ('[[axis]]\nkey = "section.3.speed"\nvalues = [1.0]\n', "axis.0.key", "sections are 0..0"),
    ('[[axis]]\nkey = "terrain.height"\nvalues = []\n', "axis.0.values", "is empty"),
    ('[[axis]]\nkey = "terrain.height"\nvalues = [0.1]\nstart = 0.0\nstop = 1.0\nnum = 2\n',
     "axis.0 (terrain.height)", "exactly one of"),
    ("", "axis", "at least one [[axis]]"),
    ('combine = "zip"\n[[axis]]\nkey = "terrain.height"\nvalues = [0.01, 0.02]\n'
     '[[axis]]\nkey = "dt"\nvalues = [0.05]\n', "axis", "zip needs axes of one length"),
    ('combine = "random"\n[[axis]]\nkey = "terrain.height"\nlow = 0.0\nhigh = 0.02\n',
     "samples", "needs samples"),
    ('metrics = ["max_speed"]\n' + GRID, "metrics", "unknown metric 'max_speed'"),
    ('[[metric]]\nname = "m"\ncallable = "no_such_module_xyz:f"\n' + GRID, "metric.0.callable",
     "cannot import"),
    ('colour = 1\n' + GRID, "colour", "unknown key"),
])
def test_bad_sweep_files_name_the_key(tmp_path, body, key, words):
    path = _sweep_file(tmp_path, body)
    with pytest.raises(SweepError) as err:
        load_sweep(path)
    assert words in str(err.value)
    assert err.value.key == key and str(path) in str(err.value)


def test_an_axis_that_makes_every_run_invalid_is_named(tmp_path):
    path = _sweep_file(tmp_path, '[[axis]]\nkey = "rocker.spring_stiffness"\nvalues = [-1.0, '
                                 '-2.0]\n[[axis]]\nkey = "terrain.height"\nvalues = [0.01]\n')
    with pytest.raises(SweepError, match=r"every run is invalid, made so by the axis "
                                         r"'rocker\.spring_stiffness'"):
        rp_sweep = load_sweep(path)
        from robotnik_pin.views.sweep import run_sweep

        run_sweep(rp_sweep, tmp_path / "out", workers=1)
    assert not list((tmp_path / "out" / "s").glob("run-*"))


def test_combinations_and_ids(tmp_path):
    grid = load_sweep(_sweep_file(tmp_path, GRID))
    runs = grid.runs()
    assert [o for _, o in runs] == [
        {"rocker.spring_stiffness": k, "terrain.height": h}
        for k in (60.0, 120.0) for h in (0.01, 0.02)]  # the last axis fastest
    assert len({r for r, _ in runs}) == 4
    assert runs[0][0] == run_id({"terrain.height": 0.01, "rocker.spring_stiffness": 60.0})
    zipped = load_sweep(_sweep_file(tmp_path, 'combine = "zip"\n' + GRID, "z")).runs()
    assert [o["terrain.height"] for _, o in zipped] == [0.01, 0.02]
    body = ('combine = "random"\nsamples = 5\nseed = 3\n[[axis]]\nkey = "terrain.height"\n'
            'low = 0.0\nhigh = 0.02\n[[axis]]\nkey = "slip.model"\nvalues = ["ideal", "icr"]\n')
    a = load_sweep(_sweep_file(tmp_path, body, "r")).runs()
    b = load_sweep(_sweep_file(tmp_path, body, "r")).runs()
    assert a == b and len(a) == 5
    rng = np.random.default_rng(3)  # the documented draws, axis by axis in the file's order
    heights = rng.uniform(0.0, 0.02, 5).tolist()
    models = [("ideal", "icr")[i] for i in rng.integers(0, 2, 5).tolist()]
    assert [o["terrain.height"] for _, o in a] == heights
    assert [o["slip.model"] for _, o in a] == models


def _plain_loop(folder: Path, overrides: dict) -> dict:
    """The same run through the ordinary single-run API, the metrics computed here."""
    doc = read_toml(folder / "short.toml", ValueError)
    doc["terrain"]["height"] = overrides["terrain.height"]
    doc["robot"] = {"rocker": {"spring_stiffness": overrides["rocker.spring_stiffness"]}}
    sc = scenario_from_dict(doc, source=folder / "short.toml")
    robot = rp.robot_from_parameters(sc.parameters())
    tr = rp.simulate(robot, sc.motion(sc.parameters()), sc.times())
    ft = forces(tr, robot, sc.terrain)
    return {"max_residual": tr.residual.max(), "min_normal_force": ft.normal.min(),
            "max_normal_force": ft.normal.max(), "max_roll": np.abs(tr.column("psi_1")).max(),
            "max_pitch": np.abs(tr.column("theta_1")).max(),
            "max_rocker_excursion": np.abs(tr.q[:, [c.rocker_q for c in robot.corners]]).max(),
            "peak_wheel_torque": np.abs(ft.torque).max(),
            "feasible": float(ft.feasible.all())}


def test_the_sweep_is_a_loop_of_single_runs(tmp_path):
    """A grid of four runs on the embedded cluster (two workers): every metric equals the plain
    loop's, run by run, to the last bit; the dataset has one row per run, written as Parquet;
    a user's metric is called with the run."""
    (tmp_path / "mymetrics.py").write_text(
        "def mean_power(run):\n    return float(run.forces.power.sum(axis=1).mean())\n")
    sys.path.insert(0, str(tmp_path))
    try:
        path = _sweep_file(tmp_path, '[[metric]]\nname = "mean_power"\n'
                                     'callable = "mymetrics:mean_power"\n' + GRID)
        assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "2",
                     "--quiet"]) == 0
    finally:
        sys.path.remove(str(tmp_path))
    table = read_results(tmp_path / "out" / "s")
    assert len(table) == 4 and (table["status"] == "ok").all()
    assert len(list((tmp_path / "out" / "s").glob("run-*.parquet"))) == 4
    assert pd.read_parquet(tmp_path / "out" / "s").shape[0] == 4  # the folder is a dataset
    for _, row in table.iterrows():
        want = _plain_loop(tmp_path, {"terrain.height": row["terrain.height"],
                                      "rocker.spring_stiffness": row["rocker.spring_stiffness"]})
        for name, value in want.items():
            assert row[name] == value, (name, row[name], value)
        assert math.isfinite(row["mean_power"])


def test_a_failed_run_is_a_row(tmp_path):
    """A run whose solve fails (a stiffness too soft to hold the robot: a rocker leaves its
    range) is a row with its typed error; the others are solved."""
    path = _sweep_file(tmp_path, '[[axis]]\nkey = "rocker.spring_stiffness"\n'
                                 'values = [0.5, 120.0]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--quiet"]) == 0
    table = read_results(tmp_path / "out" / "s")
    bad = table[table["rocker.spring_stiffness"] == 0.5].iloc[0]
    good = table[table["rocker.spring_stiffness"] == 120.0].iloc[0]
    assert bad["status"] == "error" and bad["error_type"] and bad["error"]
    assert math.isnan(bad["max_roll"])
    assert good["status"] == "ok"


def test_a_killed_sweep_resumes(tmp_path):
    """SIGKILL a local sweep after some runs have finished; start it again: the result set is
    complete, each run once, and the finished results unchanged byte for byte."""
    body = ('[[axis]]\nkey = "rocker.spring_stiffness"\nvalues = [60.0, 80.0, 100.0, 120.0, '
            '140.0, 160.0, 180.0, 200.0]\n[[axis]]\nkey = "terrain.height"\n'
            'values = [0.01, 0.015, 0.02]\n')
    path = _sweep_file(tmp_path, body)
    folder = tmp_path / "out" / "s"
    proc = subprocess.Popen([str(EXE), "sweep", str(path), "--out", str(tmp_path / "out"),
                             "--workers", "1", "--quiet"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(list(folder.glob("run-*.parquet"))) < 3:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    finished = {p.name: p.read_bytes() for p in folder.glob("run-*.parquet")}
    assert 3 <= len(finished) < 24
    # what a kill in the middle of a write leaves (a half-written result, a half-written
    # description, of a process that is gone): removed on the next start, never read as results
    dead = 2 ** 22 + 1  # above Linux's largest pid
    (folder / f".run-0123456789abcdef.parquet.robotnik-{dead}.abcdefgh.tmp").write_bytes(b"PAR1")
    (folder / f"._sweep.json.robotnik-{dead}.abcdefgh.tmp").write_text('{"half": ')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--quiet"]) == 0
    after = {p.name: p.read_bytes() for p in folder.glob("run-*.parquet")}
    assert all(after[n] == b for n, b in finished.items())
    table = read_results(folder)
    ids = [r for r, _ in load_sweep(path).runs()]
    assert sorted(table["run_id"]) == sorted(ids) and table["run_id"].is_unique
    assert not list(folder.glob(".*tmp"))


def test_a_real_scheduler_and_worker(tmp_path):
    """A dask scheduler and a worker started as processes on localhost; the sweep runs through
    --scheduler, as on a cluster."""
    sched_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(sched_file)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not sched_file.is_file() or not sched_file.read_text().strip():
            assert time.monotonic() < deadline and scheduler.poll() is None
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                   "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        path = _sweep_file(tmp_path, GRID)
        assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler", address,
                     "--quiet"]) == 0
        table = read_results(tmp_path / "out" / "s")
        assert len(table) == 4 and (table["status"] == "ok").all()
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.terminate()
                p.wait(timeout=30)


def test_the_figures(tmp_path):
    table = pd.DataFrame({"k": [1.0, 1.0, 2.0, 2.0], "h": [0.1, 0.2, 0.1, 0.2],
                          "m": [1.0, 2.0, 3.0, 4.0], "status": ["ok"] * 4})
    one = sweep_figure(table[table["h"] == 0.1], "m", ["k"])
    two = sweep_figure(table, "m", ["k", "h"])
    assert one.axes[0].get_xlabel() == "k" and len(two.axes) == 2  # the heat map's colour bar
    image = two.axes[0].images[0].get_array()
    assert np.array_equal(np.asarray(image), [[1.0, 3.0], [2.0, 4.0]])
    lines = sweep_figure(table, "m", ["k", "h"], kind="lines")
    drawn = {ln.get_label(): (list(ln.get_xdata()), list(ln.get_ydata()))
             for ln in lines.axes[0].get_lines()}
    assert drawn == {"h = 0.1": ([1.0, 2.0], [1.0, 3.0]), "h = 0.2": ([1.0, 2.0], [2.0, 4.0])}


def test_the_figures_show_failed_runs_and_refuse_ambiguous_points():
    """A failed run is drawn as a failure (its error type in a grey cell, a cross on the floor of
    a line plot), not as a blank; several runs on one point of the figure are refused."""
    table = pd.DataFrame({"k": [1.0, 1.0, 2.0, 2.0], "h": [0.1, 0.2, 0.1, 0.2],
                          "m": [1.0, 2.0, 3.0, np.nan], "status": ["ok", "ok", "ok", "error"],
                          "error_type": [None, None, None, "LiftOffError"]})
    heat = sweep_figure(table, "m", ["k", "h"]).axes[0]
    image = np.ma.filled(np.asarray(heat.images[0].get_array(), dtype=float), np.nan)
    assert np.isnan(image[1, 1]) and image[0, 1] == 3.0
    labels = {t.get_text(): t.get_position() for t in heat.texts}
    assert labels["LiftOff"] == (1, 1) and len(heat.patches) == 1
    line = sweep_figure(table, "m", ["k", "h"], kind="lines").axes[0]
    (cross,) = [ln for ln in line.get_lines() if ln.get_label().startswith("failed")]
    assert cross.get_label() == "failed (LiftOffError)" and list(cross.get_xdata()) == [2.0]
    twice = pd.concat([table, table])
    with pytest.raises(SweepError, match="share their point"):
        sweep_figure(twice, "m", ["k", "h"])
    with pytest.raises(SweepError, match="no column 'speed'"):
        sweep_figure(table, "m", ["speed"])
    with pytest.raises(SweepError, match="'heatmap' \\(two\\)"):
        sweep_figure(table[table["h"] == 0.1], "m", ["k"], kind="heatmap")


def test_a_drive_base_over_logs_and_parameters(tmp_path):
    """A sweep of odometry logs (an axis of input files) × the slip map's expansion χ: each row's
    odometry error equals what ``robotnik-pin drive LOG --parameters FILE`` reports for the same
    log and parameters (its streamed odometry table), and the log's own χ drives it best; the
    tables option writes each run's table beside the dataset."""
    from robotnik_pin.motion.calibration import synthetic_log, write_odometry_log, write_parameters

    base = rp.load_robot().params.with_overrides({"slip": {"model": "icr", "chi": 2.0}})
    t = np.linspace(0.0, 4.0, 81)
    for i, (wr, wl) in enumerate(((7.0, 4.0), (5.0, 6.5))):
        rates = np.column_stack([np.full(t.size, wr), np.full(t.size, wl)])
        write_odometry_log(tmp_path / f"log{i}.csv", synthetic_log(base, t, rates))
    body = ('base = "log0.csv"\ndt = 0.02\ntables = true\nmetrics = ["odometry_error", '
            '"max_residual", "feasible"]\n[[axis]]\nkey = "input"\nvalues = ["log0.csv", '
            '"log1.csv"]\n[[axis]]\nkey = "slip.chi"\nvalues = [1.0, 2.0]\n'
            '[[axis]]\nkey = "slip.model"\nvalues = ["icr"]\n')
    path = _write(tmp_path, "d.toml", 'name = "d"\n' + body)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--quiet"]) == 0
    table = read_results(tmp_path / "out" / "d")
    assert len(table) == 4 and (table["status"] == "ok").all()
    for _, row in table.iterrows():
        p = base.with_overrides({"slip": {"chi": row["slip.chi"]}})
        write_parameters(tmp_path / "p.toml", p)
        out = tmp_path / f"drive_{row['run_id']}"
        assert main(["drive", str(tmp_path / row["input"]), "--parameters",
                     str(tmp_path / "p.toml"), "--dt", "0.02", "--out", str(out),
                     "--quiet"]) == 0
        odo = pd.read_csv(out / f"{Path(row['input']).stem}_odometry.csv")
        assert row["odometry_error"] == pytest.approx(odo["position_error"].iloc[-1], abs=1e-12)
    # the log's own χ drives it best, far better than ideal rolling (what is left: the chassis'
    # roll and pitch of the gain law, which the planar map that wrote the log has not)
    for _, group in table.groupby("input"):
        errors = dict(zip(group["slip.chi"], group["odometry_error"], strict=True))
        assert errors[2.0] < 0.05 * errors[1.0]
    tables = sorted((tmp_path / "out" / "d_tables").glob("run-*.parquet"))
    assert len(tables) == 4
    run = pd.read_parquet(tables[0])
    assert "x_1" in run.columns and len(run) == 201  # 0 … 4 s at dt = 0.02 s
    assert pd.read_parquet(tmp_path / "out" / "d").shape[0] == 4  # the dataset alone
