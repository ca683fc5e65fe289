"""Pointing's decoupler must not carry the frames along with the base (issue #16 part 3,
docs/control.md "The inertial decoupler"). The paper's decoupler is joint-space: its bias torque
h(θ, θ', ω_b, ω_b') holds the base acceleration's share, the torque that would carry a frame along
with the base, which a frame held still in inertial space does not need — on the continuous turntable
twin it raised pointing's dynamic residual. The inertial decoupler takes off each frame's carried
acceleration (M_ii c_i). Pinned as measured, friction and gyro noise off: decoupling now lowers the
residual while the base turns, and with the carried accelerations taken as 0 (the paper's decoupler
again, a counter-experiment, not the code) it raises it. And what decoupling still does to the
noise-free settled error, with the plant's friction on, is its back-EMF share's: without it the
inertial decoupler's torque is below the RPDO's millivolt and the run is the one without decoupling;
and it is the 1 kHz control period's: at 0.5 ms the decoupled drift is the undecoupled one."""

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
        assert joint_space[axis][1] > 1.3 * off, (axis, joint_space)   # measured: 2.44″, 2.91″ (as before #16 part 3)


@pytest.mark.slow
def test_with_friction_what_decoupling_does_to_pointing_is_its_back_emf_share(tmp_path):
    """The settled error part 3 asks about (docs/control.md "The inertial decoupler"): with the
    plant's friction on and the noise off, decoupling raises the estimate's drift over the moves
    while it cuts the residual during them; with the back-EMF share off (the SMC's nominal model
    then keeps its back-EMF) every pointing measurement is the run without decoupling."""
    off, on = _off_on(tmp_path, "as-built", *FRICTION_BENCH)
    for axis in ("pitch", "roll"):
        drift, dynamic = f"{axis}_estimate_drift_rms_arcsec", f"{axis}_pointing_dynamic_rms_arcsec"
        assert on[drift] > 1.5 * off[drift], (axis, off[drift], on[drift])  # 0.029 → 0.060″, 0.010 → 0.044″
        assert on[dynamic] < 0.2 * off[dynamic], (axis, off[dynamic], on[dynamic])  # 1.34 → 0.15″, 1.07 → 0.08″
    off, on = _off_on(tmp_path, "without-back-emf", *FRICTION_BENCH,
                      "--set", "controllers.decoupler.back_emf=false")
    for name, value in off.items():
        if name.endswith("_arcsec") and name.startswith(("pitch", "roll")):
            assert on[name] == pytest.approx(value, abs=1e-3), name         # measured: equal


@pytest.mark.slow
def test_the_decoupled_drift_over_the_moves_is_the_control_periods(tmp_path):
    """At a 0.5 ms control period the drift decoupling adds at 1 kHz (+0.031″ pitch, +0.034″ roll,
    the test above) is gone: the frame's motion between the 1 kHz samples, which the gyros' trapezoid
    integral does not see (docs/control.md "The inertial decoupler"). (The still tolerance must be
    below the angle the slowest rate covers in the shorter poll; 0.4″ changes nothing at 1 kHz.)"""
    off, on = _off_on(tmp_path, "half-period", *FRICTION_BENCH, "--set", "sample_time_s=0.0005",
                      "--set", "devices.turntable.still_tolerance_arcsec=0.4")
    for axis in ("pitch", "roll"):
        drift = f"{axis}_estimate_drift_rms_arcsec"
        assert on[drift] < off[drift] + 0.008, (axis, off[drift], on[drift])  # 0.013 → 0.011″, 0.009 → 0.012″
