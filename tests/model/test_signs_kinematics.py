"""The kinematics against rotations built independently (a flipped sign or swapped
component in model/kinematics.py fails here).

The frames' attitudes are built from Rodrigues' formula (tests/attitude.py), not from kinematics.c_*,
and their rates read off them by finite differences.
"""

import numpy as np
import pytest

from attitude import E, attitudes, rates_by_differences, turn
from arssp_hil.model import kinematics
from arssp_hil.model.kinematics import (base_rate_from_gyros, c_br, c_by, c_py, c_rp, frame_rates,
                                        gyro_matrices, gyro_rates)

RANGE = np.radians([10.0, 10.0, 30.0])


def _states(n, seed=21, scale=3.0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-1, 1, 3) * RANGE * scale, rng.normal(0, 1, 3), rng.normal(0, 1, 3)


def test_frame_matrices_are_the_turns_about_their_axes():
    for angle in (0.3, -1.1, 2.5):
        np.testing.assert_allclose(c_br(angle), turn(E[1], angle).T, atol=1e-15)
        np.testing.assert_allclose(c_rp(angle), turn(E[0], angle).T, atol=1e-15)
        np.testing.assert_allclose(c_py(angle), turn(E[2], angle).T, atol=1e-15)
    theta = np.array([0.3, -0.2, 0.7])
    np.testing.assert_allclose(c_by(theta), attitudes(theta, E[0], 0.0)[3], atol=1e-15)


def test_the_scalar_helpers_are_the_rotations_they_name():
    """The tuple helpers the recursion runs on (model/dynamics.py) turn whole vectors, every component
    (the recursion reads only some of them today)."""
    v = np.array([0.3, -1.2, 0.7])
    for angle in (0.4, -2.2):
        c, s = np.cos(angle), np.sin(angle)
        for helper, matrix in ((kinematics._rot_y, turn(E[1], angle).T),
                               (kinematics._rot_x, turn(E[0], angle).T),
                               (kinematics._rot_x_t, turn(E[0], angle)),
                               (kinematics._rot_z, turn(E[2], angle).T),
                               (kinematics._rot_z_t, turn(E[2], angle))):
            np.testing.assert_allclose(helper(c, s, tuple(v)), matrix @ v, atol=1e-15)
    u = (2.0, 0.5, -1.0)
    np.testing.assert_allclose(kinematics._cross(tuple(v), u), np.cross(v, u), atol=1e-15)


def test_frame_rates_and_gyros_match_differentiated_attitudes():
    for theta, theta_dot, omega_b in _states(30):
        expected = rates_by_differences(theta, theta_dot, omega_b)
        for got, want in zip(frame_rates(theta, theta_dot, omega_b), expected):
            np.testing.assert_allclose(got, want, atol=1e-8)
        w_r, w_p, w_y = expected            # gyros: roll on roll Y, pitch on pitch X, az. on az. Z
        np.testing.assert_allclose(gyro_rates(theta, theta_dot, omega_b), [w_r[1], w_p[0], w_y[2]],
                                   atol=1e-8)
        k, l_ = gyro_matrices(theta)
        np.testing.assert_allclose(k @ omega_b + l_ @ theta_dot, [w_r[1], w_p[0], w_y[2]],
                                   atol=1e-8)


def test_gyro_matrix_determinant_is_minus_cos_pitch():
    """So ω_b is recoverable from the gyros everywhere but θp = ±90° (module docstring)."""
    for theta, _, _ in _states(20, seed=4):
        assert np.linalg.det(gyro_matrices(theta)[0]) == pytest.approx(-np.cos(theta[1]), abs=1e-14)


def test_lists_give_the_same_as_arrays():
    for theta, theta_dot, omega_b in _states(5, seed=9):
        g = gyro_rates(theta, theta_dot, omega_b)
        assert gyro_rates(list(theta), tuple(theta_dot), list(omega_b)).tolist() == g.tolist()
        for a, b in zip(frame_rates(list(theta), list(theta_dot), tuple(omega_b)),
                        frame_rates(theta, theta_dot, omega_b)):
            assert a.tolist() == b.tolist()
        np.testing.assert_allclose(base_rate_from_gyros(list(theta), list(theta_dot), list(g)),
                                   omega_b, atol=1e-12)


def _gyros_by_differences(theta, theta_dot, omega_b):
    w_r, w_p, w_y = rates_by_differences(theta, theta_dot, omega_b)
    return np.array([w_r[1], w_p[0], w_y[2]])


def test_carried_accelerations_are_the_gyros_derivative_less_the_joints():
    """φ'' − θ'' (the inertial decoupler's c): each gyro's rate, read off differentiated attitudes,
    differentiated again along a motion with constant θ'' and ω_b', less its joint's θ''."""
    rng = np.random.default_rng(5)
    h = 1e-4
    for theta, theta_dot, omega_b in _states(20, seed=13):
        accel, omega_b_dot = rng.normal(0, 3, 3), rng.normal(0, 3, 3)
        gyros = [_gyros_by_differences(theta + theta_dot * t + 0.5 * accel * t * t,
                                       theta_dot + accel * t, omega_b + omega_b_dot * t)
                 for t in (h, -h)]
        want = (gyros[0] - gyros[1]) / (2 * h) - accel
        got = kinematics.carried_accelerations(theta, theta_dot, accel, omega_b, omega_b_dot)
        assert np.all(np.abs(got) > 1e-3)               # every axis carries something here
        np.testing.assert_allclose(got, want, atol=2e-5)
