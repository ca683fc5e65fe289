"""The turntable twin's axis moves continuously: the rate linear within each
substep, the angle its exact integral, within the rate and acceleration limits, landing exactly on
its demand; and the plant's base samples that motion at any moment of the period."""

import math

import numpy as np
import pytest

from arssp_hil.sim.bench import TwinBase
from arssp_hil.sim.serial_turntable import TurntableTwin
from arssp_hil.sim.serial_turntable_axis import TurntableAxis
from arssp_hil.units import deg_to_rad
from conftest import CHECKOUT

DT = 1e-3
MAX_RATE, ACCEL = deg_to_rad(90.0), deg_to_rad(150.0)


def _axis(**kw):
    return TurntableAxis(angle_limit_rad=deg_to_rad(45.0), max_rate_rad_s=MAX_RATE, accel_rad_s2=ACCEL,
                         accuracy_rad=0.0, in_position_rad=deg_to_rad(0.001), error_phase_rad=0.0, **kw)


def _run(axis, seconds, dt=DT):
    """(angles, rates) at the end of each advance, the start state first."""
    angles, rates = [axis.angle_rad], [axis.rate_rad_s]
    for k in range(round(seconds / dt)):
        axis.advance(k * dt, dt)
        angles.append(axis.angle_rad)
        rates.append(axis.rate_rad_s)
    return np.array(angles), np.array(rates)


def _pos_move(target_deg, slew_deg_s=None, start_deg=0.0):
    axis = _axis()
    axis.angle_rad = deg_to_rad(start_deg)
    axis.set_mode("POS", 0.0)
    axis.target_rad = deg_to_rad(target_deg)
    if slew_deg_s is not None:
        axis.slew_rate_rad_s = deg_to_rad(slew_deg_s)
    return axis


@pytest.mark.parametrize("target_deg, slew_deg_s", [(1.0, 20.0), (5.0, 20.0), (-3.3, 7.0), (40.0, None),
                                                    (0.01, 20.0), (2e-5, 20.0), (0.7123, 90.0)])
def test_a_position_move_lands_exactly_on_its_demand_at_rest_within_the_limits(target_deg, slew_deg_s):
    axis = _pos_move(target_deg, slew_deg_s)
    angles, rates = _run(axis, 2.0)
    target, slew = deg_to_rad(target_deg), deg_to_rad(slew_deg_s or 90.0)
    assert axis.angle_rad == target and axis.rate_rad_s == 0.0 and axis.in_position()
    # the angle is the integral of the rate (constant acceleration within each step)
    assert np.allclose(np.diff(angles), 0.5 * (rates[1:] + rates[:-1]) * DT, rtol=0.0, atol=1e-12)
    assert np.max(np.abs(np.diff(rates))) <= ACCEL * DT * (1 + 1e-9)          # the acceleration limit
    assert np.max(np.abs(rates)) <= slew * (1 + 1e-12)                       # the rate demand
    sign = math.copysign(1.0, target)
    assert np.min(sign * rates) >= 0.0                                        # never backs up
    assert np.max(sign * angles) <= abs(target) + 1e-15                       # no overshoot


def test_a_move_takes_the_continuous_time_trapezoid_profile():
    """5° at 20°/s with 150°/s² ramps: accelerate 0.1333 s, cruise, brake — 0.3833 s in all."""
    axis = _pos_move(5.0, 20.0)
    _, rates = _run(axis, 0.5)
    moving = np.flatnonzero(rates)
    assert (moving[-1] + 1) * DT == pytest.approx(5.0 / 20.0 + 20.0 / 150.0, abs=2 * DT)


def test_a_new_demand_while_moving_reverses_within_the_limits_and_lands():
    axis = _pos_move(40.0)
    a1, r1 = _run(axis, 0.5)
    axis.target_rad = deg_to_rad(-10.0)
    a2, r2 = _run(axis, 2.0)
    rates = np.concatenate([r1, r2[1:]])
    assert np.max(np.abs(np.diff(rates))) <= ACCEL * DT * (1 + 1e-9)
    assert axis.angle_rad == deg_to_rad(-10.0) and axis.rate_rad_s == 0.0
    assert np.min(a2) >= deg_to_rad(-10.0) - 1e-15


def test_rate_mode_brakes_onto_the_end_of_travel_and_stays():
    axis = _axis()
    axis.set_mode("RATE", 0.0)
    axis.rate_demand_rad_s = MAX_RATE
    angles, rates = _run(axis, 1.5)
    assert np.max(angles) <= deg_to_rad(45.0) and axis.at_limit() and axis.rate_rad_s == 0.0
    assert np.max(np.abs(np.diff(rates))) <= ACCEL * DT * (1 + 1e-9)
    assert np.allclose(np.diff(angles), 0.5 * (rates[1:] + rates[:-1]) * DT, rtol=0.0, atol=1e-12)


def test_within_an_advance_the_rate_is_linear_and_the_angle_its_integral():
    axis = _pos_move(3.0, 20.0)
    _run(axis, 0.05)
    angle0, rate0 = axis.angle_rad, axis.rate_rad_s
    axis.advance(0.05, 4 * DT)            # four substeps of 1 ms
    fractions = np.linspace(0.0, 1.0, 401)
    motion = np.array([axis.motion_at(f) for f in fractions])
    assert motion[0, :2] == pytest.approx([angle0, rate0], abs=0.0)
    assert tuple(motion[-1]) == (axis.angle_rad, axis.rate_rad_s, axis.accel_now_rad_s2)
    assert np.max(np.abs(np.diff(motion[:, 1]))) <= ACCEL * 4 * DT / 400 * (1 + 1e-9)   # continuous
    integral = angle0 + np.concatenate([[0.0], np.cumsum(0.5 * (motion[1:, 1] + motion[:-1, 1]) * 4 * DT / 400)])
    assert np.max(np.abs(motion[:, 0] - integral)) < 1e-12


def test_the_plant_base_samples_the_table_top_at_any_moment_of_the_period():
    with TurntableTwin(seed=1) as twin:
        base = TwinBase(twin, DT)
        assert base.constant_within_step
        pitch = twin._axes[twin.table.axis_numbers["pitch"]]
        twin.interlock_open = False
        pitch.set_mode("POS", 0.0)
        pitch.target_rad = deg_to_rad(2.0)
        for _ in range(30):
            start = twin.base_state()
            twin.advance(DT)
        steps = twin.advances
        assert not base.constant_within_step
        t0, t1 = (steps - 1) * DT, steps * DT
        assert base.sample(t1) is twin.base_state()
        s0 = base.sample(t0)
        assert np.array_equal(s0.angles_rad, start.angles_rad) and np.array_equal(s0.rates_rad_s, start.rates_rad_s)
        mid = base.sample(0.5 * (t0 + t1))
        expected = 0.5 * (start.rates_rad_s + twin.base_state().rates_rad_s)
        assert mid.rates_rad_s == pytest.approx(expected, rel=1e-3)       # the rate half way between
        assert start.rates_rad_s[1] < mid.rates_rad_s[1] < twin.base_state().rates_rad_s[1]


def test_the_compiled_plant_and_the_python_reference_agree_on_the_moving_table():
    """Both sample the twin's base at the same stage times (it is no longer held over a step)."""
    import yaml

    from arssp_hil.model import Plant, PlantParams
    from arssp_hil.sim.bench import SteppedPlant

    params = PlantParams.from_profile(yaml.safe_load((CHECKOUT / "bench_profiles" / "sim.yaml").read_text()))
    runs = []
    for jit in (False, True):
        with TurntableTwin(seed=2) as twin:
            twin.interlock_open = False
            for name, target_deg in (("pitch", 0.3), ("roll", -0.2)):
                axis = twin._axes[twin.table.axis_numbers[name]]
                axis.set_mode("POS", 0.0)
                axis.target_rad = deg_to_rad(target_deg)
            plant = Plant(params, TwinBase(twin, params.dt_s), jit=jit)
            stepped = SteppedPlant(plant, twin, [], params.dt_s)
            history = []
            for k in range(200):
                stepped.step([0.3 * math.sin(0.05 * k), -0.2, 0.1])
                history.append(np.concatenate([plant.theta, plant.theta_dot, plant.current_A]))
            runs.append(np.array(history))
    assert np.array_equal(runs[0], runs[1])
    assert np.max(np.abs(runs[0][:, 3:5])) > 1e-3     # the frames were dragged by the moving table


@pytest.mark.parametrize("angle_deg", [0.0, -0.0, 1e-9, -12.5, 44.999999, 45.0 - 1e-11, 46.0])
@pytest.mark.parametrize("rate_rad_s", [0.0, -0.0, 1e-9])
def test_an_idle_axis_keeps_the_exact_state_the_full_substep_gives(angle_deg, rate_rad_s):
    """The idle shortcut (OFF, at rest, clear of the limits) leaves angle, rate and acceleration
    bit for bit (sign of zero included) as the motion law's own substep does, and near or past a
    limit or while moving the law itself runs."""
    def state(axis):
        return tuple((v, math.copysign(1.0, v)) for v in (axis.angle_rad, axis.rate_rad_s, axis.accel_now_rad_s2))

    fast, full = _axis(), _axis()
    for axis in (fast, full):
        axis.angle_rad, axis.rate_rad_s = deg_to_rad(angle_deg) if angle_deg else angle_deg, rate_rad_s
    for k in range(3):
        fast._substep(k * DT, DT)
        full._integrate(k * DT, DT)
        assert state(fast) == state(full)
