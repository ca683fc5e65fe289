"""The gimbal frames' attitudes from Rodrigues' formula, and their rates by finite differences: an
independent statement of the kinematics (SPEC §2) for the tests.

Base → roll is a turn about base Y by θr, roll → pitch about roll X by θp, pitch → azimuth about
pitch Z by θy. A frame's inertial rate in its own coordinates follows from its attitude C (inertial →
frame): Ċ Cᵀ = −[ω×].
"""

import numpy as np

E = np.eye(3)


def turn(axis, angle):
    """Rodrigues: the turn by `angle` about unit `axis` (a frame turned so, in parent coordinates)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return E + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def attitudes(theta, omega_b, t):
    """(C_b, C_r, C_p, C_y): inertial → frame at time t, the base turning at the constant rate ω_b
    from the inertial attitude at t = 0, the axes at angles theta."""
    rate = np.linalg.norm(omega_b)
    c_b = turn(omega_b / rate, rate * t).T
    c_r = turn(E[1], theta[0]).T @ c_b
    c_p = turn(E[0], theta[1]).T @ c_r
    return c_b, c_r, c_p, turn(E[2], theta[2]).T @ c_p


def rates_by_differences(theta, theta_dot, omega_b, eps=1e-6):
    """(ω_r, ω_p, ω_y) from −Ċ Cᵀ of each frame's attitude, θ(t) = θ + θ' t, rad/s."""
    plus = attitudes(theta + eps * theta_dot, omega_b, eps)
    minus = attitudes(theta - eps * theta_dot, omega_b, -eps)
    now = attitudes(theta, omega_b, 0.0)
    out = []
    for cp, cm, c in list(zip(plus, minus, now))[1:]:
        w = -((cp - cm) / (2 * eps)) @ c.T
        np.testing.assert_allclose(w, -w.T, atol=1e-8)          # a rate: skew-symmetric
        out.append(np.array([w[2, 1], w[0, 2], w[1, 0]]))
    return out
