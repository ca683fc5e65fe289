"""Motor law, Stribeck friction and base motions."""

import numpy as np
import pytest

from arssp_hil.errors import UsageError
from arssp_hil.model import MotorParams, StribeckParams, base_motion_from_config
from arssp_hil.model.base_motion import RandomVibration, Sines, Steps
from arssp_hil.model.friction import sliding_friction_Nm, sticks
from arssp_hil.model.motor import axis_torque_Nm, current_rate_A_s, static_current_A

MOTOR = MotorParams(k_t=0.12, k_e=0.12, n=12.0, R_ohm=2.0, L_H=0.0, b_m=0.02)
FRICTION = StribeckParams(F_c_Nm=0.04, F_m_Nm=0.06, v_s_rad_s=0.01, k_v_Nms=0.01, alpha_rad_s=1e-4)


def test_motor_static_law_and_torque():
    i = static_current_A(MOTOR, 12.0, 0.5)                       # (12 − 0.12·12·0.5)/2
    assert i == pytest.approx(5.64)
    assert axis_torque_Nm(MOTOR, i, 0.5) == pytest.approx(12 * 0.12 * 5.64 - 0.02 * 0.5)
    inductive = MotorParams(0.12, 0.12, 12.0, 2.0, L_H=1e-3)
    assert current_rate_A_s(inductive, 12.0, 0.5, i) == pytest.approx(0.0, abs=1e-12)
    assert current_rate_A_s(inductive, 12.0, 0.5, 0.0) == pytest.approx(11.28 / 1e-3)


def test_motor_refuses_non_positive_resistance():
    with pytest.raises(UsageError, match="R_ohm"):
        MotorParams(0.1, 0.1, 1.0, 0.0)


def test_stribeck_curve_runs_from_breakaway_to_coulomb_plus_viscous():
    assert sliding_friction_Nm(FRICTION, 1e-9) == pytest.approx(0.06, rel=1e-6)
    assert sliding_friction_Nm(FRICTION, -1e-9) == pytest.approx(-0.06, rel=1e-6)
    assert sliding_friction_Nm(FRICTION, 1.0) == pytest.approx(0.04 + 0.01, rel=1e-9)
    assert sliding_friction_Nm(FRICTION, 0.0) == 0.0
    assert sliding_friction_Nm(FRICTION, 0.0, sign=-1.0) == pytest.approx(-0.06)
    assert sticks(FRICTION, 5e-5, 0.059) and not sticks(FRICTION, 5e-5, 0.061)
    assert not sticks(FRICTION, 2e-4, 0.0)
    with pytest.raises(UsageError, match="F_c_Nm <= F_m_Nm"):
        StribeckParams(0.1, 0.05, 0.01, 0.0, 1e-4)


def _check_derivatives(motion, times, tol_rate, tol_acc):
    eps = 1e-5
    for t in times:
        s, sp, sm = motion.sample(t), motion.sample(t + eps), motion.sample(t - eps)
        np.testing.assert_allclose((sp.angles_rad - sm.angles_rad) / (2 * eps), s.rates_rad_s,
                                   atol=tol_rate)
        np.testing.assert_allclose((sp.rates_rad_s - sm.rates_rad_s) / (2 * eps), s.accels_rad_s2,
                                   atol=tol_acc)


def test_steps_reach_each_target_smoothly():
    motion = Steps([(0.2, [0.01, -0.02, 0.0]), (1.0, [0.0, 0.03, 0.05])], ramp_s=0.1)
    np.testing.assert_array_equal(motion.sample(0.1).angles_rad, np.zeros(3))
    done = motion.sample(0.31)
    np.testing.assert_allclose(done.angles_rad, [0.01, -0.02, 0.0], atol=1e-15)
    assert np.all(done.rates_rad_s == 0) and np.all(done.accels_rad_s2 == 0)
    np.testing.assert_allclose(motion.sample(5.0).angles_rad, [0.0, 0.03, 0.05], atol=1e-15)
    mid = motion.sample(0.25)
    np.testing.assert_allclose(mid.angles_rad, [0.005, -0.01, 0.0], atol=1e-15)
    np.testing.assert_allclose(mid.rates_rad_s, 1.875 / 0.1 * np.array([0.01, -0.02, 0.0]))
    _check_derivatives(motion, [0.23, 0.27, 1.05], 1e-8, 1e-4)


def test_sines_derivatives_and_turntable_rate():
    motion = Sines([0.02, 0.03, 0.0], [1.0, 0.5, 0.0], phase_rad=[0.3, 0.0, 0.0])
    _check_derivatives(motion, [0.0, 0.37, 1.9], 1e-8, 1e-5)
    assert motion.sample(0.0).rates_rad_s[1] == pytest.approx(0.03 * np.pi)


def test_random_vibration_is_seeded_band_limited_and_has_the_rms():
    rms = np.array([1e-3, 2e-3, 5e-4])
    a = RandomVibration(rms, (0.5, 8.0), seed=42, period_s=20.0)
    b = RandomVibration(rms, (0.5, 8.0), seed=42, period_s=20.0)
    c = RandomVibration(rms, (0.5, 8.0), seed=43, period_s=20.0)
    angles = np.array([a.sample(t).angles_rad for t in np.arange(20000) * 1e-3])
    np.testing.assert_allclose(np.sqrt(np.mean(angles**2, axis=0)), rms, rtol=1e-9)
    assert all(np.array_equal(a.sample(t).omega_b, b.sample(t).omega_b) for t in (0.0, 3.3, 17.1))
    assert not np.array_equal(a.sample(3.3).angles_rad, c.sample(3.3).angles_rad)
    power = np.abs(np.fft.rfft(angles[:, 0])) ** 2
    f = np.fft.rfftfreq(len(angles), 1e-3)
    in_band, above, below = (power[(f > 1) & (f < 5)].mean(), power[f > 40].mean(),
                             power[(f > 0) & (f < 0.1)].mean())
    assert above < 1e-4 * in_band and below < 0.1 * in_band
    _check_derivatives(a, [1.2345, 9.87], 2e-4, 2e-1)


def test_base_motion_from_config_builds_each_kind_and_names_bad_keys():
    still = base_motion_from_config({"type": "still", "angles_deg": [0, 1, 0]})
    assert still.sample(3.0).angles_rad[1] == pytest.approx(np.radians(1.0))
    steps = base_motion_from_config({"type": "steps", "steps": [[0.1, [0, 2, 0]]], "ramp_s": 0.05})
    assert steps.sample(1.0).angles_rad[1] == pytest.approx(np.radians(2.0))
    sines = base_motion_from_config({"type": "sines", "amplitude_deg": [1, 0, 0],
                                     "frequency_hz": [2, 0, 0]})
    assert sines.sample(0.125).angles_rad[0] == pytest.approx(np.radians(1.0))
    rnd = base_motion_from_config({"type": "random", "rms_deg": [0.1, 0.1, 0], "band_hz": [0, 5],
                                   "seed": 1, "period_s": 5.0})
    assert rnd.sample(1.0).angles_rad[2] == 0.0
    with pytest.raises(UsageError, match="base_motion.type"):
        base_motion_from_config({"type": "tornado"})
    with pytest.raises(UsageError, match="base_motion.amplitude_deg"):
        base_motion_from_config({"type": "sines", "amplitude_deg": [1, 2]})
    with pytest.raises(UsageError, match=r"base_motion.steps\[0\]"):
        base_motion_from_config({"type": "steps", "steps": [5]})
