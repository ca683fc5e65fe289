"""End to end through the CLI on the `sim` profile's full virtual stack (virtual CAN + pty serial)."""

import can
import numpy as np
import pytest

from arssp_hil.runtime.recorder import read_cycles
from conftest import run_cli as run


@pytest.mark.slow
def test_paper_sim_full_stack_agrees_with_bare_model(tmp_path):
    """Same timing (u of cycle k applied at SYNC k+1 in both), and the bare model reads its sensors
    through the rig's own board model (noise stream, DBC quantization) and rounds voltages to the
    RPDO's mV: the controlled pitch axis is identical cycle for cycle; the prescribed roll and
    azimuth differ only by the CSP targets' µrad rounding on the stack. (Pitch's gyro is its mean
    over the period, summed from 16 stage rates that feel the prescribed axes through the coupling:
    in a sample that rounds to the DBC's 1e-6 rad/s at a half step, last-bit differences there may
    flip it — measured once in 2000 samples.)"""
    args = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "on"]
    stack_dir, stack = run(tmp_path, "stack", *args)
    bare_dir, bare = run(tmp_path, "bare", *args, "--bare")
    assert stack["backend"] == "virtual" and bare["backend"] == "bare"
    a = read_cycles(stack_dir / stack["variants"][0]["data"])
    b = read_cycles(bare_dir / bare["variants"][0]["data"])
    assert len(a["t_s"]) == len(b["t_s"]) == 2000
    assert np.array_equal(a["theta_pitch_rad"], b["theta_pitch_rad"])
    flips = np.abs(a["gyro_pitch_rad_s"] - b["gyro_pitch_rad_s"])
    assert flips.max() <= 1.000001e-6 and np.count_nonzero(flips) <= 5, np.count_nonzero(flips)
    for axis in ("roll", "azimuth"):
        assert np.max(np.abs(a[f"theta_{axis}_rad"] - b[f"theta_{axis}_rad"])) <= 1e-6
    for m_stack, m_bare in zip(stack["measurements"], bare["measurements"]):
        assert m_stack["name"] == m_bare["name"]
    # every frame of the run is in the CAN log: per cycle 2 SYNC + 3 RPDO + 3 TPDO + 3 board frames
    log = stack_dir / stack["variants"][0]["can_log"]
    frames = list(can.LogReader(str(log)))
    assert len(frames) >= 2000 * 11
    assert sum(1 for f in frames if f.arbitration_id == 0x80) == 2 * 2000


@pytest.mark.slow
def test_paper_sim_compare_through_the_stack(tmp_path):
    out, record = run(tmp_path, "cmp", "paper-sim", "--controller", "cmac-pid", "--decoupling", "compare")
    assert record["decoupling"] == "compare" and record["faults"] == []
    assert [(v["controller"], v["decoupling"], v["counts"]) for v in record["variants"]] == [
        ("cmac-pid", False, False), ("cmac-pid", True, True)]
    # the verdict counts the "after" variant only; the baseline is recorded with its limits
    assert {m["variant"] for m in record["measurements"]} == {"cmac-pid-decoupling-on"}
    assert all(len(v["measurements"]) == 4 for v in record["variants"])


@pytest.mark.slow
def test_paper_sim_full_stack_is_repeatable(tmp_path):
    args = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "on", "--seed", "3"]
    first_dir, first = run(tmp_path, "a", *args)
    second_dir, second = run(tmp_path, "b", *args)
    a = (first_dir / first["variants"][0]["data"]).read_bytes()
    assert a == (second_dir / second["variants"][0]["data"]).read_bytes()


@pytest.mark.slow
def test_pointing_accuracy_compare_through_the_stack(tmp_path):
    out, record = run(tmp_path, "pt", "pointing-accuracy", "--decoupling", "compare",
                      "--set", "protocols.pointing-accuracy.beta_deg=[-3, 3]")
    assert record["faults"] == [] and record["exit_code"] in (0, 1)
    assert [v["decoupling"] for v in record["variants"]] == [False, True]
    for variant in record["variants"]:
        steps = variant["steps"]
        assert [(s["axis"], s["beta_deg"]) for s in steps] == [("pitch", -3.0), ("pitch", 3.0),
                                                               ("roll", -3.0), ("roll", 3.0)]
        assert all(s["samples"] == 10 for s in steps)  # 0.4 s window at 25 Hz, every sample valid
        names = {m["name"] for m in variant["measurements"]}
        assert names == {f"{axis}_{kind}_arcsec" for axis in ("pitch", "roll")
                         for kind in ("pointing_rms", "pointing_peak", "pointing_dynamic_rms", "pointing_dynamic_peak",
                                      "holding_rms", "estimate_drift_rms")}
        # the platform compensated β = ±3° (10 800″) down to a residual of a few arcseconds
        assert all(abs(s["error_arcsec"]) < 20 for s in steps)
        c = read_cycles(out / variant["data"])
        assert np.max(np.abs(c["base_pitch_rad"])) > np.radians(2.9)
    off, on = ({m["name"]: m["value"] for m in v["measurements"]} for v in record["variants"])
    print({name: (off[name], on[name]) for name in off})
    # while the base turns at 20°/s the platform holds the boresight to a few arcseconds (measured
    # 0.3–1.7″ RMS, peaks 0.8–4.3″, both variants) — the turntable twin moves continuously, so the
    # estimate tracks the truth through a move; on the old stepwise twin it swung ±36″ (rate · dt/2)
    # with every move (6–10″ RMS). Pointing's decoupler is the inertial one, so decoupling lowers it
    # (1.68 → 0.30″ pitch, 1.45 → 0.48″ roll here; peaks 4.3 → 0.8″, 3.8 → 1.0″); the paper's
    # joint-space decoupler raised it (1.7 → 2.6″, 1.4 → 2.6″; docs/control.md "The inertial decoupler").
    for variant in (off, on):
        for axis in ("pitch", "roll"):
            assert variant[f"{axis}_pointing_dynamic_rms_arcsec"] < 4.0
            assert variant[f"{axis}_pointing_dynamic_peak_arcsec"] < 15.0
    for axis in ("pitch", "roll"):
        assert on[f"{axis}_pointing_dynamic_rms_arcsec"] < 0.5 * off[f"{axis}_pointing_dynamic_rms_arcsec"]
    assert (out / "report.html").is_file() and (out / "junit.xml").is_file()


@pytest.mark.slow
def test_tracking_compare_through_the_stack(tmp_path):
    out, record = run(tmp_path, "tr", "tracking", "--decoupling", "compare",
                      "--set", "protocols.tracking.segment_s=1.0")
    assert record["faults"] == []
    names = {m["name"] for m in record["measurements"]}
    for axis in ("pitch", "roll"):
        assert {f"{axis}_tracking_rms_deg", f"{axis}_overshoot_pct", f"{axis}_settling_time_s",
                f"{axis}_steady_state_error_deg", f"{axis}_tracking_peak_deg", f"{axis}_coupling_rms_deg"} <= names
    off, on = ({m["name"]: m["value"] for m in v["measurements"]} for v in record["variants"])
    print({name: (off[name], on[name]) for name in off})
    for axis in ("pitch", "roll"):  # the coupling-induced error (hold while the base is excited)
        assert on[f"{axis}_coupling_rms_deg"] < 0.5 * off[f"{axis}_coupling_rms_deg"]
    c = read_cycles(out / record["variants"][1]["data"])
    assert len(c["t_s"]) == 3000
    assert np.max(np.abs(c["base_roll_rad"])) > np.radians(1.5)  # the turntable excited the base
    err = np.degrees(np.abs(c["theta_pitch_rad"] - c["ref_pitch_rad"]))[c["t_s"] > 1.0]
    assert err.max() < 0.3


@pytest.mark.slow
def test_paper_sim_in_cyclic_synchronous_torque_matches_voltage_mode(tmp_path):
    """Off-the-shelf drives take torque (CST): the bench turns the law's voltage into the torque the
    motor model gives at the measured rate, so the run reproduces voltage mode but for the drive's
    ‰ torque steps and its rated-torque clip (counted) during the pitch step."""
    args = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "on", "--set", "protocols.paper-sim.duration_s=0.6",
            "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]
    v_dir, volt = run(tmp_path, "voltage", *args)
    t_dir, cst = run(tmp_path, "cst", *args, "--set", "devices.amplifiers.mode=cst")
    assert cst["exit_code"] == volt["exit_code"] == 0
    assert cst["variants"][0]["amplifier_modes"] == {"roll": "csp", "pitch": "cst", "azimuth": "csp"}
    assert volt["variants"][0]["amplifier_modes"] == {"roll": "csp", "pitch": "voltage", "azimuth": "csp"}
    assert cst["variants"][0]["can_counters"]["torque_clips"] > 0
    a = read_cycles(v_dir / volt["variants"][0]["data"])
    b = read_cycles(t_dir / cst["variants"][0]["data"])
    assert np.max(np.abs(a["theta_pitch_rad"] - b["theta_pitch_rad"])) < np.radians(0.05)
    assert np.max(np.abs(a["theta_roll_rad"] - b["theta_roll_rad"])) < 1e-6  # CSP either way
    for mv, mc in zip(volt["measurements"], cst["measurements"], strict=True):
        assert mc["value"] == pytest.approx(mv["value"], rel=0.05, abs=0.002), mv["name"]
