"""Euler angles, their rates and unwrapping, against closed forms and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robotnik_pin.util.rotations import (
    angle_rates,
    angles_from_matrix,
    matrix_from_angles,
    omega_from_rates,
    unwrap_angles,
)


@pytest.mark.parametrize("seq", ["zyx", "zxy"])
def test_matrix_round_trip(seq, rng):
    e = rng.uniform([-3, -1.4, -1.4], [3, 1.4, 1.4], size=(200, 3))
    np.testing.assert_allclose(angles_from_matrix(matrix_from_angles(e, seq), seq), e,
                               atol=1e-12)


def test_zyx_matches_pinocchio_rpy(rng):
    for _ in range(50):
        phi, theta, psi = rng.uniform([-3, -1.4, -3], [3, 1.4, 3])
        R = pin.rpy.rpyToMatrix(psi, theta, phi)  # Pinocchio: Rz(yaw) Ry(pitch) Rx(roll)
        np.testing.assert_allclose(matrix_from_angles([phi, theta, psi], "zyx"), R, atol=1e-14)


@pytest.mark.parametrize("seq", ["zyx", "zxy"])
def test_rates_against_finite_differences(seq, rng):
    """ω from a finite difference of R(e(t)) and ė, ë from angle_rates agree with the path."""
    h = 1e-5
    for _ in range(20):
        c = rng.uniform(-1, 1, size=(3, 3))  # e(t) = c0 + c1 t + c2 t²
        e = lambda t, c=c: c[0] + c[1] * t + c[2] * t * t  # noqa: E731
        Rm, R0, Rp = (matrix_from_angles(e(t), seq) for t in (-h, 0.0, h))
        W = (Rp - Rm) / (2 * h) @ R0.T
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        om_p = pin.log3(Rp @ R0.T) / h
        om_m = pin.log3(R0 @ Rm.T) / h
        alpha = (om_p - om_m) / h
        ed, edd = angle_rates(e(0.0), omega, alpha, seq)
        np.testing.assert_allclose(ed, c[1], atol=1e-8)
        np.testing.assert_allclose(edd, 2 * c[2], atol=2e-4)
        w2, a2 = omega_from_rates(e(0.0), c[1], 2 * c[2], seq)
        np.testing.assert_allclose(w2, omega, atol=1e-8)
        np.testing.assert_allclose(a2, alpha, atol=2e-4)


def test_unwrap_follows_a_fast_spin():
    t = np.arange(0, 10.001, 0.01)
    rate = 400.0  # rad/s: more than π per step
    true = rate * t
    principal = np.angle(np.exp(1j * true))
    out = unwrap_angles(principal, np.full_like(t, rate), 0.01)
    np.testing.assert_allclose(out, true, atol=1e-9)


@pytest.mark.parametrize(("rate", "dt", "steps"), [(6.0, 1.0, 10_000), (-5.3, 0.1, 20_000)])
def test_unwrap_stays_within_an_ulp_after_many_turns(rate, dt, steps):
    """θ = rate·t over up to 9500 turns: the unwrapped angle is K·t to ≤ 2 ulps at every sample.

    A running sum of float(2π) drifts by about an ulp per turn; integer turns times 2π (split in
    float(2π) and its remainder) do not.
    """
    t = dt * np.arange(steps + 1)
    theta = rate * t
    principal = np.arctan2(np.sin(theta), np.cos(theta))  # libm: accurate for any argument
    out = unwrap_angles(principal, np.full_like(t, rate), dt)
    ulps = np.abs(out - theta) / np.spacing(np.maximum(np.abs(theta), np.pi))
    assert ulps.max() <= 2.0, ulps.max()
