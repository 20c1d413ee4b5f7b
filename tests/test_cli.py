"""The command line: outputs, errors, and atomic writes that never clobber a good file."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from robotnik_pin.cli import main
from robotnik_pin.core.trajectory import csv_columns


def test_case_writes_csv_and_png(tmp_path, capsys):
    assert main(["case", "A", "--duration", "0.5", "--dt", "0.01", "--out", str(tmp_path)]) == 0
    df = pd.read_csv(tmp_path / "case_A.csv")
    assert list(df.columns) == csv_columns()
    assert len(df.columns) == 1 + 17 * 6 * 3
    assert len(df) == 51
    assert df["theta_6"].iloc[-1] == pytest.approx(3.0, abs=1e-12)
    png = (tmp_path / "case_A.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left
    assert "a.1.2.2" in capsys.readouterr().out


def test_case_c_options(tmp_path):
    assert main(["case", "c", "--duration", "0.2", "--radius", "3", "--velocity", "0.5",
                 "--out", str(tmp_path)]) == 0
    df = pd.read_csv(tmp_path / "case_C.csv")
    # The CM runs on the circle of radius R_c + h·sin|ψ1| (roll shift), ψ1 = K_bal v²/R_c.
    psi = 0.03 * 0.5**2 / 3.0
    expected = 0.5 * (3.0 + 0.24 * np.sin(psi)) / 3.0
    assert df["dx_1"].iloc[0] == pytest.approx(expected, abs=1e-12)


def test_failed_run_keeps_the_good_files(tmp_path, capsys):
    assert main(["case", "C", "--duration", "0.2", "--out", str(tmp_path)]) == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    # A run that fails in the middle: a roll gain so large that a wheel cannot reach the ground.
    params = tmp_path / "bad.toml"
    from robotnik_pin.robot.parameters import default_parameters

    d = default_parameters().to_dict()
    d["driving"]["roll_gain"] = 3.0
    params.write_text("\n".join(f"[{s}]\n" + "\n".join(f"{k} = {v!r}" for k, v in t.items())
                                for s, t in d.items()))
    code = main(["case", "C", "--duration", "0.2", "--out", str(tmp_path),
                 "--parameters", str(params)])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("robotnik-pin: error:") and "ground" in err
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.suffix != ".toml"}
    assert after == before


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["case", "C", "--radius", "0.1"], "a/2"),
        (["case", "A", "--velocity", "1"], "case C only"),
        (["case", "A", "--duration", "1", "--dt", "0.3"], "multiple of dt"),
    ],
)
def test_bad_inputs_exit_with_the_projects_error(tmp_path, capsys, argv, words):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_nan_option_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit):
        main(["case", "C", "--radius", "nan"])
    assert "positive finite" in capsys.readouterr().err


def test_modes_listing(capsys):
    assert main(["modes"]) == 0
    out = capsys.readouterr().out
    assert "a.1.2.2" in out and "a.2.2" in out and "b.2.3" in out
    rows = [line.split(None, 1) for line in out.splitlines() if line[:1] in "abcd"]
    # The wheel-driven mode, beyond the paper's table, is listed last.
    assert rows[-1][0] == "a.w" and "rear wheels' angles" in rows[-1][1]
    rows = rows[:-1]
    codes = [code for code, _ in rows]
    # 4 surfaces × (3 straight lines × 3 motions + 3 curve motions), sorted field by field.
    assert len(codes) == 48
    assert codes == sorted(codes, key=lambda c: [int(x) if x.isdigit() else x
                                                 for x in c.split(".")])
    implemented = [rest for code, rest in rows if rest.startswith("implemented")]
    assert len(implemented) == 48  # every surface: a with either closure, b, c, d on the springs
    closures = {code: rest.split()[1] for code, rest in rows}
    assert all(closures[c] == ("paper|springs" if c.startswith("a.") else "springs")
               for c in codes)
    assert all("horizontal or sloping" in rest for code, rest in rows if code.startswith("a."))


def test_console_script_is_installed(tmp_path):
    beside = Path(sys.executable).parent / "robotnik-pin"  # the venv's bin, even if not on PATH
    exe = str(beside) if beside.is_file() else shutil.which("robotnik-pin")
    assert exe is not None
    res = subprocess.run([exe, "case", "B", "--duration", "0.1", "--out", str(tmp_path)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "case_B.csv").is_file()


def test_case_d_writes_the_path_from_above(tmp_path):
    assert main(["case", "D", "--duration", "6", "--out", str(tmp_path)]) == 0
    for name in ("case_D.csv", "case_D.png", "case_D_path.png"):
        assert (tmp_path / name).is_file()
    df = pd.read_csv(tmp_path / "case_D.csv")
    assert df["t"].iloc[-1] == pytest.approx(6.0)


def test_run_scenario(tmp_path):
    from robotnik_pin.motion.scenario import example_scenarios

    path = example_scenarios()["s-curve"]
    assert main(["run", str(path), "--out", str(tmp_path)]) == 0
    df = pd.read_csv(tmp_path / "s-curve.csv")
    assert list(df.columns) == csv_columns()
    assert (tmp_path / "s-curve.png").is_file() and (tmp_path / "s-curve_path.png").is_file()


def test_invalid_scenario_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\ndt = 0.01\n[[section]]\nkind = "line"\nlength = 1.0\n'
                   'speed = 0.5\nmotion = "constant"\ncolour = "red"\n')
    out = tmp_path / "o"
    assert main(["run", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "section 0" in err and "colour" in err
    assert not out.exists()


def test_paper_formulation_writes_the_same_csv(tmp_path):
    a, b = tmp_path / "pin", tmp_path / "paper"
    assert main(["case", "C", "--duration", "0.5", "--out", str(a)]) == 0
    assert main(["case", "C", "--duration", "0.5", "--out", str(b), "--formulation", "paper"]) == 0
    da, db = pd.read_csv(a / "case_C.csv"), pd.read_csv(b / "case_C.csv")
    assert list(da.columns) == list(db.columns)
    assert np.max(np.abs(da.to_numpy() - db.to_numpy())) <= 1e-9


def test_equations_breakdown(capsys):
    import json

    assert main(["equations"]) == 0
    out = capsys.readouterr().out
    for words in ("102 variables", "100 equations", "theta_6, theta_8", "(a) revolute pairs",
                  "rank 100", "1–40", "97–100"):
        assert words in out, words
    assert main(["equations", "--mode", "a.2.2", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [g["count"] for g in info["groups"]] == [40, 24, 16, 16, 4]
    assert info["variables"] == 102 and info["reduced"]["rank"] == 100
    assert main(["equations", "--mode", "x.1"]) == 2

    assert "unknown driving-mode code" in capsys.readouterr().err


def test_equations_show_the_rows_a_mode_chooses(capsys):
    """Path-driven: six chassis rows in both problems and the paper's drivers; wheel-driven: x, y, φ
    held in the position problem only, three velocity-level rolling rows and the encoders."""
    import json

    assert main(["equations", "--mode", "a.w", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    rows = {r["row"]: r["problems"] for r in info["rows"]}
    assert info["plan"] == {"prescribed": ["z", "theta", "psi"], "planar": "rolling",
                            "drivers": "encoder", "suspension": "paper"}
    assert [rows[c] for c in ("chassis_x", "chassis_y", "chassis_phi")] == ["position"] * 3
    assert [rows[c] for c in ("rolling_speed", "rolling_lateral", "rolling_yaw")] == (
        ["velocity"] * 3)
    assert rows["encoder_6"] == rows["chassis_z"] == "position+velocity"
    assert "driver_6" not in rows
    assert sum(p != "velocity" for p in rows.values()) == 14  # square position problem
    assert sum(p != "position" for p in rows.values()) == 14  # square velocity problem
    assert main(["equations", "--mode", "a.1.2.2", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    rows = {r["row"]: r["problems"] for r in info["rows"]}
    assert len(rows) == 14 and set(rows.values()) == {"position+velocity"}
    assert "driver_6" in rows and "chassis_x" in rows and info["equations"] == 100
    assert main(["equations", "--mode", "a.w"]) == 0
    out = capsys.readouterr().out
    assert "rolling_speed" in out and "velocity level" in out

def test_equations_list_the_102_variables(capsys):
    import json

    # Point-major, 6 coordinates per point, points 1–17 (the CSV's column order).
    expected = [f"{c}_{i}" for i in range(1, 18) for c in ("x", "y", "z", "phi", "theta", "psi")]
    assert main(["equations"]) == 0
    out = capsys.readouterr().out
    listed = [name.strip() for line in out.split("the 102 variables", 1)[1].splitlines()[1:]
              for name in line.split(",")]
    assert listed == expected
    assert main(["equations", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["variable_names"] == expected


def _package_files() -> dict[str, bytes]:
    import robotnik_pin

    root = Path(robotnik_pin.__file__).parent
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def test_urdf_without_output_prints_and_writes_nothing(tmp_path):
    """``urdf -p FILE`` without ``-o`` prints the URDF; the installed package is left alone."""
    from robotnik_pin.robot.parameters import default_parameters, load_parameters
    from robotnik_pin.robot.urdf_build import build_urdf

    d = default_parameters().to_dict()
    d["wheel"]["radius"] = 0.12
    params = tmp_path / "big_wheels.toml"
    params.write_text("\n".join(f"[{s}]\n" + "\n".join(f"{k} = {v!r}" for k, v in t.items())
                                for s, t in d.items()))
    before = _package_files()
    beside = Path(sys.executable).parent / "robotnik-pin"
    res = subprocess.run([str(beside), "urdf", "-p", str(params)], capture_output=True,
                         text=True, check=False, cwd=tmp_path, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout == build_urdf(load_parameters(params))
    assert 'radius="0.12"' in res.stdout
    assert _package_files() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big_wheels.toml"]


def test_urdf_to_a_file_and_update_shipped(tmp_path, monkeypatch, capsys):
    from robotnik_pin.robot import urdf_build
    from robotnik_pin.robot.parameters import default_parameters

    out = tmp_path / "sub" / "my.urdf"
    assert main(["urdf", "-o", str(out)]) == 0
    assert out.read_text() == urdf_build.build_urdf(default_parameters())
    shipped = tmp_path / "shipped.urdf"
    monkeypatch.setattr(urdf_build, "shipped_urdf_path", lambda: shipped)
    capsys.readouterr()
    assert main(["urdf", "--update-shipped"]) == 0
    assert capsys.readouterr().out.strip() == str(shipped)
    assert shipped.read_text() == out.read_text()
    assert main(["urdf", "--update-shipped", "-o", str(out)]) == 2
    assert "--update-shipped" in capsys.readouterr().err
    assert main(["urdf", "-o", str(tmp_path)]) == 2  # a folder, not a file name
    assert "is a directory" in capsys.readouterr().err


def _stderr_on_a_terminal(argv: list[str]) -> str:
    """Run the console script with stderr on a pseudo-terminal; return what it showed there."""
    import fcntl
    import os
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 24 × 100
    beside = Path(sys.executable).parent / "robotnik-pin"
    proc = subprocess.Popen([str(beside), *argv], stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=120) == 0
    return b"".join(chunks).decode(errors="replace")


def test_progress_bar_only_on_a_terminal_and_not_with_quiet(tmp_path):
    argv = ["case", "A", "--duration", "0.5", "--out", str(tmp_path)]
    shown = _stderr_on_a_terminal(argv)
    assert "case A (pinocchio)" in shown and "51/51" in shown and "100%" in shown
    assert _stderr_on_a_terminal([*argv, "--quiet"]) == ""
    beside = Path(sys.executable).parent / "robotnik-pin"
    res = subprocess.run([str(beside), *argv], capture_output=True, text=True, check=False,
                         timeout=120)
    assert res.returncode == 0 and res.stderr == ""  # not a terminal: no bar



def test_equations_of_the_springs_closure(capsys):
    """Surfaces b–d (and a with --suspension springs): 21 rows for 14 + 7 unknowns, the chassis
    rows x, y, φ only, ten equilibrium rows; the paper's closure off surface a is refused."""
    import json

    for argv in (["--mode", "d.2.2"], ["--mode", "a.1.2.1", "--suspension", "springs"]):
        assert main(["equations", *argv, "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        groups = [r["group"] for r in info["rows"]]
        assert len(info["rows"]) == len(info["unknowns"]) == 21
        assert groups.count("equilibrium") == 10 and groups.count("chassis") == 3
        assert info["plan"]["suspension"] == "springs"
        assert [u["unknown"] for u in info["unknowns"][14:]] == [
            "normal_6", "normal_7", "normal_8", "normal_9", "longitudinal_6", "longitudinal_8",
            "lateral_ratio"]
    assert main(["equations", "--mode", "b.2.1"]) == 0
    assert "21 unknowns = 14 (q, tangent space) + 7 forces" in capsys.readouterr().out
    assert main(["equations", "--mode", "b.2.1", "--suspension", "paper"]) == 2
    assert "flat ground (surface a)" in capsys.readouterr().err
