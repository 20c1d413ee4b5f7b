"""Shared fixtures: the robot and the paper's cases, solved once per session."""

from __future__ import annotations

import numpy as np
import pytest

from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.robot.model import load_robot


@pytest.fixture(scope="session")
def robot():
    """The shipped robot."""
    return load_robot()


@pytest.fixture(scope="session")
def solved_cases(robot):
    """Cases A, B, C at their defaults (10 s, dt = 0.01 s)."""
    out = {}
    for name in ("A", "B", "C"):
        spec = case_motion(name, robot.params)
        out[name] = (spec, simulate(robot, spec.motion, time_grid(10.0, 0.01),
                                    name=f"case_{name}"))
    return out


@pytest.fixture
def rng():
    """Seeded generator."""
    return np.random.default_rng(20261214)
