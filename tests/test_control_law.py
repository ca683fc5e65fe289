"""The three-axis control law built from a profile; friction compensation; state estimator."""

import copy
import math

import numpy as np
import pytest

from arssp_hil.control import (SMC, AxisNominal, CmacControl, FrictionCompensator, StateEstimate, StateEstimator,
                               build_axis_controller, build_control_law)
from arssp_hil.errors import UsageError
from arssp_hil.model.friction import StribeckParams
from arssp_hil.model.kinematics import gyro_rates
from arssp_hil.model.motor import MotorParams
from arssp_hil.profile import load_profile


@pytest.fixture(scope="module")
def sim():
    return load_profile("sim").data


def _estimate(theta=(0.0, 0.0, 0.0), rate=(0.0, 0.0, 0.0)):
    theta, rate = np.array(theta, float), np.array(rate, float)
    return StateEstimate(theta, rate, np.zeros(3), theta.copy(), rate.copy())


def test_unknown_controller_name_is_a_usage_error_listing_the_known_ones(sim):
    with pytest.raises(UsageError, match=r"'lqr'.*pid, cmac-pid, smc, smc-cmac"):
        build_control_law(sim, "lqr", decoupling=False)
    with pytest.raises(UsageError, match="'lqr'"):
        build_axis_controller("lqr", {}, AxisNominal.from_profile(sim, "pitch"), 1e-3)


def test_nominal_inertia_is_the_zero_angle_diagonal_of_m(sim):
    j = {axis: AxisNominal.from_profile(sim, axis).J_kg_m2 for axis in ("roll", "pitch", "azimuth")}
    assert j == pytest.approx({"roll": 0.040 + 0.015 + 0.055, "pitch": 0.020 + 0.065,
                               "azimuth": 0.045})
    pitch = AxisNominal.from_profile(sim, "pitch")
    assert pitch.B == pytest.approx(12 * 0.12 / (2.0 * 0.085))
    assert pitch.A(1.0) == pytest.approx(-(144 * 0.12 * 0.12 / 2.0 + 0.02) / 0.085)


def test_uncontrolled_axes_get_zero_and_every_axis_is_clipped_to_its_limit(sim):
    law = build_control_law(sim, "pid", decoupling=True, controlled=(False, True, True))
    refs = np.array([[0.1, 0, 0], [0.1, 0, 0], [-0.1, 0, 0]])   # far off: saturates
    u = law.step(refs, _estimate())
    assert u[0] == 0.0
    assert u[1] == pytest.approx(24.0) and u[2] == pytest.approx(-24.0)


def test_per_axis_overrides_reach_the_axis_controller(sim):
    data = copy.deepcopy(sim)
    data["controllers"]["pid"]["per_axis"] = {"roll": {"kp": 10.0}}
    data["controllers"]["friction_compensation"]["enabled"] = False
    law = build_control_law(data, "pid", decoupling=False)
    u = law.step(np.array([[0.001, 0, 0]] * 3), _estimate())
    assert u[0] == pytest.approx(10.0 * 0.001 + 2000.0 * 0.001 * 1e-3)
    assert u[1] == pytest.approx(400.0 * 0.001 + 2000.0 * 0.001 * 1e-3)


def test_smc_nominal_drops_back_emf_when_the_decoupler_cancels_it(sim):
    decoupled = build_control_law(sim, "smc", decoupling=True)
    plain = build_control_law(sim, "smc", decoupling=False)
    assert decoupled.controllers[1].nominal.k_e == 0.0
    assert plain.controllers[1].nominal.k_e == pytest.approx(0.12)


def test_friction_compensation_adds_the_stribeck_voltage_with_a_smooth_sign(sim):
    stribeck = StribeckParams(F_c_Nm=0.04, F_m_Nm=0.06, v_s_rad_s=0.01, k_v_Nms=0.01,
                              alpha_rad_s=1e-4)
    motor = MotorParams(k_t=0.12, k_e=0.12, n=12.0, R_ohm=2.0)
    fc = FrictionCompensator(stribeck, motor, smooth_rate_rad_s=0.002)
    volt_per_Nm = 2.0 / (12 * 0.12)
    fast = 0.5
    expected = (0.04 + 0.02 * math.exp(-fast / 0.01) + 0.01 * fast) * volt_per_Nm
    assert fc.step(fast) == pytest.approx(expected, rel=1e-6)
    assert fc.step(-fast) == pytest.approx(-expected, rel=1e-6)
    assert fc.step(0.0) == 0.0
    assert abs(fc.step(1e-4)) < 0.06 * volt_per_Nm * 0.06          # smooth, not ±F_m, near 0

    law_on = build_control_law(sim, "smc", decoupling=False)
    data = copy.deepcopy(sim)
    data["controllers"]["friction_compensation"]["enabled"] = False
    law_off = build_control_law(data, "smc", decoupling=False)
    est = _estimate(rate=(0.0, 0.3, 0.0))
    refs = np.array([[0.0, 0, 0], [0.0, 0.3, 0], [0.0, 0, 0]])
    diff = law_on.step(refs, est) - law_off.step(refs, est)
    assert diff[1] == pytest.approx(FrictionCompensator(
        StribeckParams(**sim["plant"]["friction"]["pitch"]), motor, 0.002).step(0.3))


def test_inertial_measure_controls_the_frames_inertial_angle(sim):
    law = build_control_law(sim, "pid", decoupling=False, measure="inertial")
    est = StateEstimate(np.zeros(3), np.zeros(3), np.zeros(3), np.array([0.0, 0.001, 0.0]),
                        np.zeros(3))
    assert law.step(np.zeros((3, 3)), est)[1] < 0.0          # pushes the inertial angle back
    with pytest.raises(UsageError, match="'camera'"):
        build_control_law(sim, "pid", decoupling=False, measure="camera")


def test_state_estimator_recovers_rates_base_rate_and_corrected_inertial_angles():
    dt = 1e-3
    est = StateEstimator(dt, rate_filter_hz=150.0, attitude_crossover_hz=0.5)
    rate = np.array([0.02, 0.0, 0.0])               # roll turns, about the base Y axis
    omega_b = np.array([0.0, 0.01, 0.0])            # so does the base
    bias = np.array([1e-3, 1e-3, 1e-3])                       # a gyro bias the encoder corrects
    for k in range(3000):
        theta = rate * k * dt
        base = omega_b[[1, 0, 2]] * k * dt    # small angles: attitude about Y, X, Z (axis order)
        out = est.step(theta, gyro_rates(theta, rate, omega_b) + bias, base_angles_rad=base)
    assert out.theta_dot == pytest.approx(rate, rel=1e-3)
    assert out.omega_b == pytest.approx(omega_b + 1e-3, abs=2e-4)    # the bias passes through
    # 3 mrad of integrated bias, held to bias/(2π f_c) ≈ 0.32 mrad by the correction
    assert out.inertial_angle_rad == pytest.approx(theta + base, abs=0.4e-3)
    est.reset()
    first = est.step(np.ones(3), np.zeros(3))
    assert np.array_equal(first.theta_dot, np.zeros(3))
    assert np.array_equal(first.inertial_angle_rad, np.ones(3))


def test_control_law_steps_repeat_bit_for_bit_within_limits(sim):
    """Two laws built alike, stepped alike, command the same voltages, finite and within the limits.
    (The step's cost is measured by tools/benchmark, not here.)"""
    refs = np.array([[0.01, 0.0, 0.0], [0.0175, 0.0, 0.0], [0.0, 0.0, 0.0]])
    est = _estimate(theta=(0.01, 0.017, 0.0), rate=(0.1, 0.0, -0.1))
    runs = []
    for _ in range(2):
        law = build_control_law(sim, "smc-cmac", decoupling=True)
        assert all(isinstance(c, CmacControl) and isinstance(c.feedback, SMC) for c in law.controllers)
        runs.append(np.array([law.step(refs, est) for _ in range(500)]))
    assert np.array_equal(runs[0], runs[1])
    limits = np.array([sim["axes"][a]["voltage_limit_V"] for a in ("roll", "pitch", "azimuth")])
    assert np.all(np.isfinite(runs[0])) and np.all(np.abs(runs[0]) <= limits)
