"""Pin shipped runs for tests/test_regression.py: run each through the command line, store its
CSV table as tests/golden/regression/<name>.npy.xz and record the commit and the columns after
the table's in manifest.json (under "runs"). Only for a new run, or for a change that means to
move a pinned one (say why in the commit). With --forces, the run's forces table
(``--forces``: <name>_forces.csv, docs/dynamics.md) instead, as <name>_forces.npy.xz.

    python scripts/pin_regression.py case-e uphill-10deg
    python scripts/pin_regression.py --forces case_C case-e
"""

from __future__ import annotations

import io
import json
import lzma
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from robotnik_pin.cli import main as cli
from robotnik_pin.motion.scenario import example_scenarios, load_scenario

ROOT = Path(__file__).resolve().parents[1]
HERE = ROOT / "tests" / "golden" / "regression"


def pin(names: list[str], forces: bool = False) -> None:
    manifest = json.loads((HERE / "manifest.json").read_text())
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True, check=True).stdout.strip()
    scenarios = {load_scenario(p).name: p for p in example_scenarios().values()}
    runs = manifest.setdefault("runs", {})
    for name in names:
        args = ["case", name.removeprefix("case_")] if name.startswith("case_") else [
            "run", str(scenarios[name])]
        with tempfile.TemporaryDirectory() as tmp:
            if cli([*args, "--out", tmp, "--quiet", *(["--forces"] if forces else [])]) != 0:
                raise SystemExit(f"{name}: the run failed")
            frame = pd.read_csv(Path(tmp) / f"{name}{'_forces' if forces else ''}.csv")
        if forces:
            buf = io.BytesIO()
            np.save(buf, frame.to_numpy())
            (HERE / f"{name}_forces.npy.xz").write_bytes(lzma.compress(buf.getvalue()))
            runs.setdefault(name, {})["forces_generated_by"] = commit
            print(f"{name}: forces {frame.shape[0]} rows × {frame.shape[1]} columns pinned at "
                  f"{commit[:8]}")
            continue
        buf = io.BytesIO()
        np.save(buf, frame.to_numpy())
        (HERE / f"{name}.npy.xz").write_bytes(lzma.compress(buf.getvalue()))
        columns = list(frame.columns)
        base = manifest["columns"]
        if columns[:len(base)] != base:
            raise SystemExit(f"{name}: the table's columns changed")
        runs[name] = {**runs.get(name, {}), "generated_by": commit,
                      "extra_columns": columns[len(base):]}
        print(f"{name}: {frame.shape[0]} rows × {frame.shape[1]} columns pinned at {commit[:8]}")
    (HERE / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")


if __name__ == "__main__":
    args = sys.argv[1:]
    pin([a for a in args if a != "--forces"], forces="--forces" in args)
