"""The breakaway ramp (control/breakaway.py, docs/control.md "Breakaway compensation"): at rest, off
a holding reference, a torque toward the reference that grows until the joint moves."""

import copy

import numpy as np
import pytest

from arssp_hil.cli import main
from arssp_hil.control.breakaway import BreakawayRamp
from arssp_hil.control.estimator import StateEstimate
from arssp_hil.control.law import build_control_law
from arssp_hil.model.friction import StribeckParams
from arssp_hil.model.motor import MotorParams
from arssp_hil.profile import load_profile

STRIBECK = StribeckParams(F_c_Nm=0.04, F_m_Nm=0.06, v_s_rad_s=0.01, k_v_Nms=0.01, alpha_rad_s=1e-4)
MOTOR = MotorParams(k_t=0.12, k_e=0.12, n=12.0, R_ohm=2.0)
VOLT_PER_NM = 2.0 / (12 * 0.12)
DT = 1e-3
BAND = 1e-8


def _ramp(wait_s=0.0):
    return BreakawayRamp(STRIBECK, MOTOR, DT, error_rad=BAND, ramp_breakaways_per_s=5.0, rest_rate_rad_s=2e-5,
                         wait_s=wait_s)


def test_at_rest_off_the_reference_the_torque_grows_toward_it_up_to_the_cap():
    ramp = _ramp()
    volts = [ramp.step(2e-7, 0.0, 0.0, 0.0) for _ in range(400)]   # 0.04″ above the reference
    per_period = 5.0 * 0.06 * DT                                     # N·m
    assert volts[0] == pytest.approx(-per_period * VOLT_PER_NM)
    assert volts[9] == pytest.approx(-10 * per_period * VOLT_PER_NM)
    cap_V = BreakawayRamp.CAP_BREAKAWAYS * 0.06 * VOLT_PER_NM
    assert volts[-1] == pytest.approx(-cap_V)                        # capped after 0.3 s
    ramp.reset()
    assert ramp.step(-2e-7, 0.0, 0.0, 0.0) == pytest.approx(per_period * VOLT_PER_NM)   # below: pushes up


def test_the_wait_is_whole_periods_and_never_shorter_than_asked():
    for wait_s, periods in ((0.05, 50), (0.0004, 1), (0.0025, 3), (0.0, 0)):
        ramp = _ramp(wait_s=wait_s)
        volts = [ramp.step(2e-7, 0.0, 0.0, 0.0) for _ in range(periods + 1)]
        assert volts[:periods] == [0.0] * periods and volts[-1] < 0.0, (wait_s, volts)


def test_a_joint_stuck_for_less_than_the_wait_is_left_alone():
    ramp = _ramp(wait_s=0.05)
    assert [ramp.step(2e-7, 0.0, 0.0, 0.0) for _ in range(50)] == [0.0] * 50
    assert ramp.step(2e-7, 0.0, 0.0, 0.0) == pytest.approx(-5.0 * 0.06 * DT * VOLT_PER_NM)
    ramp.step(2e-7, 0.0, 0.0, 3e-5)                                   # it moved: the wait starts over
    assert [ramp.step(2e-7, 0.0, 0.0, 0.0) for _ in range(50)] == [0.0] * 50
    assert ramp.step(2e-7, 0.0, 0.0, 0.0) < 0.0
    ramp.reset()                                                      # a new run: so it does
    assert [ramp.step(2e-7, 0.0, 0.0, 0.0) for _ in range(50)] == [0.0] * 50
    for _ in range(30):
        ramp.step(2e-7, 0.0, 0.0, 0.0)
    assert ramp.step(-2e-7, 0.0, 0.0, 0.0) == 0.0                     # past the reference: so does it
    assert ramp.torque_Nm == 0.0


@pytest.mark.parametrize("why, args, after", [
    ("the joint moves", (2e-7, 0.0, 0.0, 3e-5), 0.0),
    ("the joint moves at the rest rate", (2e-7, 0.0, 0.0, -2e-5), 0.0),
    ("the error is inside the band", (0.5 * BAND, 0.0, 0.0, 0.0), 0.0),
    ("the error is on the band's edge", (-BAND, 0.0, 0.0, 0.0), 0.0),
    ("the reference moves", (2e-7, 1e-3, 0.0, 0.0), 0.0),
    ("the reference accelerates", (2e-7, 0.0, 1e-3, 0.0), 0.0),
    ("the error changed sign", (-2e-7, 0.0, 0.0, 0.0), 1.0),   # and starts toward the other side
])
def test_the_ramp_drops_to_nothing_when(why, args, after):
    ramp = _ramp()
    one_step_V = 5.0 * 0.06 * DT * VOLT_PER_NM
    for _ in range(50):
        ramp.step(2e-7, 0.0, 0.0, 0.0)
    assert ramp.torque_Nm < 0.0
    assert ramp.step(*args) == pytest.approx(after * one_step_V), why
    assert ramp.step(2e-7, 0.0, 0.0, 0.0) == pytest.approx(-one_step_V)   # starts over


def _pitch_ramp_V(data, periods):
    """The pitch voltage the ramp adds to the law of `data` after `periods` periods 0.04″ off a
    holding reference, the frame at rest (the law with the ramp less the law without)."""
    est = StateEstimate(np.zeros(3), np.zeros(3), np.zeros(3), np.array([0.0, 2e-7, 0.0]), np.zeros(3))
    on = build_control_law(data, "smc-cmac", decoupling=True, measure="inertial")
    data = copy.deepcopy(data)
    data["controllers"]["friction_compensation"]["breakaway"]["enabled"] = False
    off = build_control_law(data, "smc-cmac", decoupling=True, measure="inertial")
    refs = np.zeros((3, 3))
    for _ in range(periods):
        diff = on.step(refs, est) - off.step(refs, est)
    assert diff[0] == diff[2] == 0.0           # roll and azimuth on their references
    return diff[1]


def test_the_law_adds_the_ramp_of_the_models_breakaway_only_when_enabled():
    sim = load_profile("sim").data
    ramp_cfg = sim["controllers"]["friction_compensation"]["breakaway"]
    waited = round(ramp_cfg["wait_s"] / DT)
    breakaway_Nm = sim["plant"]["friction"]["pitch"]["F_m_Nm"]   # no model: the controllers' = plant's
    per_period_V = ramp_cfg["ramp_breakaways_per_s"] * breakaway_Nm * DT * VOLT_PER_NM
    assert _pitch_ramp_V(sim, waited) == 0.0                                   # still waiting
    assert _pitch_ramp_V(sim, waited + 20) == pytest.approx(-20 * per_period_V, rel=1e-9)
    wrong = load_profile("sim", ["model_error={friction: 2.0}"]).data   # the model's, not the plant's
    assert _pitch_ramp_V(wrong, waited + 20) == pytest.approx(-40 * per_period_V, rel=1e-9)
    assert load_profile("lab").data["controllers"]["friction_compensation"]["breakaway"]["enabled"] is False


@pytest.mark.parametrize("key, value, needle", [
    ("error_arcsec", "-1", "controllers.friction_compensation.breakaway.error_arcsec"),
    ("ramp_breakaways_per_s", "fast", "controllers.friction_compensation.breakaway.ramp_breakaways_per_s"),
    ("wait_s", "60", "controllers.friction_compensation.breakaway.wait_s: expected a number in [0, 10.0]"),
    ("dither", "1", "controllers.friction_compensation.breakaway.dither: unknown key"),
])
def test_a_bad_breakaway_setting_is_refused_naming_the_key(tmp_path, capsys, key, value, needle):
    args = ["run", "paper-sim", "--bare", "--quiet", "--out", str(tmp_path / "r"),
            "--set", f"controllers.friction_compensation.breakaway.{key}={value}"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
