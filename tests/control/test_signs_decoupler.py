"""The decoupler supplies, on every axis, the coupling torque Lagrange's equations predict (a
flipped sign, swapped index or wrong term in control/decoupler.py fails here).

Under uniform acceleration the decoupler's backward-difference derivatives are exact once its
filters settle, so its coupling torque τ_c,i = T_i − M_ii θ''_i can be held to the Lagrangian
(tests/lagrangian.py: finite differences of the kinetic energy, not the recursion) to 1e-7, at
angles large enough (~20–35°) that every off-diagonal inertia term matters.
"""

import numpy as np
import pytest

import lagrangian
from attitude import rates_by_differences
from arssp_hil.control import CrossFeedbackDecoupler
from arssp_hil.errors import UsageError
from arssp_hil.model.dynamics import GimbalDynamics
from arssp_hil.model.motor import MotorParams, static_current_A

DT = 1e-3
DYN = GimbalDynamics(roll=(0.031, 0.043, 0.057), pitch=(0.021, 0.017, 0.023),
                     azimuth=(0.067, 0.053, 0.041))
# a different motor on each axis, so a constant taken from the wrong axis shows
MOTORS = [MotorParams(k_t=0.10, k_e=0.11, n=10.0, R_ohm=1.5),
          MotorParams(k_t=0.12, k_e=0.13, n=12.0, R_ohm=2.0),
          MotorParams(k_t=0.08, k_e=0.09, n=15.0, R_ohm=2.5)]
ACCEL = np.array([2.0, -3.0, 4.0])
OMEGA_B_DOT = np.array([1.5, -2.0, 1.0])
MOTION = lagrangian.uniform_acceleration([0.3, -0.25, 0.6], [0.4, -0.3, 0.5], ACCEL,
                                         [0.2, -0.1, 0.3], OMEGA_B_DOT)
STEPS = 300                                     # 0.3 s: the 50 Hz filters have long settled


def _run(dec, steps=STEPS, as_lists=False, motion=MOTION):
    for k in range(steps):
        theta, rate, wb = motion(k * DT)
        if as_lists:
            theta, rate, wb = theta.tolist(), tuple(rate), list(wb)
        u = dec.step(theta, rate, wb)
    return u, (steps - 1) * DT


def _coupling_truth(t, accel=ACCEL):
    """τ_c = T − diag(M) θ'' from the Lagrangian along MOTION at time t."""
    m = lagrangian.mass_matrix(DYN, MOTION(t)[0])
    return lagrangian.torques(DYN, MOTION, t) - np.diag(m) * accel


def _motor_torque(u, rate):
    """What each axis's motor gives for voltages u at rate (static current, L = 0)."""
    return np.array([m.n * m.k_t * static_current_A(m, ui, ri)
                     for m, ui, ri in zip(MOTORS, u, rate)])


def test_decoupler_cancels_the_lagrangian_coupling_torque_on_every_axis():
    dec = CrossFeedbackDecoupler(DYN, MOTORS, DT, derivative_filter_hz=50.0)   # back-EMF by default
    u, t = _run(dec)
    truth = _coupling_truth(t)
    assert np.all(np.abs(truth) > 0.005)        # N·m on each axis: there is coupling to cancel
    np.testing.assert_allclose(dec.theta_ddot, ACCEL, rtol=1e-9)
    np.testing.assert_allclose(dec.omega_b_dot, OMEGA_B_DOT, rtol=1e-9)
    np.testing.assert_allclose(dec.coupling_Nm, truth, rtol=1e-6, atol=1e-9)
    # the motor, its back-EMF included, delivers exactly the coupling torque
    np.testing.assert_allclose(_motor_torque(u, MOTION(t)[1]), truth, rtol=1e-6, atol=1e-9)


def test_without_back_emf_the_voltage_is_the_coupling_torque_through_the_winding():
    dec = CrossFeedbackDecoupler(DYN, MOTORS, DT, derivative_filter_hz=50.0, back_emf=False)
    u, t = _run(dec)
    stalled = _motor_torque(u, np.zeros(3))     # torque per volt of a motor not turning
    np.testing.assert_allclose(stalled, _coupling_truth(t), rtol=1e-6, atol=1e-9)


def test_lists_and_arrays_give_the_same_voltages():
    a, _ = _run(CrossFeedbackDecoupler(DYN, MOTORS, DT, 50.0), steps=20)
    b, _ = _run(CrossFeedbackDecoupler(DYN, MOTORS, DT, 50.0), steps=20, as_lists=True)
    assert a.tolist() == b.tolist()


def test_after_reset_the_first_period_has_no_derivatives():
    """The first step after reset() knows no earlier rates: θ'' = ω_b' = 0, so τ_c = h(θ, θ', ω_b, 0),
    the Lagrangian torque of the same state moving at constant rates."""
    dec = CrossFeedbackDecoupler(DYN, MOTORS, DT, 50.0)
    _run(dec, steps=50)
    dec.reset()
    for telemetry in (dec.coupling_Nm, dec.theta_ddot, dec.omega_b_dot):
        assert telemetry.tolist() == [0.0] * 3
    theta, rate, wb = MOTION(0.2)
    dec.step(theta, rate, wb)
    assert dec.theta_ddot.tolist() == dec.omega_b_dot.tolist() == [0.0] * 3
    steady = lagrangian.uniform_acceleration(theta, rate, np.zeros(3), wb, np.zeros(3))
    np.testing.assert_allclose(dec.coupling_Nm, lagrangian.torques(DYN, steady, 0.0), rtol=1e-6,
                               atol=1e-9)


@pytest.mark.parametrize("motors", [MOTORS[:2], MOTORS + MOTORS[:1], [MOTORS[0], MOTORS[1], 0.1]],
                         ids=["two", "four", "not-a-motor"])
def test_anything_but_three_motors_is_refused(motors):
    with pytest.raises(UsageError) as err:
        CrossFeedbackDecoupler(DYN, motors, DT, 50.0)
    assert str(err.value) == ("CrossFeedbackDecoupler motors: expected three MotorParams "
                              "(roll, pitch, azimuth)")


def _inertial_accelerations(motion, t, h=1e-4):
    """φ'' (3,): each frame's gyro rate, read off differentiated attitudes (tests/attitude.py, not
    the kinematics module), differentiated along `motion`, rad/s²."""
    def gyros(tt):
        w_r, w_p, w_y = rates_by_differences(*motion(tt))
        return np.array([w_r[1], w_p[0], w_y[2]])
    return (gyros(t + h) - gyros(t - h)) / (2 * h)


@pytest.mark.parametrize("back_emf", [True, False])
def test_the_inertial_decoupler_leaves_each_axis_its_frames_inertial_acceleration(back_emf):
    """measure="inertial": τ_c,i = T_i − M_ii φ_i'', so the motor's torque less τ_c is M_ii φ_i'' —
    each axis sees its frame's inertial acceleration through its own inertia alone, the base and the
    other joints supplied for (T from the Lagrangian, φ'' from attitudes)."""
    dec = CrossFeedbackDecoupler(DYN, MOTORS, DT, 50.0, back_emf=back_emf, inertial=True)
    u, t = _run(dec)
    m = lagrangian.mass_matrix(DYN, MOTION(t)[0])
    phi_dd = _inertial_accelerations(MOTION, t)
    truth = lagrangian.torques(DYN, MOTION, t) - np.diag(m) * phi_dd
    carried = phi_dd - ACCEL
    assert np.all(np.abs(np.diag(m) * carried) > 1e-3)    # N·m, ≫ the tolerance: it matters on each axis
    np.testing.assert_allclose(dec.coupling_Nm, truth, rtol=1e-5, atol=2e-7)
    rate = MOTION(t)[1] if back_emf else np.zeros(3)        # back-EMF on the joint rate θ'
    np.testing.assert_allclose(_motor_torque(u, rate), truth, rtol=1e-5, atol=2e-7)


@pytest.mark.parametrize("axis, base_axis", [(0, 1), (1, 0), (2, 2)], ids=["roll", "pitch", "azimuth"])
def test_a_frame_carried_by_its_bases_acceleration_about_its_axis_needs_no_inertial_torque(axis,
                                                                                         base_axis):
    """Joints locked at zero, the base accelerating about the frame's axis (roll: base Y, pitch: X,
    azimuth: Z): the frame already turns with the base as a pointing loop wants it held, so the
    inertial decoupler adds nothing on that axis, where the paper's joint-space one supplies the
    torque that would carry it along, M_ii ω_b'."""
    wbd = np.zeros(3)
    wbd[base_axis] = 2.5
    motion = lagrangian.uniform_acceleration(np.zeros(3), np.zeros(3), np.zeros(3), 0.1 * wbd, wbd)
    inertial = CrossFeedbackDecoupler(DYN, MOTORS, DT, 50.0, inertial=True)
    joint = CrossFeedbackDecoupler(DYN, MOTORS, DT, 50.0)
    _run(inertial, motion=motion)
    _run(joint, motion=motion)
    m_ii = DYN.mass_matrix(np.zeros(3))[axis, axis]
    assert inertial.coupling_Nm[axis] == pytest.approx(0.0, abs=1e-12)
    assert joint.coupling_Nm[axis] == pytest.approx(m_ii * 2.5, rel=1e-9)
