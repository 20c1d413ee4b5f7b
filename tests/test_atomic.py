"""Nothing is lost, and nothing is left behind: atomic files, atomic groups, stale clean-up.

Failures are injected in the middle of writes (a writer that raises after writing part of a file,
between the CSV and the PNG), and a real ``robotnik-pin`` process is killed with SIGKILL during
its writes. The truth is the old files' bytes, kept before the run, and the folder's listing.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import robotnik_pin.views.outputs as outputs
from robotnik_pin.core.trajectory import simulate, simulate_to, time_grid
from robotnik_pin.exceptions import OutputError
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.util.io import (
    COMMIT_MARKER,
    STAGE_PREFIX,
    OutputGroup,
    atomic_path,
    atomic_write_text,
    clean_stale,
)
from robotnik_pin.views.outputs import CsvSink, run_to_files, write_trajectory_outputs

CLI = Path(sys.executable).with_name("robotnik-pin")
OLD = {"case_C.csv": b"t,x_1\n0,1\n", "case_C.png": b"\x89PNG old figure"}


class Boom(RuntimeError):
    """The injected failure."""


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def put_old(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in OLD.items():
        (folder / name).write_bytes(data)


def assert_old_intact(folder: Path, extra: tuple[str, ...] = ()) -> None:
    for name, data in OLD.items():
        assert (folder / name).read_bytes() == data, f"{name} was changed"
    assert listing(folder) == sorted([*OLD, *extra])


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# ----------------------------------------------------------------------------------------------
# One file
# ----------------------------------------------------------------------------------------------
def test_atomic_path_failure_mid_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "case_C.csv"
    target.write_bytes(b"old content\n")
    with pytest.raises(Boom), atomic_path(target) as tmp:
        with open(tmp, "w") as fh:
            fh.write("new, half writ")
            fh.flush()
            raise Boom
    assert target.read_bytes() == b"old content\n"
    assert listing(tmp_path) == ["case_C.csv"]


def test_atomic_path_success_leaves_only_the_target(tmp_path):
    target = tmp_path / "case_C.csv"
    target.write_bytes(b"old content\n")
    with atomic_path(target) as tmp:
        assert tmp != target and tmp.parent == tmp_path
        assert str(os.getpid()) in tmp.name
        tmp.write_text("new\n")
        assert target.read_bytes() == b"old content\n"  # not replaced before the end
    assert target.read_bytes() == b"new\n"
    assert listing(tmp_path) == ["case_C.csv"]
    atomic_write_text(tmp_path / "b.txt", "x")
    assert listing(tmp_path) == ["b.txt", "case_C.csv"]


# ----------------------------------------------------------------------------------------------
# A group of files
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_c(robot):
    spec = case_motion("C", robot.params, duration=0.5)
    times = time_grid(0.5, 0.01)
    return spec, times, simulate(robot, spec.motion, times, name="case_C")


def test_failure_between_csv_and_png_keeps_the_old_group(short_c, tmp_path, monkeypatch):
    _, _, traj = short_c
    put_old(tmp_path)

    def failing_save(fig, path):
        Path(path).write_bytes(b"\x89PNG half")
        raise Boom

    monkeypatch.setattr(outputs, "save_figure", failing_save)
    with pytest.raises(Boom):
        write_trajectory_outputs(traj, tmp_path, "case_C")
    assert_old_intact(tmp_path)


def test_failure_mid_csv_stream_keeps_the_old_group(robot, short_c, tmp_path, monkeypatch):
    spec, times, _ = short_c
    put_old(tmp_path)
    original = CsvSink.write
    calls = []

    def write_then_fail(self, start, chunk):
        calls.append(start)
        original(self, start, chunk)  # part of the file is on disk
        if len(calls) == 2:
            assert self.path.stat().st_size > 0
            raise Boom

    monkeypatch.setattr(CsvSink, "write", write_then_fail)
    with pytest.raises(Boom):
        run_to_files(simulate_to, robot, spec.motion, times, tmp_path, "case_C", chunk_size=10)
    assert calls == [0, 10]
    assert_old_intact(tmp_path)


def test_failure_in_the_figure_after_a_streamed_csv(robot, short_c, tmp_path, monkeypatch):
    spec, times, _ = short_c
    put_old(tmp_path)

    def failing_figure(*args, **kwargs):
        raise Boom

    monkeypatch.setattr(outputs, "case_figure", failing_figure)
    with pytest.raises(Boom):
        run_to_files(simulate_to, robot, spec.motion, times, tmp_path, "case_C", chunk_size=10)
    assert_old_intact(tmp_path)


def test_a_directory_in_the_way_is_refused_before_anything_moves(short_c, tmp_path):
    _, _, traj = short_c
    put_old(tmp_path)
    (tmp_path / "case_C.png").unlink()
    (tmp_path / "case_C.png").mkdir()
    with pytest.raises(OutputError, match=r"case_C\.png.*directory"):
        write_trajectory_outputs(traj, tmp_path, "case_C")
    assert (tmp_path / "case_C.csv").read_bytes() == OLD["case_C.csv"]
    assert listing(tmp_path) == ["case_C.csv", "case_C.png"]


def test_group_success_replaces_everything_and_leaves_nothing(short_c, tmp_path):
    _, _, traj = short_c
    put_old(tmp_path)
    paths = write_trajectory_outputs(traj, tmp_path, "case_C")
    assert listing(tmp_path) == ["case_C.csv", "case_C.png"] == sorted(p.name for p in paths)
    assert (tmp_path / "case_C.csv").read_bytes() != OLD["case_C.csv"]
    assert len(pd.read_csv(tmp_path / "case_C.csv")) == traj.t.size


def test_group_names_must_be_plain(tmp_path):
    with OutputGroup(tmp_path) as g:
        for bad in ("../x.csv", "a/b.csv", "", "..", COMMIT_MARKER):
            with pytest.raises(OutputError):
                g.path(bad)
        g.path("ok.txt").write_text("ok")
    assert listing(tmp_path) == ["ok.txt"]


# ----------------------------------------------------------------------------------------------
# What dead runs leave behind
# ----------------------------------------------------------------------------------------------
def test_clean_stale_rolls_committed_stages_forward_and_drops_the_rest(tmp_path):
    put_old(tmp_path)
    pid = dead_pid()
    # A committed stage, killed after moving the CSV but before the PNG.
    committed = tmp_path / f"{STAGE_PREFIX}{pid}.abcd1234"
    committed.mkdir()
    (committed / "case_C.png").write_bytes(b"new png")
    (committed / COMMIT_MARKER).write_text(json.dumps({"pid": pid, "files": ["case_C.csv",
                                                                            "case_C.png"]}))
    (tmp_path / "case_C.csv").write_bytes(b"new csv")  # already moved
    # An uncommitted stage, killed while writing.
    uncommitted = tmp_path / f"{STAGE_PREFIX}{pid}.efgh5678"
    uncommitted.mkdir()
    (uncommitted / "case_D.csv").write_bytes(b"half")
    # Temporary files: ours of a dead process, ours in the old naming, and a stranger's.
    (tmp_path / f".case_C.csv.robotnik-{pid}.k2j4h6g8.tmp").write_bytes(b"x")
    (tmp_path / ".case_C.csv.a1b2c3d4.tmp").write_bytes(b"x")
    (tmp_path / ".notes.a1b2c3d4.tmp").write_bytes(b"not ours")
    # A live process's stage and temp file (our parent: alive, started before them).
    live = os.getppid()
    (tmp_path / f"{STAGE_PREFIX}{live}.live0000").mkdir()
    (tmp_path / f".case_C.png.robotnik-{live}.live0000.tmp").write_bytes(b"x")
    # Our own pid, not registered by this process: left by an earlier process with our pid.
    (tmp_path / f".x.csv.robotnik-{os.getpid()}.mine0000.tmp").write_bytes(b"x")
    handled = clean_stale(tmp_path)
    assert len(handled) == 5
    assert (tmp_path / "case_C.csv").read_bytes() == b"new csv"
    assert (tmp_path / "case_C.png").read_bytes() == b"new png"
    assert listing(tmp_path) == sorted([
        ".notes.a1b2c3d4.tmp", f"{STAGE_PREFIX}{live}.live0000",
        f".case_C.png.robotnik-{live}.live0000.tmp", "case_C.csv", "case_C.png"])


def test_each_run_cleans_its_folder_first(short_c, tmp_path):
    _, _, traj = short_c
    pid = dead_pid()
    stage = tmp_path / f"{STAGE_PREFIX}{pid}.zzzz0000"
    stage.mkdir()
    (stage / "case_C.csv").write_bytes(b"half")
    (tmp_path / ".case_C.png.q1w2e3r4.tmp").write_bytes(b"x")
    write_trajectory_outputs(traj, tmp_path, "case_C")
    assert listing(tmp_path) == ["case_C.csv", "case_C.png"]


# ----------------------------------------------------------------------------------------------
# SIGKILL of a real run
# ----------------------------------------------------------------------------------------------
def _start(out: Path, duration: str, dt: str) -> subprocess.Popen:
    return subprocess.Popen([str(CLI), "case", "C", "--duration", duration, "--dt", dt,
                             "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)


def _wait_for(proc: subprocess.Popen, found, timeout: float = 240.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hit = found()
        if hit:
            return hit
        if proc.poll() is not None:
            pytest.fail(f"the run ended before the kill: {proc.stderr.read().decode()}")
        time.sleep(0.002)
    proc.kill()
    pytest.fail("the awaited write never started")


def _stages(out: Path) -> list[Path]:
    return [p for p in out.iterdir() if p.name.startswith(STAGE_PREFIX)]


def _rerun_and_check(out: Path) -> None:
    done = subprocess.run([str(CLI), "case", "C", "--duration", "0.5", "--dt", "0.01",
                           "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert listing(out) == ["case_C.csv", "case_C.png"]  # no stage, no temporary file
    frame = pd.read_csv(out / "case_C.csv")
    assert len(frame) == 51 and frame.shape[1] == 307
    assert (out / "case_C.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sigkill_while_streaming_the_csv(tmp_path):
    out = tmp_path / "out"
    put_old(out)
    proc = _start(out, "60", "0.001")

    def csv_growing():
        for stage in _stages(out):
            csv = stage / "case_C.csv"
            with contextlib.suppress(FileNotFoundError):
                if csv.stat().st_size > len("t,x_1,dx_1"):  # rows after the header
                    return stage
        return None

    stage = _wait_for(proc, csv_growing)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert stage.name.startswith(f"{STAGE_PREFIX}{proc.pid}.")
    assert stage.exists()  # killed mid-write: the stage is still there
    assert_old_intact(out, extra=(stage.name,))
    _rerun_and_check(out)


def test_sigkill_while_saving_the_figure(tmp_path):
    out = tmp_path / "out"
    put_old(out)
    proc = _start(out, "2", "0.001")

    def png_temp():
        for stage in _stages(out):
            try:
                temps = [p for p in stage.iterdir() if p.name.startswith(".case_C.png.robotnik-")]
            except FileNotFoundError:  # committed and removed meanwhile: the poll fails below
                continue
            if temps:
                return stage
        return None

    stage = _wait_for(proc, png_temp)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (stage / "case_C.csv").stat().st_size > 1000  # the whole CSV was staged
    assert_old_intact(out, extra=(stage.name,))
    _rerun_and_check(out)


def test_a_live_group_of_this_process_survives_another_groups_clean_up(tmp_path):
    (tmp_path / "b").mkdir()
    with OutputGroup(tmp_path / "a") as outer:
        outer.path("one.csv").write_text("1\n")
        with OutputGroup(tmp_path / "b" / ".." / "a") as inner:  # same folder, other spelling
            inner.path("two.csv").write_text("2\n")
        assert outer.stage is not None and (outer.stage / "one.csv").exists()
    assert listing(tmp_path / "a") == ["one.csv", "two.csv"]
