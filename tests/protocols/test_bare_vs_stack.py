"""`--bare` is the same bench as the full virtual stack (docs/decisions/bare-equals-stack.md): the bare model reads its sensors through the CAN rig's own board model (noise,
bias, DBC quantization), applies the RPDO's mV and reports the TPDO's mA, with the stack's timing, so
every protocol measures the same. Stated tolerance: each measurement within 1e-6 relative (plus a
floor of 1e-9 of its unit) — in voltage mode they come out identical; paper-sim's prescribed axes
differ by the CSP targets' µrad rounding, which moves no measurement. And a gyro bias step no longer
drifts the boresight, on either backend."""

import pytest

from arssp_hil.runtime.recorder import read_cycles
from conftest import run_cli as run

SHORT = {
    "pointing-accuracy": ["--decoupling", "compare", "--set", "protocols.pointing-accuracy.beta_deg=[-2,2]"],
    "tracking": ["--decoupling", "compare", "--set", "protocols.tracking.segment_s=1.0",
                 "--set", "protocols.tracking.axes=[pitch]"],
    "paper-sim": ["--controller", "smc-cmac", "--decoupling", "compare",
                  "--set", "protocols.paper-sim.duration_s=0.8",
                  "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.8]"],
    "identify": ["--set", "protocols.identify.axes=[pitch]", "--set", "protocols.identify.coupled_s=0",
                 "--set", "protocols.identify.multisine_s=1.5", "--set", "protocols.identify.validation_s=0.5"],
}


def _measurements(record):
    return {(v["slug"], m["name"]): m["value"] for v in record["variants"] for m in v["measurements"]}


@pytest.mark.slow
@pytest.mark.parametrize("protocol", sorted(SHORT))
def test_every_protocol_measures_the_same_on_bare_and_the_full_stack(tmp_path, protocol):
    _, stack = run(tmp_path, "stack", protocol, *SHORT[protocol])
    _, bare = run(tmp_path, "bare", protocol, *SHORT[protocol], "--bare")
    assert (stack["variants"][0]["backend"], bare["variants"][0]["backend"]) == ("virtual", "bare")
    a, b = _measurements(stack), _measurements(bare)
    assert a.keys() == b.keys() and a
    for key, value in a.items():
        assert b[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key


DRIFT = ["pointing-accuracy", "--decoupling", "on", "--set", "protocols.pointing-accuracy.axes=[pitch]",
         "--set", "protocols.pointing-accuracy.beta_deg=[-2,-1,1,2]",
         "--fault", "gyro-bias-step:at_s=0.3,axis=pitch,bias_rad_s=1e-3"]


@pytest.mark.slow
def test_a_gyro_bias_step_no_longer_drifts_the_boresight_on_bare_or_in_process(tmp_path):
    """1e-3 rad/s of bias on the pitch gyro, from 0.3 s: uncorrected it drifts the boresight 206″/s
    (measured before the still-base correction: steps −157″, −396″, −652″, −900″). The estimator
    learns the bias while the turntable reports the base still, so every step stays within the
    1″ of a fault-free run and the last is not worse than the first by more than 1″."""
    for args in ([], ["--bare"]):
        out, record = run(tmp_path, "drift" + "".join(args), *DRIFT, *args)
        assert record["exit_code"] == 0, record["faults"]
        variant = record["variants"][0]
        assert [f["name"] for f in variant["faults_injected"]] == ["gyro-bias-step"]
        errors = [s["error_arcsec"] for s in variant["steps"]]
        assert len(errors) == 4 and all(abs(e) < 1.0 for e in errors), errors
        assert abs(errors[-1]) - abs(errors[0]) < 1.0, errors
        cycles = read_cycles(out / variant["data"])
        assert abs(cycles["boresight_x_rad"][-1]) < 1e-4  # the camera is still near its start at the end
