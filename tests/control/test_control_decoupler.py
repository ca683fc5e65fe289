"""Cross-feedback decoupler against the exact model, open loop and in a closed pitch loop."""

import math

import numpy as np
import pytest

from arssp_hil.control import CrossFeedbackDecoupler, StateEstimate, build_control_law
from arssp_hil.model.dynamics import GimbalDynamics
from arssp_hil.model.motor import MotorParams
from arssp_hil.profile import load_profile

DT = 1e-3
DYN = GimbalDynamics(roll=(0.030, 0.040, 0.050), pitch=(0.020, 0.015, 0.020),
                     azimuth=(0.065, 0.055, 0.045))
MOTOR = MotorParams(k_t=0.12, k_e=0.12, n=12.0, R_ohm=2.0, L_H=0.0, b_m=0.02)

# Roll 2° + 2° sin(4πt), azimuth 2° sin(6πt + π) (the paper's references), pitch held at 1°;
# base rates: sines on all three axes.
_A = np.array([0.035, 0.0, 0.035])
_W = np.array([4 * math.pi, 0.0, 6 * math.pi])
_PH = np.array([0.0, 0.0, math.pi])
_OFF = np.array([0.035, 0.0175, 0.0])
_WB_A = np.array([0.05, 0.04, 0.03])
_WB_W = 2 * math.pi * np.array([1.5, 0.7, 1.0])


def motion(t):
    arg = _W * t + _PH
    theta = _OFF + _A * np.sin(arg)
    return (theta, _A * _W * np.cos(arg), -_A * _W ** 2 * np.sin(arg),
            _WB_A * np.sin(_WB_W * t), _WB_A * _WB_W * np.cos(_WB_W * t))


def true_coupling(theta, rate, accel, wb, wbd):
    m = DYN.mass_matrix(theta)
    return DYN.bias(theta, rate, wb, wbd) + (m - np.diag(np.diag(m))) @ accel


def test_decoupler_supplies_over_95_percent_of_the_coupling_torque_with_an_exact_model():
    dec = CrossFeedbackDecoupler(DYN, [MOTOR] * 3, DT, derivative_filter_hz=50.0, back_emf=True)
    truth, residual = [], []
    for k in range(2000):
        theta, rate, accel, wb, wbd = motion(k * DT)
        u = dec.step(theta, rate, wb)
        torque = (u - MOTOR.k_e * MOTOR.n * rate) * MOTOR.n * MOTOR.k_t / MOTOR.R_ohm
        if k >= 100:                              # after the filters' start-up
            tau = true_coupling(theta, rate, accel, wb, wbd)
            truth.append(tau[1])
            residual.append(tau[1] - torque[1])
    rms_truth = np.sqrt(np.mean(np.square(truth)))
    assert rms_truth > 0.01                       # N·m: there is coupling to remove
    assert np.sqrt(np.mean(np.square(residual))) < 0.05 * rms_truth


def test_decoupler_back_emf_term_is_switchable():
    with_emf = CrossFeedbackDecoupler(DYN, [MOTOR] * 3, DT, 50.0, back_emf=True)
    without = CrossFeedbackDecoupler(DYN, [MOTOR] * 3, DT, 50.0, back_emf=False)
    rate = np.array([0.1, -0.2, 0.3])
    diff = with_emf.step(np.zeros(3), rate, np.zeros(3)) - without.step(np.zeros(3), rate, np.zeros(3))
    assert diff == pytest.approx(MOTOR.k_e * MOTOR.n * rate)


def _pitch_rms_error(decoupling):
    """Pitch held at 1° by SMC on the sim profile while roll and azimuth follow `motion` as
    prescribed axes and the base moves; the pitch row of M θ'' + h = T integrated exactly."""
    data = load_profile("sim").data
    data["controllers"]["friction_compensation"]["enabled"] = False
    law = build_control_law(data, "smc", decoupling, controlled=(False, True, False))
    refs = np.zeros((3, 3))
    refs[1, 0] = _OFF[1]
    theta_p, rate_p = _OFF[1], 0.0
    errors = []
    for k in range(1500):
        theta, rate, accel, wb, wbd = motion(k * DT)
        theta[1], rate[1] = theta_p, rate_p
        est = StateEstimate(theta, rate, wb, theta.copy(), np.zeros(3))
        u = law.step(refs, est)[1]
        for sub in range(4):                      # substeps, roll/azimuth/base sampled each
            t = (k + sub / 4) * DT
            th, rt, ac, wb, wbd = motion(t)
            th[1], rt[1], ac[1] = theta_p, rate_p, 0.0
            m = DYN.mass_matrix(th)
            h = DYN.bias(th, rt, wb, wbd)
            current = (u - MOTOR.k_e * MOTOR.n * rate_p) / MOTOR.R_ohm
            torque = MOTOR.n * MOTOR.k_t * current - MOTOR.b_m * rate_p
            acc_p = (torque - h[1] - m[1, 0] * ac[0] - m[1, 2] * ac[2]) / m[1, 1]
            theta_p += DT / 4 * rate_p
            rate_p += DT / 4 * acc_p
        if k >= 200:
            errors.append(theta_p - _OFF[1])
    return math.sqrt(np.mean(np.square(errors)))


def test_decoupling_cuts_the_coupling_induced_pitch_error_in_closed_loop():
    coupled, decoupled = _pitch_rms_error(False), _pitch_rms_error(True)
    assert decoupled < 0.3 * coupled
