"""Each supervisor trip on the virtual bench (full stack): exit 3, one clear message, the motors
disabled (the safe state), every recorded cycle on disk; and the faults the bench rides through."""

import json
import signal
import subprocess
import sys
import time

import pytest

from arssp_hil.cli import main
from arssp_hil.control.law import ControlLaw

PAPER = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "on"]


def run(tmp_path, *args):
    out = tmp_path / "run"
    code = main(["run", *args, "--quiet", "--out", str(out)])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"]
    return out, record


def assert_stopped_with_data(out, record, words):
    assert record["exit_code"] == 3 and not record["passed"] and record["finished"]
    message = record["faults"][0]["message"]
    assert all(w in message for w in words), message
    fault_t_s = record["faults"][0]["t_s"]  # the cycle it stopped in: the one after the last recorded
    assert fault_t_s is not None and 0 < fault_t_s <= (record["variants"][-1]["loop"]["cycles"] + 1) * 1e-3 + 1e-9
    variant = record["variants"][-1]
    rows = (out / variant["data"]).read_text().splitlines()[1:]
    assert len(rows) == variant["cycles_recorded"] == variant["loop"]["cycles"] > 0
    return variant


@pytest.mark.slow
def test_emcy_mid_run_disables_every_amplifier(tmp_path):
    out, record = run(tmp_path, *PAPER, "--fault", "amplifier-fault:at_s=0.5,axis=pitch,kind=overcurrent")
    variant = assert_stopped_with_data(out, record, ["node 2", "pitch", "EMCY 0x2310", "overcurrent"])
    assert record["faults"][0]["kind"] == "OvercurrentFault"
    states = variant["amplifier_end_states"]
    assert states["roll"] == states["azimuth"] == "SWITCH ON DISABLED"
    assert states["pitch"] in ("FAULT REACTION ACTIVE", "FAULT")
    assert 499 <= variant["cycles_recorded"] <= 502


@pytest.mark.slow
def test_missing_board_frames_trip_after_a_few_cycles(tmp_path):
    out, record = run(tmp_path, *PAPER, "--fault", "board-mute:at_s=0.5,axis=roll")
    variant = assert_stopped_with_data(out, record, ["sensor frames missing", "board:roll"])
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}
    assert variant["can_counters"]["missed_cycles"] >= 5


@pytest.mark.slow
def test_silent_amplifier_trips_on_missing_tpdos(tmp_path):
    out, record = run(tmp_path, *PAPER, "--fault", "amplifier-mute:at_s=0.3,axis=azimuth")
    variant = assert_stopped_with_data(out, record, ["amplifier:azimuth"])
    # the others are disabled; the dead one cannot be, and the record says so
    assert variant["amplifier_end_states"]["roll"] == variant["amplifier_end_states"]["pitch"] == "SWITCH ON DISABLED"
    assert any("node 3" in e for e in variant["stop_errors"])
    assert variant["motors_stopped"] == ("motors stopped: roll, pitch; azimuth did NOT confirm "
                                         "(node 3: no SDO answer within 0.5 s)")


@pytest.mark.slow
def test_axis_limit_trips_through_the_stack(tmp_path):
    out, record = run(tmp_path, *PAPER, "--set", "axes.pitch.limits_deg=[-0.5, 0.5]")
    variant = assert_stopped_with_data(out, record, ["pitch axis at", "outside its limits"])
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}


@pytest.mark.slow
def test_voltage_command_beyond_the_limit_trips(tmp_path, monkeypatch):
    """The law clips to the limits, so only a faulty law gets here: the supervisor is the second line."""
    real_step = ControlLaw.step

    def runaway(self, refs, est):
        u = real_step(self, refs, est)
        if refs[1, 0] > 0:  # once the pitch step has started
            u[1] = 60.0
        return u
    monkeypatch.setattr(ControlLaw, "step", runaway)
    out, record = run(tmp_path, *PAPER)
    variant = assert_stopped_with_data(out, record, ["pitch voltage command 60.000 V exceeds its limit ±24.0 V"])
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}


@pytest.mark.slow
def test_interlock_opening_mid_run_stops_the_bench(tmp_path):
    out, record = run(tmp_path, "pointing-accuracy", "--set", "protocols.pointing-accuracy.beta_deg=[-2, 2]",
                      "--fault", "interlock-open:at_s=1.0")
    variant = assert_stopped_with_data(out, record, ["turntable interlock opened"])
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}
    assert variant["turntable_end_state"] == {"interlock": "open", "modes": {"roll": "OFF", "pitch": "OFF"}}
    lines = (out / variant["autocollimator_data"]).read_text().splitlines()
    assert len(lines) - 1 == variant["autocollimator_samples_recorded"] >= 20  # 25 Hz for ≥ 1 s


@pytest.mark.slow
def test_counter_jump_is_ridden_through_and_counted(tmp_path):
    out, record = run(tmp_path, *PAPER, "--fault", "counter-jump:at_s=0.5,axis=pitch")
    assert record["exit_code"] == 0 and record["faults"] == []
    variant = record["variants"][0]
    assert variant["can_counters"]["counter_jumps"] >= 1
    assert variant["cycles_recorded"] == 2000
    assert any("counter-jump" in note and "ride-through" in note for note in record["notes"])


@pytest.mark.slow
def test_autocollimator_signal_loss_degrades_without_averaging_invalid_readings(tmp_path):
    # β −2° is measured from about 0.9 s (move ≈ 0.3 s, settle 0.6 s): lose the beam across its window
    out, record = run(tmp_path, "pointing-accuracy", "--set", "protocols.pointing-accuracy.beta_deg=[-2]",
                      "--set", "protocols.pointing-accuracy.axes=[pitch]",
                      "--fault", "autocollimator-signal-loss:at_s=0.8,duration_s=0.3")
    assert record["faults"] == [] and record["exit_code"] in (0, 1)
    (step,) = record["variants"][0]["steps"]
    assert step["invalid_samples"] > 0 and step["samples"] + step["invalid_samples"] == 10
    rows = (out / record["variants"][0]["autocollimator_data"]).read_text().splitlines()[1:]
    assert sum(1 for r in rows if r.split(",")[5] == "0") >= step["invalid_samples"]  # recorded, flagged
    assert any("autocollimator-signal-loss" in note and "degrade" in note for note in record["notes"])


@pytest.mark.parametrize("bad, words", [
    ("nope", "unknown fault 'nope'"),
    ("board-mute:axis=yaw", "fault board-mute: axis: unknown axis 'yaw'"),
    ("board-mute:at_s=soon", "fault board-mute: at_s: expected a number"),
    ("board-mute:speed=3", "fault board-mute: unknown parameter 'speed'"),
    ("interlock-open", "needs the virtual turntable twin"),
])
def test_bad_fault_options_exit_2(tmp_path, capsys, bad, words):
    assert main(["run", "paper-sim", "--quiet", "--fault", bad, "--out", str(tmp_path / "r")]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.slow
def test_signal_through_the_stack_leaves_the_amplifiers_disabled(tmp_path, sig):
    out = tmp_path / "run"
    # realtime pacing with a roomy frame deadline: this test is about the stop, not about jitter
    proc = subprocess.Popen([sys.executable, "-m", "arssp_hil", "run", *PAPER, "--quiet", "--pacing", "realtime",
                             "--set", "protocols.paper-sim.duration_s=60",
                             "--set", "devices.sensor_boards.frame_deadline_ms=200", "--out", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    csv = out / "data" / "smc-cmac-decoupling-on.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (csv.exists() and len(csv.read_text().splitlines()) > 300):
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err
    assert sig.name in err and "Traceback" not in err
    record = json.loads((out / "record.json").read_text())
    variant = assert_stopped_with_data(out, record, [sig.name])
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}
    assert variant["cycles_recorded"] >= 300  # the wait saw 300 rows on disk; the stop may come at the next cycle


def test_an_operator_stop_is_named_as_such_not_as_a_hazard():
    from arssp_hil.errors import OperatorStop, SafetyTrip
    from arssp_hil.profile import load_profile
    from arssp_hil.runtime.supervisor import Supervisor

    supervisor = Supervisor(load_profile("sim").data)
    supervisor.check_sample(0.1, [0.0, 0.0, 0.0], [])
    supervisor.request_stop("SIGINT received (operator stop)")
    with pytest.raises(OperatorStop, match="SIGINT received") as stop:
        supervisor.check_sample(0.2, [0.0, 0.0, 0.0], [])
    assert str(stop.value) == "SIGINT received (operator stop) at t = 0.200 s"  # said once: `stopped: …`
    assert isinstance(stop.value, SafetyTrip)  # still a safe stop, exit 3
    with pytest.raises(SafetyTrip) as trip:    # a hazard keeps its own name
        Supervisor(load_profile("sim").data).check_sample(0.2, [1.0, 0.0, 0.0], [])
    assert type(trip.value) is SafetyTrip


def test_a_voltage_limit_too_low_to_free_an_axis_is_not_called_a_jam(tmp_path, capsys):
    """sim's pitch needs 0.083 V to break free in the model: at a 0.1 V limit the run says so up front
    and ends with what the data show, never "stuck encoder or jammed axis"."""
    out = tmp_path / "run"
    main(["run", "paper-sim", "--bare", "--quiet", "--controller", "smc", "--decoupling", "on",
          "--set", "axes.pitch.voltage_limit_V=0.1", "--out", str(out)])
    err = capsys.readouterr().err
    assert "warning: axes.pitch.voltage_limit_V 0.1 V is below 0.167 V" in err
    assert "stuck-axis check is off for it" in err
    record = json.loads((out / "record.json").read_text())
    assert not any("stuck encoder" in f["message"] for f in record["faults"])


def test_the_stuck_axis_check_needs_a_voltage_that_breaks_the_joint_free():
    """A low limit (above twice the model's breakaway voltage, 0.083 V on sim's pitch) held without
    motion is friction at work, not a jammed axis; held at twice the breakaway voltage it is."""
    from arssp_hil.errors import SafetyTrip
    from arssp_hil.profile import load_profile
    from arssp_hil.runtime.supervisor import Supervisor, breakaway_voltages_V

    data = load_profile("sim", ["axes.pitch.voltage_limit_V=0.2"]).data
    breakaway_V = breakaway_voltages_V(data)[1]
    assert abs(breakaway_V - 2.0 * 0.06 / (12.0 * 0.12)) < 1e-12
    supervisor = Supervisor(data)
    for k in range(2 * Supervisor.STUCK_CYCLES):  # half the limit, below twice the breakaway voltage
        supervisor.check_motion(k * 1e-3, [0.0, 0.0, 0.0], [0.0, 0.1, 0.0])
    with pytest.raises(SafetyTrip, match="pitch axis: stuck encoder or jammed axis"):
        for k in range(Supervisor.STUCK_CYCLES):
            supervisor.check_motion(k * 1e-3, [0.0, 0.0, 0.0], [0.0, 2.0 * breakaway_V, 0.0])
