"""The encoder/gyro/turntable cross-check (runtime/encoder_check.py) on synthetic sensor data from the
gimbal kinematics: the base turns as in pointing-accuracy while the platform holds the camera still."""

import math

import numpy as np
import pytest

from arssp_hil.errors import SafetyTrip
from arssp_hil.model.base_motion import euler_base_state
from arssp_hil.model.kinematics import gyro_rates
from arssp_hil.runtime.encoder_check import EncoderGyroCheck

DT = 1e-3
POLL = 50
RATE = math.radians(1.5)  # the base turns at 1.5°/s about the turntable's pitch (or roll) axis


def drive(check, seconds, *, base_axis=1, stuck_axis=None, stuck_at_s=0.0, gyro_bias=(0.0, 0.0, 0.0)):
    """Feed `seconds` of a base turn at RATE with the joint compensating it (camera inertially still)."""
    for n in range(int(round(seconds / DT))):
        t = (n + 1) * DT
        base = np.zeros(3)
        base[base_axis] = RATE * t
        rates = np.zeros(3)
        rates[base_axis] = RATE
        theta = np.zeros(3)
        theta[base_axis] = -RATE * t  # the joint undoes the base turn
        theta_dot = -rates
        omega_b = euler_base_state(base, rates, np.zeros(3)).omega_b
        g = gyro_rates(theta, theta_dot, omega_b) + np.asarray(gyro_bias)
        encoder = theta.copy()
        if stuck_axis is not None and t >= stuck_at_s:
            encoder[stuck_axis] = -RATE * stuck_at_s if stuck_axis == base_axis else 0.0
        check.observe(encoder, g, missing=[])
        if (n + 1) % POLL == 0:
            check.end_interval(t)
            check.base_report(base)


@pytest.mark.parametrize("base_axis", [0, 1])
def test_encoders_that_follow_their_axes_never_trip(base_axis):
    check = EncoderGyroCheck(DT, gyro_output="sample")
    drive(check, 5.0, base_axis=base_axis)
    assert max(np.abs(np.sum(check._window, axis=0))) < 1e-6


@pytest.mark.parametrize("base_axis, name", [(0, "roll"), (1, "pitch")])
def test_a_stuck_encoder_trips_within_a_fraction_of_a_second(base_axis, name):
    check = EncoderGyroCheck(DT, gyro_output="sample")
    drive(check, 1.0, base_axis=base_axis)
    with pytest.raises(SafetyTrip, match=f"{name} axis: encoder disagrees") as trip:
        drive(check, 1.0, base_axis=base_axis, stuck_axis=base_axis, stuck_at_s=0.0)
    assert "stuck or slipping encoder" in str(trip.value)


def test_a_gyro_bias_the_faults_inject_does_not_trip():
    check = EncoderGyroCheck(DT, gyro_output="sample")
    drive(check, 10.0, gyro_bias=(1e-3, 1e-3, 1e-3))  # gyro-bias-step's default on every axis at once
    assert max(np.abs(np.sum(check._window, axis=0))) == pytest.approx(0.5e-3, rel=0.05)


def test_intervals_with_a_missing_frame_are_left_out():
    check = EncoderGyroCheck(DT, gyro_output="sample")
    drive(check, 0.2)
    check.observe(np.full(3, 1.0), np.zeros(3), missing=["pitch board"])  # a held sample is no evidence
    check.end_interval(0.25)
    check.base_report(np.zeros(3))
    drive(check, 0.2)
    assert max(np.abs(np.sum(check._window, axis=0))) < 1e-6


@pytest.mark.parametrize("output", ["sample", "mean"])
def test_fast_joint_motion_without_a_fault_does_not_trip(output):
    """identify's azimuth multisine swings the joint between ±3.3 rad/s at up to 128 rad/s²: the gyro
    integral keeps up with the encoder — sampled rates by the trapezoid (the rectangle rule on them
    lagged 3 mrad: a false trip), the period's mean rates (`gyro_output: mean`) summed."""
    check = EncoderGyroCheck(DT, gyro_output=output)
    angle = lambda t: 0.2 * math.sin(2 * math.pi * 8 * t) + 0.1 * math.sin(2 * math.pi * 3 * t)
    for n in range(2000):
        t = (n + 1) * DT
        theta = np.array([0.0, 0.0, angle(t)])
        theta_dot = np.array([0.0, 0.0, 0.2 * 2 * math.pi * 8 * math.cos(2 * math.pi * 8 * t)
                              + 0.1 * 2 * math.pi * 3 * math.cos(2 * math.pi * 3 * t)])
        if output == "mean":   # a still base: the azimuth gyro's mean is the joint's turn / dt
            theta_dot = np.array([0.0, 0.0, (angle(t) - angle(t - DT)) / DT])
        check.observe(theta, gyro_rates(theta, theta_dot, np.zeros(3)), missing=[])
        if (n + 1) % POLL == 0:
            check.end_interval(t)
            check.base_report(np.zeros(3))
    assert max(np.abs(np.sum(check._window, axis=0))) < 0.1 * EncoderGyroCheck.DISAGREEMENT_RAD
