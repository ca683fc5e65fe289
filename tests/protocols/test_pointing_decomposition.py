"""pointing-accuracy splits each settled step error into the controller's holding error (its estimate
less the reference 0) and the estimate's drift (the error less that), as a rig can
(docs/decisions/settled-error-floor.md). Checked against the plant's truth on bare
runs: the drift is truth − estimate, and it — not the holding error — is the settled error, also
with the gyro's noise off (a deterministic loss over the moves, not the gyro's random walk)."""

import numpy as np
import pytest

from arssp_hil import AXES
from arssp_hil.protocols import pointing
from arssp_hil.runtime.loop import ControlLoop
from arssp_hil.units import rad_to_arcsec
from conftest import run_cli as run

SHORT = ["pointing-accuracy", "--bare", "--set", "protocols.pointing-accuracy.beta_deg=[-2,2]"]
TRUTH_COMPONENT = {"pitch": 0, "roll": 1}  # the boresight's rotation about inertial X, Y
WINDOW_CYCLES = 400  # the profile's window_s 0.4 at 1 kHz
HOLD_TOLERANCE_ARCSEC = 0.015  # the estimate at the readings' 10 instants against its mean over the
# window's every cycle (it moves by ≈ 0.013″ σ within a window: gyro noise, the still-base corrections)
AC_TOLERANCE_ARCSEC = 0.025  # that, and the autocollimator's 0.02″ σ a reading over 10 readings


def _measurements(variant):
    return {m["name"]: m["value"] for m in variant["measurements"]}


def test_the_drift_is_the_plants_truth_less_the_estimate_and_the_holding_the_estimate(tmp_path, monkeypatch):
    seen = {}  # per cycle: the estimate (roll, pitch frames) and the true boresight (x, y), rad
    ends = []  # the cycle each step's window ended in (in-process lockstep: no extra cycles)
    step, measure_step = ControlLoop.step, pointing._measure_step

    def recording(loop, refs):
        step(loop, refs)
        seen[loop.cycle] = (*loop.last_estimate.inertial_angle_rad[:2], *loop.truth.boresight_error_rad())

    def measuring(loop, *args):
        result = measure_step(loop, *args)
        ends.append(loop.cycle)
        return result
    monkeypatch.setattr(ControlLoop, "step", recording)
    monkeypatch.setattr(pointing, "_measure_step", measuring)
    _, record = run(tmp_path, "split", *SHORT, "--decoupling", "on")
    assert record["exit_code"] == 0
    variant = record["variants"][0]
    assert len(variant["steps"]) == len(ends) == 4
    for s, end in zip(variant["steps"], ends):
        assert s["error_arcsec"] == pytest.approx(s["holding_arcsec"] + s["estimate_drift_arcsec"], abs=1e-9)
        window = np.array([seen[c] for c in range(end - WINDOW_CYCLES + 1, end + 1)])
        estimate = window[:, AXES.index(s["axis"])]  # the frame of the axis's name
        truth = window[:, 2 + TRUTH_COMPONENT[s["axis"]]]
        assert s["holding_arcsec"] == pytest.approx(rad_to_arcsec(estimate.mean()), abs=HOLD_TOLERANCE_ARCSEC), s
        assert s["estimate_drift_arcsec"] == pytest.approx(rad_to_arcsec((truth - estimate).mean()),
                                                           abs=AC_TOLERANCE_ARCSEC), s
    names = _measurements(variant)
    for axis in ("pitch", "roll"):
        assert {f"{axis}_holding_rms_arcsec", f"{axis}_estimate_drift_rms_arcsec"} <= names.keys()


def _steps(tmp_path, name, *args):
    out, record = run(tmp_path, name, *SHORT, "--decoupling", "compare", *args)
    assert record["exit_code"] == 0
    result = (out / "report.md").read_text().split("## Result", 1)[1].split("\n## ", 1)[0]
    for part in ("holding", "estimate_drift"):  # the off→on table says which part decoupling changed
        assert f"| roll_{part}_rms_arcsec |" in result, result
    off, on = record["variants"]
    return off["steps"], on["steps"]


@pytest.mark.slow
def test_the_gyros_random_walk_is_common_to_both_variants_and_the_controller_holds_its_estimate(tmp_path):
    """What decides the settled error, measured (docs/decisions/settled-error-floor.md): the settled error is the estimate's drift, and
    the gyro noise's share of it — the same seed's run less the noise-free one — is the same with
    decoupling and without (the same noise sequence, integrated over the same turntable moves), so it
    decides a single seed's comparison whatever the controller does; with the noise off the controller
    holds its estimate to hundredths of an arcsecond. Measured on this run (the continuous turntable
    twin, the inertial decoupler, gyro boards reporting each period's mean rate): pitch's share per
    step 0.05–0.20″, the same in both variants to 0.005″; roll's 0.04–0.05″, to 0.003″ (with boards
    sampling the rate at the SYNC: 0.002″ and 0.014″); holding, noise off, at most 0.002″ without
    decoupling and 0.007″ with it (0.053″ without the breakaway ramp: decoupled, the frame stops
    with the base, its joint sticks at the offset the move's last period leaves, and below the
    breakaway the SMC alone cannot move it: docs/control.md "Breakaway compensation")."""
    noisy = _steps(tmp_path, "noisy")
    exact = _steps(tmp_path, "exact", "--set", "sensors.gyro_noise_rad_s=0")
    share = [[n["estimate_drift_arcsec"] - e["estimate_drift_arcsec"] for n, e in zip(*pair)]
             for pair in zip(noisy, exact)]  # per variant (off, on), per step
    for k, s in enumerate(noisy[0]):
        tolerance = 0.015  # measured ≤ 0.005″ on both axes (docstring); the share itself is 0.04–0.20″
        assert share[1][k] == pytest.approx(share[0][k], abs=tolerance), (s["axis"], s["beta_deg"], share)
    assert max(abs(x) for x in share[0]) > 0.1  # the noise's share is not nothing
    for steps, bound in zip(exact, (0.01, 0.02)):   # off, on: measured ≤ 0.002″ and ≤ 0.007″
        assert all(abs(s["holding_arcsec"]) < bound for s in steps), steps
