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


def test_the_decoupler_matches_the_controlled_variable(sim):
    """Pointing (measure="inertial") gets the inertial decoupler, tracking the paper's joint-space one;
    a law handed the other kind is refused, naming what it needs. On a base accelerating about pitch
    the two differ by the torque that would carry the pitch frame along with it."""
    joint = build_control_law(sim, "smc", decoupling=True)
    inertial = build_control_law(sim, "smc", decoupling=True, measure="inertial")
    assert (joint.decoupler.inertial, inertial.decoupler.inertial) == (False, True)
    with pytest.raises(UsageError, match=r"measure 'inertial': needs the decoupler built with "
                                         r"inertial=True"):
        type(joint)(joint.controllers, joint.voltage_limits_V, None, joint.decoupler,
                    measure="inertial")
    with pytest.raises(UsageError, match="inertial=False"):
        type(joint)(joint.controllers, joint.voltage_limits_V, None, inertial.decoupler)
    for law in (joint, inertial):
        for k in range(2):        # ω_b' from two periods: the base accelerating about pitch (X)
            law.decoupler.step(np.zeros(3), np.zeros(3), np.array([1e-3 * k, 0.0, 0.0]))
    assert joint.decoupler.coupling_Nm[1] > 1e-4
    assert inertial.decoupler.coupling_Nm[1] == pytest.approx(0.0, abs=1e-15)


def test_state_estimator_recovers_rates_and_base_rate_and_integrates_the_gyros():
    dt = 1e-3
    est = StateEstimator(dt, gyro_output="sample", rate_filter_hz=150.0)
    rate = np.array([0.02, 0.0, 0.0])               # roll turns, about the base Y axis
    omega_b = np.array([0.0, 0.01, 0.0])            # so does the base
    bias = np.array([1e-3, 1e-3, 1e-3])             # never corrected: the base never stands still
    for k in range(3000):
        theta = rate * k * dt
        out = est.step(theta, gyro_rates(theta, rate, omega_b) + bias)
        est.base_still(False)
    assert out.theta_dot == pytest.approx(rate, rel=1e-3)
    assert out.omega_b == pytest.approx(omega_b + 1e-3, abs=2e-4)    # the bias passes through
    # small angles: each frame turned by its joint plus the base about its axis (Y, X, Z), and drifted
    # by the bias; 3000 periods by the trapezoid rule, the first from the gyros at rest before it; the
    # origin extrapolated as for a bench starting at rest, (4 θ₁ − θ₂) / 3 = −rate · dt / 3 (this
    # synthetic joint turns at its full rate from the first reading on)
    expected = (rate + omega_b[[1, 0, 2]] + bias) * 2999.5 * dt - rate * dt / 3.0
    assert out.inertial_angle_rad == pytest.approx(expected, abs=1e-9)
    est.reset()
    first = est.step(np.ones(3), np.full(3, 0.5))
    assert np.array_equal(first.theta_dot, np.zeros(3))
    # the first period counts: the bench started at rest at these encoder angles one period ago
    assert first.inertial_angle_rad == pytest.approx(np.ones(3) + 0.5 * 0.5 * dt, abs=1e-15)


def test_a_joint_moving_from_the_first_period_is_not_counted_twice():
    """The bench starts at rest and the first reading comes one period later: a joint accelerating
    from rest at once (the base turning under a frame) has moved by then. The inertial angle's origin
    is the joints' angle at t = 0 extrapolated from the first two readings, so from the second period
    on the estimate is the frame's inertial angle (here a still base: the joint's angle), not that
    plus the first period's motion once more (the encoders', then the gyro's)."""
    dt, alpha = 1e-3, 2.0
    est = StateEstimator(dt, gyro_output="sample")
    for k in range(1, 50):
        t = k * dt
        theta = np.array([0.0, 0.5 * alpha * t * t, 0.0])
        out = est.step(theta, gyro_rates(theta, np.array([0.0, alpha * t, 0.0]), np.zeros(3)))
        if k >= 2:
            assert out.inertial_angle_rad == pytest.approx(theta, abs=1e-15), k
    # nothing moving in the first period: the first reading is the origin, as before
    est.reset()
    est.step(np.full(3, 0.1), np.zeros(3))
    assert np.array_equal(est.step(np.full(3, 0.1), np.zeros(3)).inertial_angle_rad, np.full(3, 0.1))


def test_the_inertial_integral_follows_a_moving_frame_between_samples():
    """Trapezoid rule: a frame turning (here on a still base) is tracked to O(dt²) at every sample,
    not dt/2 · θ' behind or ahead as by the rectangle rule (0.1–0.2″ left in each pointing step)."""
    dt = 1e-3
    est = StateEstimator(dt, gyro_output="sample")
    worst = 0.0
    for k in range(1, 400):
        t = k * dt
        theta = np.array([1e-3 * (1.0 - np.cos(4 * np.pi * t)), 0.0, 0.0])
        theta_dot = np.array([4e-3 * np.pi * np.sin(4 * np.pi * t), 0.0, 0.0])
        out = est.step(theta, gyro_rates(theta, theta_dot, np.zeros(3)))
        worst = max(worst, abs(out.inertial_angle_rad[0] - theta[0]))
    assert worst < 2e-7   # dt²/12 · ω'' · t ≈ 7e-8; the rectangle rule: up to dt/2 · 0.0126 rad/s = 6.3e-6


def test_mean_rates_are_integrated_to_the_frames_turn_exactly():
    """A board reporting each period's mean rate (`gyro_output: mean`): the estimate is the frame's
    inertial angle at every sample from the second on, to rounding, whatever the motion within the periods — here a
    joint that turns and then stops dead within a period (the sampled rates' trapezoid is off there);
    and a board kind the estimator has no rule for is refused."""
    dt = 1e-3
    est = StateEstimator(dt, gyro_output="mean")
    sampled = StateEstimator(dt, gyro_output="sample")
    angle = lambda t: 1e-3 * max(0.0, min(t, 0.1008) - 0.05)   # 206″/s from 0.05 s, dead stop at 0.1008 s
    rate = lambda t: 1e-3 if 0.05 < t < 0.1008 else 0.0
    worst = worst_sampled = 0.0
    for k in range(1, 200):
        theta = np.array([0.0, angle(k * dt), 0.0])
        mean = np.array([0.0, (angle(k * dt) - angle((k - 1) * dt)) / dt, 0.0])
        error = est.step(theta, mean).inertial_angle_rad[1] - theta[1]
        error_sampled = sampled.step(theta, np.array([0.0, rate(k * dt), 0.0])).inertial_angle_rad[1] - theta[1]
        if k >= 2:   # the origin is the second period's (test above)
            worst, worst_sampled = max(worst, abs(error)), max(worst_sampled, abs(error_sampled))
    assert worst < 1e-15
    assert worst_sampled > 2e-7       # (0.8 − 0.5) of a period at the rate it stopped from: 3e-7 rad
    with pytest.raises(ValueError, match="gyro_output 'filtered'"):
        StateEstimator(dt, gyro_output="filtered")


@pytest.mark.parametrize("bias_step", [1e-3, -2e-5])
def test_a_still_base_cancels_a_gyro_bias_and_its_drift(bias_step):
    """With the base reported still every 50 periods the frames' inertial angles follow the encoders,
    whatever the bias; the bias estimate converges to the bias (then the gyro alone drifts no more)."""
    dt = 1e-3
    est = StateEstimator(dt, gyro_output="sample")
    rng = np.random.default_rng(1)
    wobble = np.array([0.0, 2e-5, 0.0])          # the pitch axis holds, 4″ of wobble, on a still base
    bias = np.array([0.0, bias_step, 0.0])
    for k in range(1, 3001):
        theta = wobble * (1.0 - np.cos(2 * np.pi * k * dt))   # from rest
        theta_dot = wobble * 2 * np.pi * np.sin(2 * np.pi * k * dt)
        out = est.step(theta, gyro_rates(theta, theta_dot, np.zeros(3)) + bias + 2e-5 * rng.standard_normal(3))
        if k % 50 == 0:
            est.base_still(True)
            assert est._inertial == pytest.approx(theta, abs=2e-6)    # not bias × time: corrected
    assert est.bias_rad_s == pytest.approx(bias, abs=5e-6)
    assert out.inertial_rate_rad_s[1] == pytest.approx(theta_dot[1], abs=1e-4)   # debiased rate
    for _ in range(500):                           # then the base turns (not still): gyro alone
        out = est.step(theta, gyro_rates(theta, np.zeros(3), np.zeros(3)) + bias)
        est.base_still(False)
    assert abs(out.inertial_angle_rad[1] - theta[1]) < 3e-6  # 0.5 s at the residual bias, not 0.5·bias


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
