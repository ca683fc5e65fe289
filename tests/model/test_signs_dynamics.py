"""The Newton–Euler recursion against Lagrange's equations (a flipped sign, swapped
inertia or dropped term in model/dynamics.py fails here).

Lagrange's side (tests/lagrangian.py) uses only the kinetic energy, and the kinetic energy itself is
checked against frame rates read off Rodrigues rotations (tests/attitude.py), so nothing below leans
on the recursion. Inertias all distinct and angles up to ±30/30/90°, so no term hides behind a
symmetry or a small angle.
"""

import numpy as np
import pytest

import lagrangian
from attitude import rates_by_differences
from arssp_hil.errors import UsageError
from arssp_hil.model.dynamics import GimbalDynamics, solve3

J = dict(roll=(0.031, 0.043, 0.057), pitch=(0.021, 0.017, 0.023), azimuth=(0.067, 0.053, 0.041))
DYN = GimbalDynamics(**J)
RANGE = np.radians([30.0, 30.0, 90.0])


def _motions(n, seed):
    """(θ, θ', θ'', ω_b, ω_b') draws, and the motion through them with those accelerations."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        theta, (qd, qdd, wb, wbd) = rng.uniform(-1, 1, 3) * RANGE, rng.normal(0, 1, (4, 3))
        yield (theta, qd, qdd, wb, wbd), lagrangian.uniform_acceleration(theta, qd, qdd, wb, wbd)


def test_kinetic_energy_is_that_of_the_three_frames_turning_at_their_rates():
    for (theta, qd, _, wb, _), _ in _motions(20, seed=1):
        rates = rates_by_differences(theta, qd, wb)
        ke = 0.5 * sum(np.dot(np.array(j) * w, w) for j, w in zip(J.values(), rates))
        assert DYN.kinetic_energy(theta, qd, wb) == pytest.approx(ke, rel=1e-7)


def test_inverse_dynamics_is_lagranges_equations():
    for state, motion in _motions(40, seed=2):
        np.testing.assert_allclose(DYN.inverse(*state), lagrangian.torques(DYN, motion, 0.0),
                                   rtol=1e-6, atol=1e-8)


def test_bias_is_the_torque_without_axis_acceleration():
    for (theta, qd, _, wb, wbd), _ in _motions(40, seed=3):
        still = lagrangian.uniform_acceleration(theta, qd, np.zeros(3), wb, wbd)
        np.testing.assert_allclose(DYN.bias(theta, qd, wb, wbd), lagrangian.torques(DYN, still, 0.0),
                                   rtol=1e-6, atol=1e-8)


def test_mass_matrix_is_the_kinetic_energy_hessian_and_positive_definite():
    for (theta, *_), _ in _motions(40, seed=4):
        m = DYN.mass_matrix(theta)
        np.testing.assert_allclose(m, lagrangian.mass_matrix(DYN, theta), rtol=1e-9, atol=1e-14)
        assert abs(m[0, 1]) > 1e-5 and abs(m[0, 2]) > 1e-5     # roll couples to pitch and azimuth
        assert m[1, 2] == 0.0                   # pitch's X and azimuth's Z axes stay at right angles
        assert np.linalg.eigvalsh(m).min() > 0.0


def test_forward_dynamics_gives_the_acceleration_lagranges_torques_produce():
    for (theta, qd, qdd, wb, wbd), motion in _motions(40, seed=5):
        torque = lagrangian.torques(DYN, motion, 0.0)
        np.testing.assert_allclose(DYN.forward(theta, qd, torque, wb, wbd), qdd,
                                   rtol=1e-5, atol=1e-6)


def test_solve3_solves_any_well_conditioned_system():
    rng = np.random.default_rng(6)
    for _ in range(50):
        m, b = rng.normal(0, 1, (3, 3)) + 3 * np.eye(3), rng.normal(0, 1, 3)
        x = solve3(tuple(map(tuple, m)), tuple(b))
        np.testing.assert_allclose(x, np.linalg.solve(m, b), rtol=1e-10, atol=1e-12)


def test_lists_give_the_same_as_arrays():
    for state, _ in _motions(3, seed=7):
        lists = [list(v) for v in state]
        assert DYN.inverse(*lists).tolist() == DYN.inverse(*state).tolist()
        assert DYN.mass_matrix(lists[0]).tolist() == DYN.mass_matrix(state[0]).tolist()


def test_repr_rebuilds_the_same_dynamics():
    again = eval(repr(DYN), {"GimbalDynamics": GimbalDynamics})
    assert (again.j_r, again.j_p, again.j_y) == (J["roll"], J["pitch"], J["azimuth"])


@pytest.mark.parametrize("frame, moments", [("roll", (0.0, 1.0, 1.0)), ("pitch", (1.0, -1.0, 1.0)),
                                            ("azimuth", (1.0, 1.0)), ("roll", (1.0, 1.0, 1.0, 1.0))])
def test_a_bad_inertia_is_named_in_the_message(frame, moments):
    with pytest.raises(UsageError) as err:
        GimbalDynamics(**dict(J, **{frame: moments}))
    assert str(err.value) == (f"GimbalDynamics {frame} inertia: expected three positive moments "
                              f"(Jx, Jy, Jz) in kg·m², got {tuple(float(v) for v in moments)}")


def test_small_positive_moments_are_accepted():
    GimbalDynamics(roll=(1e-6, 1e-6, 1e-6), pitch=(2.0, 3.0, 4.0), azimuth=(0.5, 0.5, 0.5))
