"""Plant: energy conservation, stiction, prescribed axes, boresight, profile loading, determinism."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from arssp_hil.errors import ProfileError
from arssp_hil.model import GimbalDynamics, MotorParams, Plant, PlantParams
from arssp_hil.model.base_motion import RandomVibration, Sines, Steps, Still
from arssp_hil.model.kinematics import base_rate_from_gyros, c_by
from arssp_hil.model.motor import static_current_A

SIM_YAML = Path(__file__).resolve().parents[2] / "bench_profiles" / "sim.yaml"


@pytest.fixture(scope="module")
def sim_data():
    return yaml.safe_load(SIM_YAML.read_text())


@pytest.fixture(scope="module")
def sim(sim_data):
    return PlantParams.from_profile(sim_data)


def _replace(params, **kw):
    fields = dict(params.__dict__)
    fields.update(kw)
    return PlantParams(**fields)


def test_from_profile_reads_sim_yaml(sim):
    assert sim.inertia_kg_m2[2] == (0.065, 0.055, 0.045)
    assert sim.motors[1] == MotorParams(k_t=0.12, k_e=0.12, n=12.0, R_ohm=2.0, L_H=0.0, b_m=0.02)
    assert sim.friction[0].F_m_Nm == 0.08 and sim.friction[2].alpha_rad_s == 1e-4
    assert sim.dt_s == 0.001 and sim.substeps == 4 and sim.friction_enabled


def test_from_profile_names_the_missing_field(sim_data):
    data = copy.deepcopy(sim_data)
    del data["plant"]["motors"]["pitch"]["k_t"]
    del data["plant"]["inertia_kg_m2"]["roll"]
    with pytest.raises(ProfileError) as err:
        PlantParams.from_profile(data)
    text = str(err.value)
    assert "plant.motors.pitch" in text and "k_t" in text and "plant.inertia_kg_m2.roll" in text


def test_fast_electrical_pole_asks_for_more_substeps(sim_data):
    data = copy.deepcopy(sim_data)
    data["plant"]["motors"]["azimuth"]["L_H"] = 1e-4           # L/R = 50 µs < 250 µs substep
    with pytest.raises(ProfileError, match=r"plant.motors.azimuth.L_H.*substeps >= 8"):
        PlantParams.from_profile(data)


@pytest.mark.slow
def test_kinetic_energy_conserved_free_gimbal(sim):
    """No friction, no damping, no torque (k_t = k_e = b_m = 0), base still, rates (0.3, −0.4, 0.8)
    rad/s, 10 s. RK4 at h = 0.25 ms: the global error is O(h⁴) with time scales ~1 s (measured
    9e-15 relative); we bound the drift at 1e-9 of the energy (≫ rounding over 40 000 substeps,
    ≪ the 1e-4 a first-order method would leave)."""
    free = MotorParams(k_t=0.0, k_e=0.0, n=1.0, R_ohm=1.0)
    params = _replace(sim, motors=(free,) * 3, friction_enabled=False)
    plant = Plant(params, Still(), theta_dot0_rad_s=[0.3, -0.4, 0.8])
    dyn = params.dynamics()
    e0 = dyn.kinetic_energy(plant.theta, plant.theta_dot, np.zeros(3))
    energies = []
    for _ in range(10_000):
        plant.step(np.zeros(3))
        energies.append(dyn.kinetic_energy(plant.theta, plant.theta_dot, np.zeros(3)))
    assert plant.t_s == pytest.approx(10.0, abs=1e-12)
    assert np.ptp(plant.theta) > 1.0                     # it really tumbled through coupling
    assert max(abs(e - e0) for e in energies) < 1e-9 * e0


def _pitch_plant(sim, u_pitch_V):
    plant = Plant(sim, Still())
    for _ in range(300):
        plant.step([0.0, u_pitch_V, 0.0])
    return plant


def test_stiction_holds_just_below_breakaway(sim):
    """Static motor torque n k_t u / R just under pitch F_m = 0.06 N·m: the axis does not move."""
    u = 0.98 * sim.friction[1].F_m_Nm * sim.motors[1].R_ohm / (sim.motors[1].n * sim.motors[1].k_t)
    plant = _pitch_plant(sim, u)
    assert np.all(plant.theta == 0.0) and np.all(plant.theta_dot == 0.0)
    assert plant.current_A[1] == pytest.approx(u / sim.motors[1].R_ohm)


def test_stiction_breaks_just_above_breakaway(sim):
    u = 1.02 * sim.friction[1].F_m_Nm * sim.motors[1].R_ohm / (sim.motors[1].n * sim.motors[1].k_t)
    plant = _pitch_plant(sim, u)
    assert plant.theta[1] > 1e-6 and plant.theta_dot[1] > 0.0
    assert plant.theta[0] == 0.0 and plant.theta[2] == 0.0


def test_a_coasting_axis_comes_to_rest_and_stays(sim):
    plant = Plant(sim, Still(), theta_dot0_rad_s=[0.0, 0.05, 0.0])
    for _ in range(500):
        plant.step(np.zeros(3))
    rest = plant.theta[1]
    assert rest > 0.0 and plant.theta_dot[1] == 0.0
    for _ in range(200):
        plant.step(np.zeros(3))
    assert plant.theta[1] == rest


def _sine(amp, f_hz, phase=0.0):
    w = 2 * math.pi * f_hz
    return lambda t: (amp * math.sin(w * t + phase), amp * w * math.cos(w * t + phase),
                      -amp * w * w * math.sin(w * t + phase))


@pytest.mark.slow
def test_prescribed_axes_follow_exactly_and_pitch_feels_the_coupling(sim):
    """paper-sim style: roll and azimuth prescribed, pitch free, no friction, u = 0. The pitch
    motion matches an independent integration of M_PP θ''_P = T_P − h_P − M_P,rest θ''_rest built
    from GimbalDynamics.inverse at a 5× finer step."""
    params = _replace(sim, friction_enabled=False)
    roll, az = _sine(math.radians(2), 2.0), _sine(math.radians(2), 3.0, math.pi)
    plant = Plant(params, Still(), prescribed={0: roll, 2: az})
    for _ in range(500):
        plant.step(np.zeros(3))
        assert plant.theta[0] == roll(plant.t_s)[0] and plant.theta[2] == az(plant.t_s)[0]
        assert plant.theta_dot[0] == roll(plant.t_s)[1]
    assert abs(plant.theta[1]) > 1e-5                     # the coupling moved the free axis

    dyn, m = GimbalDynamics(*sim.inertia_kg_m2), sim.motors[1]
    damping = m.n**2 * m.k_t * m.k_e / m.R_ohm + m.b_m
    z = np.zeros(3)

    def pitch_acc(t, q, v):
        theta = np.array([roll(t)[0], q, az(t)[0]])
        rates = np.array([roll(t)[1], v, az(t)[1]])
        acc0 = np.array([roll(t)[2], 0.0, az(t)[2]])
        t0 = dyn.inverse(theta, rates, acc0, z, z)[1]
        t1 = dyn.inverse(theta, rates, acc0 + [0, 1, 0], z, z)[1]
        return (-damping * v - t0) / (t1 - t0)

    q, v, h = 0.0, 0.0, 5e-5
    for k in range(10_000):
        t = k * h
        k1 = (v, pitch_acc(t, q, v))
        k2 = (v + h / 2 * k1[1], pitch_acc(t + h / 2, q + h / 2 * k1[0], v + h / 2 * k1[1]))
        k3 = (v + h / 2 * k2[1], pitch_acc(t + h / 2, q + h / 2 * k2[0], v + h / 2 * k2[1]))
        k4 = (v + h * k3[1], pitch_acc(t + h, q + h * k3[0], v + h * k3[1]))
        q += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    assert plant.theta[1] == pytest.approx(q, rel=1e-6, abs=1e-12)


def _turn(axis, beta):
    angles = [0.0, 0.0, 0.0]
    angles[axis] = beta
    return Steps([(0.05, angles)], ramp_s=0.1)


@pytest.mark.parametrize("base_axis, error_index", [(0, 1), (1, 0)])
@pytest.mark.slow
def test_boresight_sees_the_base_turn_and_not_a_counter_rotated_one(sim, base_axis, error_index):
    """Turntable roll (base Y) shows as a rotation about inertial Y, pitch (base X) about X; a gimbal
    that counter-rotates the same axis leaves no residual."""
    beta = math.radians(3.0)
    hold = {j: (lambda t: (0.0, 0.0, 0.0)) for j in range(3)}
    plant = Plant(sim, _turn(base_axis, beta), prescribed=hold)
    motion = _turn(base_axis, beta)
    counter = dict(hold)
    counter[base_axis] = lambda t: tuple(-motion.sample(t).__dict__[k][base_axis]
                                         for k in ("angles_rad", "rates_rad_s", "accels_rad_s2"))
    stabilized = Plant(sim, _turn(base_axis, beta), prescribed=counter)
    for _ in range(300):
        plant.step(np.zeros(3))
        stabilized.step(np.zeros(3))
    err = plant.boresight_error_rad()
    assert err[error_index] == pytest.approx(beta, rel=1e-12) and err[1 - error_index] == 0.0
    assert np.allclose(stabilized.boresight_error_rad(), 0.0, atol=1e-15)


def _rotation_vector(delta):
    """φ with exp([φ]×) = δ, checked by Rodrigues' formula."""
    vee = 0.5 * np.array([delta[2, 1] - delta[1, 2], delta[0, 2] - delta[2, 0], delta[1, 0] - delta[0, 1]])
    angle = math.atan2(np.linalg.norm(vee), 0.5 * (np.trace(delta) - 1.0))
    phi = vee * angle / np.linalg.norm(vee)
    k = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]]) / angle
    assert np.allclose(np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k, delta, atol=1e-13)
    return phi


def test_boresight_is_the_rotation_of_the_camera_frame_since_the_start(sim):
    """With every gimbal axis and the base moving, the boresight error is the X and Y parts of the
    rotation vector of C(t)ᵀ C(0), C = C_by(θ) C_by(base angles) from the kinematics' frame matrices;
    read twice in one step it is the same."""
    moving = {0: _sine(0.3, 0.7), 1: _sine(0.2, 1.1), 2: _sine(0.5, 0.4)}
    base = Sines([0.05, 0.08, 0.0], [0.9, 0.6, 0.0])
    plant = Plant(sim, base, prescribed=moving)
    cam0 = c_by(plant.theta) @ c_by(base.sample(0.0).angles_rad)
    for n in range(1, 401):
        plant.step(np.zeros(3))
        if n % 100 == 0:
            cam = c_by(plant.theta) @ c_by(base.sample(plant.t_s).angles_rad)
            phi = _rotation_vector(cam.T @ cam0)
            assert plant.boresight_error_rad() == pytest.approx((phi[0], phi[1]), rel=1e-12, abs=1e-15)
            assert plant.boresight_error_rad() == plant.boresight_error_rad()


def test_azimuth_turns_about_the_boresight(sim):
    az = {0: lambda t: (0.0, 0.0, 0.0), 1: lambda t: (0.0, 0.0, 0.0), 2: _sine(0.4, 1.0)}
    plant = Plant(sim, Still(), prescribed=az)
    for _ in range(200):
        plant.step(np.zeros(3))
    assert abs(plant.theta[2]) > 0.3
    assert plant.boresight_error_rad() == (0.0, 0.0)


def test_gyros_and_encoders_read_the_state(sim):
    base = Sines([0.01, 0.02, 0.0], [1.0, 0.7, 0.0])
    plant = Plant(_replace(sim, friction_enabled=False), base)
    for _ in range(100):
        plant.step([0.3, -0.2, 0.1])
    np.testing.assert_allclose(base_rate_from_gyros(plant.encoder_angles(), plant.theta_dot,
                                                    plant.gyro_rates()),
                               base.sample(plant.t_s).omega_b, atol=1e-12)
    np.testing.assert_allclose(plant.current_A,
                               static_current_A(sim.motors[0], np.array([0.3, -0.2, 0.1]),
                                                plant.theta_dot))


def test_inductive_motor_current_lags_by_its_time_constant(sim):
    """L = 1 mH, R = 2 Ω: τ = 0.5 ms; the current after one 1 ms step is (1 − e⁻²) of its target."""
    m = MotorParams(0.12, 0.12, 12.0, 2.0, L_H=1e-3, b_m=0.02)
    params = _replace(sim, motors=(m,) * 3, friction_enabled=False)
    plant = Plant(params, Still(), prescribed={j: (lambda t: (0.0, 0.0, 0.0)) for j in range(3)})
    plant.step([4.0, 4.0, 4.0])
    np.testing.assert_allclose(plant.current_A, 2.0 * (1 - math.exp(-2.0)), rtol=1e-3)  # RK4, hR/L = 0.5
    for _ in range(10):
        plant.step([4.0, 4.0, 4.0])
    np.testing.assert_allclose(plant.current_A, 2.0, rtol=1e-8)


@pytest.mark.slow
def test_plant_is_deterministic(sim):
    """Same inputs and seed → bit-identical state (the real-time factor is tools/benchmark's)."""
    def run():
        plant = Plant(sim, RandomVibration([1e-3, 1e-3, 0.0], (0.5, 10.0), seed=5, period_s=10.0))
        for k in range(1000):
            plant.step([0.5 * math.sin(k * 1e-2), 0.3, -0.2])
        return plant

    a, b = run(), run()
    assert np.array_equal(a.theta, b.theta) and np.array_equal(a.theta_dot, b.theta_dot)
    assert a.t_s == 1.0 and np.any(a.theta != 0.0)


@pytest.mark.parametrize("jit", [False, True])
def test_the_mean_gyro_sees_a_joint_that_sticks_within_a_step(sim, jit):
    """An integrating gyro board reports ∫ g dt / dt (`gyro_mean_rates`): summed, it is the frame's
    inertial turn exactly, through the step in which its joint sticks and the frame starts to turn
    with the base; the end-of-step samples' trapezoid misses the motion inside that step."""
    base = Sines([0.0, 0.02, 0.0], [0.0, 0.5, 0.0])     # the base turns about X, the pitch axis
    plant = Plant(sim, base, theta_dot0_rad_s=[0.0, -0.03, 0.0], jit=jit)
    mean_turn = trapezoid = 0.0
    last = float(plant.gyro_rates()[1])
    stuck_at = None
    for k in range(400):
        plant.step(np.zeros(3))
        mean_turn += float(plant.gyro_mean_rates()[1]) * sim.dt_s
        now = float(plant.gyro_rates()[1])
        trapezoid += 0.5 * (last + now) * sim.dt_s
        last = now
        if stuck_at is None and plant.theta_dot[1] == 0.0:
            stuck_at = k
    assert stuck_at is not None and 0 < stuck_at < 399      # the joint stuck during the run
    truth = float(base.sample(plant.t_s).angles_rad[1]) + float(plant.theta[1])   # about X, from 0
    assert mean_turn == pytest.approx(truth, abs=1e-12)
    assert abs(trapezoid - truth) > 1e-8, trapezoid - truth
