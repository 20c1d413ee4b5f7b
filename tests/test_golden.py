"""Golden numbers of the path-driven runs (no closed form): a regression shows up as a failure.

The values in ``tests/golden/paths.json`` were produced by this package after the closed-form,
finite-difference and cross-formulation tests passed; regenerate them only for an intended change
of the model (and say so in the commit).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robotnik_pin.core.trajectory import run_scenario, simulate
from robotnik_pin.motion.scenario import example_scenarios
from robotnik_pin.paper.cases import case_motion

GOLDEN = json.loads((Path(__file__).parent / "golden" / "paths.json").read_text())


def _check(tr, gold):
    ks = [int(np.argmin(np.abs(tr.t - t))) for t in gold["t"]]
    np.testing.assert_allclose(tr.t[ks], gold["t"], atol=1e-12)
    np.testing.assert_allclose(tr.table[ks, 0, 0], gold["rod1"], atol=1e-9)
    np.testing.assert_allclose(tr.column("theta_6")[ks], gold["theta_6"], atol=1e-9)
    np.testing.assert_allclose(tr.column("dx_1")[ks], gold["dx_1"], atol=1e-9)


def test_case_d(robot):
    spec = case_motion("D", robot.params)
    _check(simulate(robot, spec.motion, spec.times(0.01)), GOLDEN["case_D"])


@pytest.mark.parametrize("name", sorted(example_scenarios()))
def test_example_scenarios(name):
    _check(run_scenario(example_scenarios()[name])[1], GOLDEN[f"scenario_{name}"])
