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
from robotnik_pin.trajectory import csv_columns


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
    from robotnik_pin.parameters import default_parameters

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


def test_console_script_is_installed(tmp_path):
    beside = Path(sys.executable).parent / "robotnik-pin"  # the venv's bin, even if not on PATH
    exe = str(beside) if beside.is_file() else shutil.which("robotnik-pin")
    assert exe is not None
    res = subprocess.run([exe, "case", "B", "--duration", "0.1", "--out", str(tmp_path)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "case_B.csv").is_file()
