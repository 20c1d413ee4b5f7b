"""The package type-checks (mypy, configured in pyproject.toml) and passes ruff."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_mypy_on_the_package():
    api = pytest.importorskip("mypy.api", reason="mypy is in the 'test' extra")
    out, err, code = api.run(["--config-file", str(REPO / "pyproject.toml"),
                              str(REPO / "robotnik_pin")])
    assert code == 0, out + err


def test_ruff_on_package_and_tests():
    pytest.importorskip("ruff", reason="ruff is in the 'test' extra")
    res = subprocess.run([sys.executable, "-m", "ruff", "check", "robotnik_pin", "tests",
                          "benchmarks"], cwd=REPO, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
