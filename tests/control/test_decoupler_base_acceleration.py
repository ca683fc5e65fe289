"""Pointing's decoupler must not carry the frames along with the base (docs/control.md "The inertial decoupler"). The paper's decoupler is joint-space: its bias torque
h(θ, θ', ω_b, ω_b') holds the base acceleration's share, the torque that would carry a frame along
with the base, which a frame held still in inertial space does not need — on the continuous turntable
twin it raised pointing's dynamic residual. The inertial decoupler takes off each frame's carried
acceleration (M_ii c_i). Pinned as measured, friction and gyro noise off: decoupling now lowers the
residual while the base turns, and with the carried accelerations taken as 0 (the paper's decoupler
again, a counter-experiment, not the code) it raises it. And what decoupling still does to the
noise-free settled error, with the plant's friction on, is its back-EMF share's: without it the
inertial decoupler's torque is below the RPDO's millivolt and the run is the one without decoupling;
the estimate's drift it added was the gyro boards' sampling at the SYNC (gone with boards that report
the period's mean rate); the decoupled frame's stop in stiction is what the breakaway ramp frees."""

import pytest

from arssp_hil.model.dynamics import GimbalDynamics
from conftest import run_cli as run

QUIET_BENCH = ["pointing-accuracy", "--bare", "--decoupling", "compare",
               "--set", "protocols.pointing-accuracy.beta_deg=[-2,2]",
               "--set", "sensors.gyro_noise_rad_s=0", "--set", "plant.friction_enabled=false"]


FRICTION_BENCH = ["pointing-accuracy", "--bare", "--decoupling", "compare",
                  "--set", "protocols.pointing-accuracy.beta_deg=[-2,-1,0,1,2]",
                  "--set", "sensors.gyro_noise_rad_s=0"]


def _off_on(tmp_path, name, *args):
    _, record = run(tmp_path, name, *args)
    return [{m["name"]: m["value"] for m in v["measurements"]} for v in record["variants"]]


def _dynamic_rms(tmp_path, name):
    off, on = _off_on(tmp_path, name, *QUIET_BENCH)
    return {axis: (off[f"{axis}_pointing_dynamic_rms_arcsec"], on[f"{axis}_pointing_dynamic_rms_arcsec"])
            for axis in ("pitch", "roll")}


@pytest.mark.slow
def test_the_inertial_decoupler_lowers_the_dynamic_residual_and_the_joint_space_one_raises_it(
        tmp_path, monkeypatch):
    as_built = _dynamic_rms(tmp_path, "inertial")
    carried = GimbalDynamics.bias_mass_rows_carried
    monkeypatch.setattr(GimbalDynamics, "bias_mass_rows_carried",   # only the decoupler calls it
                        lambda self, *state: carried(self, *state)[:2] + ((0.0, 0.0, 0.0),))
    joint_space = _dynamic_rms(tmp_path, "joint-space")
    print(as_built, joint_space)
    for axis in ("pitch", "roll"):
        off, on = as_built[axis]
        assert on < 0.4 * off, (axis, as_built)          # measured: pitch 1.45 → 0.26″, roll 1.10 → 0.26″
        assert joint_space[axis][0] == off                # decoupling off: the decoupler does not act
        assert joint_space[axis][1] > 1.3 * off, (axis, joint_space)   # measured: 2.44″, 2.91″


def _measures(run, axis):
    keys = ("estimate_drift", "holding", "pointing", "pointing_dynamic")
    return {k: run[f"{axis}_{k}_rms_arcsec"] for k in keys}


@pytest.mark.slow
def test_a_sampling_gyro_board_makes_decoupling_add_drift(tmp_path):
    """Why the boards report the mean rate (docs/decisions/gyro-mean-rate.md): with the
    plant's friction on and the noise off, a board that samples the rate at the SYNC makes
    decoupling raise the estimate's drift over the moves — the decoupled frame's joint sticks within
    the move's last period while the base still turns, a motion between two samples the trapezoid
    misses; a board that reports the period's mean rate (the built-in profiles') sees it, and the
    drift is the same with decoupling as without while decoupling still cuts the residual during
    the moves. And with the back-EMF share off (the SMC's nominal model then keeps its back-EMF) every
    pointing measurement is the run without decoupling."""
    off, on = _off_on(tmp_path, "mean", *FRICTION_BENCH)
    for axis in ("pitch", "roll"):
        a, b = _measures(off, axis), _measures(on, axis)
        assert b["estimate_drift"] < a["estimate_drift"] + 0.006, (axis, a, b)   # 0.010 → 0.013″, 0.006 → 0.006″
        assert b["pointing_dynamic"] < 0.2 * a["pointing_dynamic"], (axis, a, b)  # 1.34 → 0.10″, 1.06 → 0.09″
    off, on = _off_on(tmp_path, "sample", *FRICTION_BENCH, "--set", "sensors.gyro_output=sample")
    for axis in ("pitch", "roll"):
        a, b = _measures(off, axis), _measures(on, axis)
        assert b["estimate_drift"] > 1.5 * a["estimate_drift"], (axis, a, b)      # 0.019 → 0.045″, 0.010 → 0.045″
    off, on = _off_on(tmp_path, "without-back-emf", *FRICTION_BENCH,
                      "--set", "controllers.decoupler.back_emf=false")
    for name, value in off.items():
        if name.endswith("_arcsec") and name.startswith(("pitch", "roll")):
            assert on[name] == pytest.approx(value, abs=1e-3), name         # measured: equal


@pytest.mark.slow
def test_the_decoupled_frames_stop_in_stiction_is_freed_by_the_breakaway_ramp(tmp_path):
    """What kept decoupling from lowering sim's noise-free settled error: the decoupled frame stops
    with the base, and its joint sticks at the offset the move's last period leaves (a few
    hundredths of an arcsecond), where the SMC's torque is far below the breakaway — without the
    breakaway ramp the holding error rises; without decoupling the frame arrives late, still
    sliding, and slides in. With the ramp (the built-in profiles') both variants hold their estimate
    to the ramp's band and an encoder count (docs/control.md "Breakaway compensation"). With the
    plant's friction off (and so the ramp, which assumes it) decoupling lowers the settled error on
    both axes."""
    off, on = _off_on(tmp_path, "stuck", *FRICTION_BENCH,
                      "--set", "controllers.friction_compensation.breakaway.enabled=false")
    for axis in ("pitch", "roll"):
        a, b = _measures(off, axis), _measures(on, axis)
        assert b["holding"] > 3.0 * a["holding"], (axis, a, b)       # 0.0030 → 0.0117″, 0.0018 → 0.0243″
    off, on = _off_on(tmp_path, "freed", *FRICTION_BENCH)
    for axis in ("pitch", "roll"):
        a, b = _measures(off, axis), _measures(on, axis)
        assert max(a["holding"], b["holding"]) < 0.004, (axis, a, b)  # 0.0020 → 0.0024″, 0.0023 → 0.0021″
    off, on = _off_on(tmp_path, "frictionless", *FRICTION_BENCH,
                      "--set", "plant.friction_enabled=false",
                      "--set", "controllers.friction_compensation.breakaway.enabled=false")
    for axis in ("pitch", "roll"):
        a, b = _measures(off, axis), _measures(on, axis)
        assert b["pointing"] < a["pointing"], (axis, a, b)           # 0.0116 → 0.0099″, 0.0082 → 0.0065″
        assert b["holding"] <= a["holding"] + 0.001, (axis, a, b)     # 0.0026 → 0.0022″, 0.0026 → 0.0004″
