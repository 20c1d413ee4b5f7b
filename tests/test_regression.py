"""The paper's cases and the shipped scenarios give the same CSVs as the code that was pinned.

``tests/golden/regression/*.npy.xz`` are the full CSV tables (every row, every one of the 307
columns) that ``robotnik-pin case A|B|C|D`` and ``robotnik-pin run <scenario>`` wrote at the commit
named in ``manifest.json``, before the solver was reworked for long drives and streamed outputs;
the runs added later (the terrain scenarios, with their force columns) are under ``runs`` in
the manifest, each with its own commit and columns (``scripts/pin_regression.py`` pins them).
Each run here goes through the same command line, so the solver, the table, the chunked CSV writer
and the output staging are all under test. Tolerance: 1e-9 absolute on every column (SI units, rad).
A change that moves any of them must regenerate these files and say why in its commit.
The runs whose forces are pinned (``forces_generated_by`` in the manifest: ``<name>_forces.npy.xz``,
the ``--forces`` table of docs/dynamics.md) run with ``--forces`` and are compared too (1e-9 in
N, N·m, W).
"""

from __future__ import annotations

import io
import json
import lzma
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from robotnik_pin.cli import main
from robotnik_pin.motion.scenario import example_scenarios, load_scenario

HERE = Path(__file__).parent / "golden" / "regression"
MANIFEST = json.loads((HERE / "manifest.json").read_text())
TOL = 1e-9

RUNS = {f"case_{c}": ["case", c] for c in "ABCD"}
RUNS |= {load_scenario(path).name: ["run", str(path)] for path in example_scenarios().values()}


def _golden(name: str) -> np.ndarray:
    return np.load(io.BytesIO(lzma.decompress((HERE / f"{name}.npy.xz").read_bytes())))


def _forces_pinned(name: str) -> bool:
    return "forces_generated_by" in MANIFEST.get("runs", {}).get(name, {})


def test_every_shipped_run_is_pinned():
    tables = [p.name.removesuffix(".npy.xz") for p in HERE.glob("*.npy.xz")]
    assert sorted(RUNS) == sorted(t for t in tables if not t.endswith("_forces"))
    assert sorted(t.removesuffix("_forces") for t in tables if t.endswith("_forces")) == sorted(
        n for n in RUNS if _forces_pinned(n))
    assert {"case_A", "case_C", "case_D", "case-e"} <= {n for n in RUNS if _forces_pinned(n)}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_csv_matches_the_pinned_run(name, tmp_path):
    forces = _forces_pinned(name)
    assert main([*RUNS[name], "--out", str(tmp_path), *(["--forces"] if forces else [])]) == 0
    if forces:
        from robotnik_pin.core.dynamics import FORCE_TABLE_COLUMNS

        table = pd.read_csv(tmp_path / f"{name}_forces.csv")
        assert list(table.columns) == list(FORCE_TABLE_COLUMNS)
        new, old = table.to_numpy(), _golden(f"{name}_forces")
        assert new.shape == old.shape
        err = np.abs(new - old).max(axis=0)
        worst = int(np.argmax(err))
        assert err[worst] <= TOL, (f"{name}: forces column {table.columns[worst]} differs by "
                                   f"{err[worst]:.3e} > {TOL:g} from the pinned run")
    frame = pd.read_csv(tmp_path / f"{name}.csv")
    columns = MANIFEST["columns"] + MANIFEST.get("runs", {}).get(name, {}).get("extra_columns", [])
    assert list(frame.columns) == columns
    new, old = frame.to_numpy(), _golden(name)
    assert new.shape == old.shape, f"{name}: {new.shape} rows × columns, pinned {old.shape}"
    err = np.abs(new - old).max(axis=0)
    worst = int(np.argmax(err))
    assert err[worst] <= TOL, (f"{name}: column {columns[worst]} differs by "
                               f"{err[worst]:.3e} > {TOL:g} from the pinned run")
