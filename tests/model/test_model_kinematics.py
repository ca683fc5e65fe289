"""Kinematics: gyro equations, recovery of ω_b from the gyros, Euler base state."""

import numpy as np
import pytest

from arssp_hil.model.base_motion import euler_base_state
from arssp_hil.model.kinematics import (base_rate_from_gyros, c_br, c_by, c_py, c_rp, frame_rates,
                                        gyro_matrices, gyro_rates)

RANGE = np.radians([10.0, 10.0, 30.0])


def _states(n, seed=7, scale=1.0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-1, 1, 3) * RANGE * scale, rng.normal(0, 1, 3), rng.normal(0, 1, 3))


def test_frame_rates_follow_the_spec_matrices():
    for theta, qd, wb in _states(20):
        w_r, w_p, w_y = frame_rates(theta, qd, wb)
        np.testing.assert_allclose(w_r, c_br(theta[0]) @ wb + [0, qd[0], 0], atol=1e-15)
        np.testing.assert_allclose(w_p, c_rp(theta[1]) @ w_r + [qd[1], 0, 0], atol=1e-15)
        np.testing.assert_allclose(w_y, c_py(theta[2]) @ w_p + [0, 0, qd[2]], atol=1e-15)
        assert np.allclose(gyro_rates(theta, qd, wb), [w_r[1], w_p[0], w_y[2]], atol=0)


def test_gyro_matrices_reproduce_the_gyros():
    for theta, qd, wb in _states(20, seed=3):
        k, l_ = gyro_matrices(theta)
        np.testing.assert_allclose(k @ wb + l_ @ qd, gyro_rates(theta, qd, wb), atol=1e-15)


@pytest.mark.parametrize("scale", [1.0, 6.0])
def test_base_rate_recovered_from_gyros_to_1e_12(scale):
    """ω_b = K⁻¹(g − L θ') in the ±10°/±10°/±30° range and well beyond it (×6: θp up to 60°)."""
    for theta, qd, wb in _states(200, seed=11, scale=scale):
        g = gyro_rates(theta, qd, wb)
        np.testing.assert_allclose(base_rate_from_gyros(theta, qd, g), wb, rtol=0, atol=1e-12)


def test_euler_base_state_rates_match_the_rotating_attitude():
    """ω_b from the Euler sequence satisfies Ċ = −[ω_b×] C for C = C_base←inertial; ω_b' = d/dt ω_b."""
    a0, ad, add = np.array([0.1, -0.05, 0.3]), np.array([0.4, -0.7, 0.2]), np.array([1.0, 2.0, -3.0])

    def at(t):
        return a0 + ad * t + 0.5 * add * t * t, ad + add * t

    eps = 1e-6
    s = euler_base_state(a0, ad, add)
    c_dot = (c_by(at(eps)[0]) - c_by(at(-eps)[0])) / (2 * eps)
    w = s.omega_b
    skew = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    np.testing.assert_allclose(c_dot, -skew @ c_by(a0), atol=1e-8)
    wd = (euler_base_state(*at(eps), add).omega_b - euler_base_state(*at(-eps), add).omega_b) / (2 * eps)
    np.testing.assert_allclose(s.omega_b_dot, wd, atol=1e-7)


def test_two_axis_turntable_pitch_only_turns_about_base_x():
    s = euler_base_state([0.0, 0.2, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(s.omega_b, [0.5, 0.0, 0.0], atol=1e-15)
