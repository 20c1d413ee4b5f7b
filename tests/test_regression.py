"""The paper's cases and the shipped scenarios give the same CSVs as the code that was pinned.

``tests/golden/regression/*.npy.xz`` are the full CSV tables (every row, every one of the 307
columns) that ``robotnik-pin case A|B|C|D`` and ``robotnik-pin run <scenario>`` wrote at the commit
named in ``manifest.json``, before the solver was reworked for long drives and streamed outputs;
the runs added later (the terrain scenarios, with their force columns) are under ``runs`` in
the manifest, each with its own commit and columns (``scripts/pin_regression.py`` pins them).
Each run here goes through the same command line, so the solver, the table, the chunked CSV writer
and the output staging are all under test. Tolerance: 1e-9 absolute on every column (SI units, rad).
A change that moves any of them must regenerate these files and say why in its commit.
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


def test_every_shipped_run_is_pinned():
    assert sorted(RUNS) == sorted(p.name.removesuffix(".npy.xz") for p in HERE.glob("*.npy.xz"))


@pytest.mark.parametrize("name", sorted(RUNS))
def test_csv_matches_the_pinned_run(name, tmp_path):
    assert main([*RUNS[name], "--out", str(tmp_path)]) == 0
    frame = pd.read_csv(tmp_path / f"{name}.csv")
    columns = MANIFEST["columns"] + MANIFEST.get("runs", {}).get(name, {}).get("extra_columns", [])
    assert list(frame.columns) == columns
    new, old = frame.to_numpy(), _golden(name)
    assert new.shape == old.shape, f"{name}: {new.shape} rows × columns, pinned {old.shape}"
    err = np.abs(new - old).max(axis=0)
    worst = int(np.argmax(err))
    assert err[worst] <= TOL, (f"{name}: column {columns[worst]} differs by "
                               f"{err[worst]:.3e} > {TOL:g} from the pinned run")
