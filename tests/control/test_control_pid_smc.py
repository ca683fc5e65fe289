"""PID anti-windup and derivative; SMC reaching the boundary layer; SMC-CMAC removing steady error."""

import math

import pytest

from arssp_hil.control import CMAC, PID, SMC, AxisMeas, AxisNominal, AxisRef, CmacControl

DT = 1e-3
# The sim profile's pitch axis: J = Jpx + Jyx, motor 12:1, 0.12 N·m/A, 2 Ω.
PITCH = AxisNominal(J_kg_m2=0.085, n=12.0, k_t=0.12, k_e=0.12, R_ohm=2.0, b_m=0.02)


def _pid(**kw):
    args = dict(kp=0.5, ki=100.0, kd=0.0, dt_s=DT, derivative_filter_hz=100.0,
                integral_limit_V=100.0, output_limit_V=1.0)
    args.update(kw)
    return PID(**args)


def test_pid_saturated_output_does_not_wind_up_and_recovers_at_once():
    pid = _pid()
    for _ in range(2000):                       # 2 s pushed into +1 V saturation
        u = pid.step(AxisRef(1.0, 0.0, 0.0), AxisMeas(0.0, 0.0))
    assert u == 1.0
    assert pid.integral_V <= 0.5 + 100.0 * DT   # stopped where the output hit the limit
    steps_to_negative = None
    for k in range(5000):                       # the error reverses
        if pid.step(AxisRef(-0.2, 0.0, 0.0), AxisMeas(0.0, 0.0)) < 0.0:
            steps_to_negative = k
            break
    # Without conditional integration the integral would be 200 V and take 10 s to unwind.
    assert steps_to_negative is not None and steps_to_negative * DT < 0.05


def test_pid_integral_is_clamped_to_its_limit():
    pid = _pid(integral_limit_V=0.3, output_limit_V=math.inf)
    for _ in range(1000):
        pid.step(AxisRef(1.0, 0.0, 0.0), AxisMeas(0.0, 0.0))
    assert pid.integral_V == pytest.approx(0.3)


def test_pid_derivative_acts_on_measured_rate_without_kick_on_a_step():
    pid = _pid(kp=2.0, ki=0.0, kd=0.5, output_limit_V=math.inf)
    assert pid.step(AxisRef(0.1, 0.0, 0.0), AxisMeas(0.0, 0.0)) == pytest.approx(0.2)
    for _ in range(200):                        # a steady measured rate: D = −kd · rate
        u = pid.step(AxisRef(0.0, 0.0, 0.0), AxisMeas(0.0, 1.0))
    assert u == pytest.approx(-0.5, rel=1e-6)
    pid.reset()
    assert pid.integral_V == 0.0


def _simulate(ctrl, ref, theta0=0.0, rate0=0.0, duration_s=1.0, disturbance_rad_s2=0.0, sub=10):
    """The nominal plant θ'' = A + B u (+ a disturbance), zero-order hold, fine Euler substeps."""
    theta, rate = theta0, rate0
    trace = []
    for k in range(int(round(duration_s / DT))):
        u = ctrl.step(ref, AxisMeas(theta, rate))
        smc = ctrl if isinstance(ctrl, SMC) else ctrl.feedback
        trace.append((k * DT, theta, smc.s))
        h = DT / sub
        for _ in range(sub):
            acc = PITCH.A(rate) + PITCH.B * u + disturbance_rad_s2
            theta += h * rate
            rate += h * acc
    return trace


def test_smc_sliding_variable_reaches_the_boundary_layer_in_finite_time():
    smc = SMC(PITCH, c=30.0, eta=15.1, delta0=0.03, delta1=5.0)
    ref = AxisRef(math.radians(1.0), 0.0, 0.0)
    trace = _simulate(smc, ref, rate0=-0.3)
    s0 = abs(trace[0][2])
    layer = [abs(s) <= 0.03 + 5.0 * abs(th - ref.angle_rad) for _, th, s in trace]
    t_reach = trace[layer.index(True)][0]
    assert 0.0 < t_reach <= 2.0 * s0 / 15.1 + DT        # s' ≤ −η/2 outside the layer
    assert all(layer[layer.index(True):])               # and it stays inside
    assert abs(trace[-1][1] - ref.angle_rad) < 1e-5


def test_smc_cmac_learns_away_the_steady_error_smc_leaves_under_a_disturbance():
    ref = AxisRef(math.radians(1.0), 0.0, 0.0)

    def final_error(ctrl):
        trace = _simulate(ctrl, ref, duration_s=2.0, disturbance_rad_s2=-5.0)
        return abs(trace[-1][1] - ref.angle_rad)

    smc_error = final_error(SMC(PITCH, 30.0, 15.1, 0.03, 5.0))
    cmac = CMAC(500, 5, 2048, (math.radians(-10), math.radians(10)), 0.1, 0.04, "ca-os", 1.34, 0.02)
    combined = CmacControl(SMC(PITCH, 30.0, 15.1, 0.03, 5.0), cmac)
    assert smc_error > 3e-4                              # the boundary layer's steady error
    assert final_error(combined) < 0.05 * smc_error
    assert abs(combined.u_n) > 10 * abs(combined.u_fb)  # the CMAC holds the disturbance
