"""The Newton predictor q_k ≈ integrate(q_{k-1}, v·h + ½a·h²) carries its acceleration term.

Case B drives θ6 = θ8 = K·t²: every coordinate of the robot moves as a polynomial of degree 2 in t
(x₁ = R·K·t², the wheels' angles K·t², the rest constant), so the second-order predictor lands on
the solution to round-off and Newton has nothing left to do. Without the ½a·h² term the guess is
off by ½·θ̈·h² = K·h² (1.4e-5 rad at K = 0.14, h = 0.01 s), far above the tolerance, and every
configuration needs at least one Newton step. Counting the iterations catches that mutation, in
both formulations (each has its own predictor).
"""

from __future__ import annotations

import numpy as np
import pytest

from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import simulate_paper


@pytest.mark.parametrize("solver", [simulate, simulate_paper], ids=["pinocchio", "paper"])
def test_case_b_needs_no_newton_step_after_the_first(robot, solver):
    spec = case_motion("B", robot.params)
    tr = solver(robot, spec.motion, time_grid(2.0, 0.01))
    K, h = 0.14, 0.01
    assert K * h * h > 1e3 * tr.residual.max()  # the dropped term would matter
    later = tr.iterations[1:]
    assert later.max() <= 1, later.max()
    assert later.mean() <= 0.05, f"mean Newton iterations {later.mean():.3f} after the first"
    assert tr.residual.max() <= 1e-12
    assert np.isfinite(tr.a).all()
