"""The SMC's sliding variable obeys its reaching law on the nominal plant (a flipped
sign or wrong term in control/smc.py — the A term included — fails here).

The plant is written out from the motor law, T = n k_t (u − k_e n θ')/R − b_m θ', θ'' = T/J, not taken
from AxisNominal's A and B, so the SMC's model inversion is checked against the physics it inverts.
"""

import math

import numpy as np
import pytest

from arssp_hil.control import SMC, AxisMeas, AxisNominal, AxisRef

DT = 1e-3
# strong back-EMF and viscous damping, so the drift term A(θ') is large against the switching term
AXIS = AxisNominal(J_kg_m2=0.085, n=12.0, k_t=0.12, k_e=0.12, R_ohm=2.0, b_m=0.05)
C, ETA, D0, D1 = 30.0, 15.1, 0.03, 5.0


def accel(u_V, rate_rad_s, ax=AXIS):
    """θ'' of the axis for armature voltage u at rate θ' (static current, L = 0), rad/s²."""
    current = (u_V - ax.k_e * ax.n * rate_rad_s) / ax.R_ohm
    return (ax.n * ax.k_t * current - ax.b_m * rate_rad_s) / ax.J_kg_m2


def _states(n, seed=3):
    rng = np.random.default_rng(seed)
    for k in range(n):
        scale = 1.0 if k % 2 else 0.01          # every other state near the reference
        ref = AxisRef(*rng.normal(0.0, [0.05, 0.5, 5.0]))
        meas = AxisMeas(*(np.array(ref[:2]) + rng.normal(0.0, [0.05, 0.5]) * scale))
        yield ref, meas


def test_on_the_nominal_plant_the_sliding_variable_follows_the_reaching_law():
    """s = e' + c e and s' = e'' + c e' = −η s/(|s| + δ0 + δ1|e|), inside and outside the layer."""
    smc = SMC(AXIS, C, ETA, D0, D1)
    inside = outside = 0
    for ref, meas in _states(200):
        u = smc.step(ref, meas)
        e, e_dot = meas.angle_rad - ref.angle_rad, meas.rate_rad_s - ref.rate_rad_s
        s = e_dot + C * e
        assert smc.s == pytest.approx(s, rel=1e-12, abs=1e-15)
        s_dot = accel(u, meas.rate_rad_s) - ref.accel_rad_s2 + C * e_dot
        layer = D0 + D1 * abs(e)
        assert s_dot == pytest.approx(-ETA * s / (abs(s) + layer), rel=1e-9, abs=1e-9)
        inside, outside = inside + (abs(s) <= layer), outside + (abs(s) > layer)
    assert inside > 20 and outside > 20


def test_smc_tracks_a_moving_reference_to_zero_error():
    """Following θ_ref = 1° sin(2π·2 t) from rest, in closed loop on the plant (fine Euler substeps):
    the sliding variable and the error both go to zero."""
    smc = SMC(AXIS, C, ETA, D0, D1)
    w, amp = 2 * math.pi * 2.0, math.radians(1.0)
    theta = rate = 0.0
    errors = []
    for k in range(1500):
        t = k * DT
        sin, cos = math.sin(w * t), math.cos(w * t)
        ref = AxisRef(amp * sin, amp * w * cos, -amp * w * w * sin)
        errors.append(abs(theta - ref.angle_rad))
        u = smc.step(ref, AxisMeas(theta, rate))
        for _ in range(20):
            a = accel(u, rate)
            theta += DT / 20 * rate
            rate += DT / 20 * a
    assert max(errors) > 1e-4                               # it starts off (rate 0 vs. amp·w)
    assert max(errors[-500:]) < 2e-5                        # rad: the last 0.5 s on the reference
    assert abs(smc.s) < 3e-4


def test_correction_is_the_switching_term_within_the_layer_and_scaled_back_outside():
    """correction_V: the part of u beyond the nominal inversion (the voltage that makes
    θ'' = θ_ref'' − c e' on the plant), times λ/|s| outside the layer λ = δ0 + δ1|e|."""
    smc = SMC(AXIS, C, ETA, D0, D1)
    b_per_V = accel(1.0, 0.0) - accel(0.0, 0.0)
    for ref, meas in _states(100, seed=8):
        u = smc.step(ref, meas)
        e = meas.angle_rad - ref.angle_rad
        wanted = ref.accel_rad_s2 - C * (meas.rate_rad_s - ref.rate_rad_s)
        u_equivalent = (wanted - accel(0.0, meas.rate_rad_s)) / b_per_V
        layer = D0 + D1 * abs(e)
        scale = min(1.0, layer / abs(smc.s))
        assert smc.correction_V == pytest.approx((u - u_equivalent) * scale, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_output_is_clipped_to_the_limit_both_ways(sign):
    smc = SMC(AXIS, C, ETA, D0, D1, output_limit_V=2.0)
    far = AxisMeas(-sign * 0.5, -sign * 2.0)    # below (above) the reference, moving away: u ≫ 2 V
    assert smc.step(AxisRef(0.0, 0.0, 0.0), far) == sign * 2.0
    near = AxisMeas(-sign * 1e-4, 0.0)
    u = smc.step(AxisRef(0.0, 0.0, 0.0), near)
    assert 0.0 < sign * u < 2.0


def test_fresh_and_reset_controllers_report_no_sliding_variable():
    smc = SMC(AXIS, C, ETA, D0, D1)
    assert smc.s == smc.correction_V == 0.0
    smc.step(AxisRef(0.01, 0.0, 0.0), AxisMeas(0.0, 0.2))
    assert smc.s != 0.0 and smc.correction_V != 0.0
    smc.reset()
    assert smc.s == smc.correction_V == 0.0
