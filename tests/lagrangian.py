"""The gimbal's joint torques from Lagrange's equations, by finite differences of the kinetic energy
alone: an independent check of the Newton–Euler recursion and of what is built on it.

The frames turn about a common centre (no potential), and the base's rotation is prescribed, so with
L(θ, θ', t) = KE(θ, θ', ω_b(t)) the joint torques are T = d/dt ∂KE/∂θ' − ∂KE/∂θ. KE is quadratic in
θ', so its θ'-derivatives by central differences are exact up to rounding.
"""

import numpy as np

_E = np.eye(3)


def momenta(dyn, theta, rate, omega_b, step=0.1):
    """∂KE/∂θ' (3,), kg·m²/s."""
    ke = lambda v: dyn.kinetic_energy(theta, v, omega_b)  # noqa: E731
    return np.array([(ke(rate + step * e) - ke(rate - step * e)) / (2 * step) for e in _E])


def mass_matrix(dyn, theta, step=0.1):
    """∂²KE/∂θ'² (3, 3), kg·m²: KE at θ' = 0 and no base rate is ½ θ'ᵀ M θ'."""
    z = np.zeros(3)
    ke = lambda v: dyn.kinetic_energy(theta, v, z)  # noqa: E731
    return np.array([[(ke(step * (a + b)) - ke(step * (a - b)) - ke(step * (b - a))
                       + ke(-step * (a + b))) / (4 * step * step) for b in _E] for a in _E])


def torques(dyn, motion, t, dt=1e-5, dq=1e-6):
    """Joint torques (3,) at time t along `motion(t) -> (θ, θ', ω_b)` (smooth in t), N·m."""
    p_plus = momenta(dyn, *motion(t + dt))
    p_minus = momenta(dyn, *motion(t - dt))
    theta, rate, omega_b = motion(t)
    grad = np.array([(dyn.kinetic_energy(theta + dq * e, rate, omega_b)
                      - dyn.kinetic_energy(theta - dq * e, rate, omega_b)) / (2 * dq) for e in _E])
    return (p_plus - p_minus) / (2 * dt) - grad


def uniform_acceleration(theta0, rate0, accel, omega_b0, omega_b_dot):
    """motion(t) with constant θ'' and ω_b' (its filtered derivatives are then exact)."""
    theta0, rate0, accel = map(np.asarray, (theta0, rate0, accel))
    omega_b0, omega_b_dot = np.asarray(omega_b0), np.asarray(omega_b_dot)

    def motion(t):
        theta = theta0 + rate0 * t + 0.5 * accel * t * t
        return theta, rate0 + accel * t, omega_b0 + omega_b_dot * t

    return motion
