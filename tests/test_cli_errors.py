"""Every bad input of issue 8 §2 ends in one clean line: exit 2, ``robotnik-pin: error: …`` naming
the culprit, no traceback, and nothing written.

"Nothing written" is checked on the whole working folder of the test (inputs, an output folder with
files from an earlier run, and everything around it): the same files, byte for byte, afterwards —
no new file, no hidden temporary or probe file, no folder.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from robotnik_pin.cli import main
from robotnik_pin.robot.parameters import default_parameters

EXE = Path(sys.executable).parent / "robotnik-pin"


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` (hidden ones too): file → its bytes, folder → None."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


def _parameters(tmp: Path, section: str, key: str, value: float) -> Path:
    d = default_parameters().to_dict()
    d[section][key] = value
    path = tmp / f"p_{section}_{key}_{len(list(tmp.glob('p_*')))}.toml"
    path.write_text("\n".join(f"[{s}]\n" + "\n".join(f"{k} = {v!r}" for k, v in t.items())
                              for s, t in d.items()) + "\n")
    return path


def _scenario(tmp: Path, stem: str, *, name: str | None = None, dt: float = 0.01,
              length: float = 1.0, robot: str = "") -> Path:
    path = tmp / f"{stem}.toml"
    head = "" if name is None else f"name = {name}\n"
    path.write_text(f"{head}dt = {dt!r}\n[[section]]\nkind = \"line\"\nlength = {length!r}\n"
                    f"speed = 0.5\n{robot}")
    return path


@pytest.fixture()
def work(tmp_path):
    """A working folder: ``out/`` holds the files of an earlier run, ``file`` is a regular file."""
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "case_A.csv").write_bytes(b"t,x_1\n0,1\n")  # an earlier run's table
    (tmp_path / "out" / "s.csv").write_bytes(b"old\n")
    (tmp_path / "file").write_bytes(b"a regular file\n")
    (tmp_path / "out" / "case_C.csv").write_bytes(b"t,x_1\n0,2\n")  # a good table of case C
    (tmp_path / "out" / "case_C.png").mkdir()  # an output name taken by a folder
    return tmp_path


def _sweep(tmp: Path) -> Path:
    path = tmp / "bad_sweep.toml"
    path.write_text('name = "b"\nbase = "case-e"\n[[axis]]\nkey = "rocker.colour"\n'
                    'values = [1.0]\n')
    return path


def _wheels(tmp: Path, stem: str, text: str) -> str:
    path = tmp / f"{stem}.csv"
    path.write_text(text)
    return str(path)


GOOD_WHEELS = "t,theta_6,theta_8\n0,0,0\n0.1,0.5,0.4\n0.2,1.0,0.8\n0.3,1.5,1.2\n"


def _cases(w: Path) -> list[tuple[list[str], list[str]]]:
    """(argv, words the message must contain) for every input of the table of §2."""
    out = ["--out", str(w / "out")]
    long_name = '"' + "n" * 300 + '"'
    return [
        # huge runs
        (["case", "A", "--duration", "1e9", *out], ["duration", "1e+09"]),
        (["case", "A", "--dt", "1e-300", *out], ["duration/dt", "exceed the limit"]),
        (["case", "D", "--dt", "1e-300", *out], ["duration/dt", "exceed the limit"]),
        (["run", str(_scenario(w, "dt", dt=1e-300)), *out],
         ["dt.toml", "duration/dt", "exceed the limit", "--max-configurations"]),
        (["run", str(_scenario(w, "l12", length=1e12)), *out], ["l12.toml", "'length'", "1e+12"]),
        (["run", str(_scenario(w, "l300", length=1e300)), *out], ["'length'", "1e+300"]),
        (["run", str(_scenario(w, "lim", length=10.0)), "--max-configurations", "100", *out],
         ["duration/dt", "2.001e+03 configurations exceed the limit of 1.000e+02"]),
        # parameters out of their physical range
        (["case", "A", "--parameters", str(_parameters(w, "driving", "response_time", 1e-300)),
          *out], ["driving.response_time", "1e-300", "[0.001, 10] s"]),
        (["case", "A", "--parameters", str(_parameters(w, "driving", "response_time", 1e-110)),
          *out], ["driving.response_time", "1e-110"]),
        (["case", "A", "--parameters", str(_parameters(w, "chassis", "width", 3.8e299)), *out],
         ["chassis.width", "3.8e+299", "[0.01, 10] m"]),
        (["urdf", "-p", str(_parameters(w, "chassis", "width", 3.8e299)), "-o",
          str(w / "out" / "x.urdf")], ["chassis.width"]),
        (["case", "A", "--parameters", str(_parameters(w, "wheel", "radius", 1e-300)), *out],
         ["wheel.radius", "[0.02, 1] m"]),
        (["case", "A", "--parameters", str(_parameters(w, "chassis", "mass", 1e300)), *out],
         ["chassis.mass", "1e+300"]),
        (["case", "A", "--parameters", str(_parameters(w, "chassis", "wheelbase", 0.2)), *out],
         ["chassis.wheelbase", "front and rear tyres"]),
        (["run", str(_scenario(w, "rt", robot="[robot]\ndriving = { response_time = 1e-300 }\n")),
          *out], ["robot.driving.response_time", "outside the range"]),
        (["case", "C", "--radius", "1e300", *out], ["radius", "1e+300"]),
        (["case", "C", "--velocity", "1e3", *out], ["velocity", "1000 m/s"]),
        # output folders that cannot be written
        (["case", "A", "--out", str(w / "file")], ["--out", "file", "not a directory"]),
        (["case", "A", "--out", str(w / "file" / "sub")], ["--out", "not a directory"]),
        (["urdf", "-o", str(w / "file" / "x.urdf")], ["-o", "not a directory"]),
        (["case", "A", "--out", "/proc/x"], ["--out /proc/x", "cannot create"]),
        (["case", "A", "--out", "/proc/self"], ["--out /proc/self", "not writable"]),
        # for root /proc passes os.access, but no file can be created there: the probe refuses it
        (["case", "A", "--out", "/proc"], ["--out /proc:", "not writable"]),
        (["case", "C", "--duration", "0.1", *out], ["case_C.png", "is a directory"]),
        (["report", "--quick", "--out", "/proc/x"], ["--out /proc/x", "cannot create"]),
        # scenario names are file stems
        (["run", str(_scenario(w, "nul", name='"a\\u0000b"')), *out], ["'name'", "\\x00"]),
        (["run", str(_scenario(w, "long", name=long_name)), *out], ["'name'", "300 characters"]),
        (["run", str(_scenario(w, "esc", name='"../escaped"')), *out], ["'name'", "'/'"]),
        (["run", str(_scenario(w, "sub", name='"sub/dir/name"')), *out], ["'name'", "'/'"]),
        (["run", str(_scenario(w, "hidden", name='".s"')), *out], ["'name'", "'.s'"]),
        # a scenario dt larger than its duration (1 m at 0.5 m/s: 2 s)
        (["run", str(_scenario(w, "bigdt", dt=5.0)), *out], ["'dt'", "duration", "2 s"]),
        # wheel logs of `drive`: the file, the column and the line
        (["drive", str(w / "missing.csv"), *out], ["missing.csv", "file not found"]),
        (["drive", _wheels(w, "unknown", "t,theta_6,theta_9\n0,0,0\n"), *out],
         ["unknown.csv", "line 1", "'theta_9'", "unknown column"]),
        (["drive", _wheels(w, "nan", GOOD_WHEELS.replace("0.5,0.4", "0.5,nan")), *out],
         ["nan.csv", "line 3", "column 'theta_8'", "NaN"]),
        (["drive", _wheels(w, "order", GOOD_WHEELS.replace("0.2,1.0", "0.1,1.0")), *out],
         ["order.csv", "line 4", "column 't'", "not strictly increasing"]),
        (["drive", _wheels(w, "few", "t,omega_6,omega_8\n0,1,1\n1,1,1\n"), *out],
         ["few.csv", "2 sample(s)", "at least 4"]),
        (["drive", _wheels(w, "fast", GOOD_WHEELS.replace("0.3,1.5", "0.3,150")), *out],
         ["fast.csv", "theta_6", "rate", "beyond"]),
        (["drive", _wheels(w, "good", GOOD_WHEELS), "--dt", "1.0", *out],
         ["--dt", "duration"]),
        (["drive", _wheels(w, "good2", GOOD_WHEELS), "--start", "0", "nan", "0", *out],
         ["start[1]", "finite"]),
        # the parser's own errors are one line too
        (["case", "A", "--dt", "nan", *out], ["argument --dt", "positive finite"]),
        # a sweep file's key that names nothing
        (["sweep", str(_sweep(w)), *out], ["bad_sweep.toml", "'axis.0.key'",
                                          "unknown robot parameter 'rocker.colour'"]),
        # the forces need the Pinocchio model's state
        (["case", "B", "--formulation", "paper", "--forces", *out],
         ["--forces", "Pinocchio model's state", "--formulation paper"]),
        (["run", str(_scenario(w, "s")), "--max-configurations", "0", *out],
         ["argument --max-configurations", "positive whole number"]),
    ]


def _run(argv, capsys) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # the parser exits
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_every_bad_input_is_one_clean_line(work, capsys):
    cases = _cases(work)
    before = _snapshot(work)
    failures = []
    for argv, words in cases:
        code, out, err = _run(argv, capsys)
        lines = err.splitlines()
        ok = (code == 2 and len(lines) == 1 and err.endswith("\n")
              and lines[0].startswith("robotnik-pin: error: ") and "Traceback" not in err
              and all(w in lines[0] for w in words) and out == "")
        if not ok:
            failures.append((argv[:2], code, err, words))
        after = _snapshot(work)
        if after != before:
            failures.append((argv[:2], "wrote", sorted(set(after) ^ set(before))))
    assert not failures, failures
    assert len(cases) == 43


def test_the_console_script_too(work):
    """A few of them through the installed console script: the real process, its real streams."""
    assert EXE.is_file()
    escaped = _scenario(work, "esc", name='"../escaped"')
    before = _snapshot(work)
    for argv, word in [
        (["case", "C", "--duration", "1e9", "--out", str(work / "out")], "duration"),
        (["case", "A", "--out", str(work / "file" / "sub")], "--out"),
        (["run", str(escaped), "--out", str(work / "out")], "'name'"),
    ]:
        res = subprocess.run([str(EXE), *argv], capture_output=True, text=True, check=False,
                             timeout=120)
        assert res.returncode == 2, res.stderr
        assert res.stderr.startswith("robotnik-pin: error: ") and res.stderr.count("\n") == 1
        assert word in res.stderr and "Traceback" not in res.stderr and res.stdout == ""
        assert _snapshot(work) == before


def test_a_failed_solve_removes_the_folder_it_created(tmp_path, capsys):
    """The output folder is created before the solve; if the solve fails it goes again."""
    params = _parameters(tmp_path, "driving", "roll_gain", 3.0)  # a wheel cannot reach the ground
    out = tmp_path / "new" / "deeper"
    code, _, err = _run(["case", "C", "--duration", "0.2", "--parameters", str(params),
                         "--out", str(out)], capsys)
    assert code == 2 and "ground" in err
    assert not (tmp_path / "new").exists()


def test_closed_stdout_ends_quietly():
    """``robotnik-pin equations | head -2``: the reader is gone before the command writes."""
    read, write = os.pipe()
    proc = subprocess.Popen([str(EXE), "equations"], stdout=write, stderr=subprocess.PIPE)
    os.close(write)
    with os.fdopen(read, "rb") as reader:
        reader.close()  # the reader exits at once, before the equations are computed
    _, err = proc.communicate(timeout=120)
    assert b"Traceback" not in err and b"BrokenPipe" not in err and err == b""
    assert proc.returncode == 1
    # The real pipeline: whether or not head is gone before the write, nothing on stderr.
    res = subprocess.run(["sh", "-c", f"'{EXE}' equations | head -2"], capture_output=True,
                         text=True, check=False, timeout=120)
    assert res.returncode == 0 and res.stderr == ""
    assert len(res.stdout.splitlines()) == 2 and res.stdout.startswith("driving mode a.1.2.2")


def test_the_output_check_uses_os_access(tmp_path, monkeypatch, capsys):
    """Permission bits are consulted too (they matter for non-root users)."""
    real_access = os.access
    target = tmp_path / "ro"
    target.mkdir()
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: (
        False if Path(p) == target else real_access(p, mode, **kw)))
    code, _, err = _run(["case", "A", "--duration", "0.1", "--out", str(target)], capsys)
    assert code == 2 and f"--out {target}: the folder is not writable" in err
    assert list(target.iterdir()) == []
