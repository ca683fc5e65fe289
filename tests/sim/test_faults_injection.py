"""Each injectable fault through the CLI on the virtual bench (lockstep): the documented reaction
(docs/faults.md), the amplifiers' end state, and every recorded cycle on disk."""

import json

import numpy as np
import pytest

from arssp_hil.cli import main
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.sim.can_faults import LinkFaults, Window

PAPER = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "on"]
POINTING = ["pointing-accuracy", "--set", "protocols.pointing-accuracy.beta_deg=[-2]",
            "--set", "protocols.pointing-accuracy.axes=[pitch]"]
ALL_DISABLED = {"roll": "SWITCH ON DISABLED", "pitch": "SWITCH ON DISABLED", "azimuth": "SWITCH ON DISABLED"}
ALL_QUICK_STOPPED = {"roll": "QUICK STOP ACTIVE", "pitch": "QUICK STOP ACTIVE", "azimuth": "QUICK STOP ACTIVE"}
TABLE_SAFE = {"interlock": "open", "modes": {"roll": "OFF", "pitch": "OFF"}}


def run(tmp_path, protocol, *faults, expect, end_states=ALL_DISABLED):
    out = tmp_path / "run"
    args = ["run", *protocol, "--quiet", "--out", str(out)]
    for fault in faults:
        args += ["--fault", fault]
    code = main(args)
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"] == expect, record["faults"]
    variant = record["variants"][-1]
    cycles = read_cycles(out / variant["data"])
    assert len(cycles["t_s"]) == variant["cycles_recorded"] == variant["loop"]["cycles"] > 0
    assert np.allclose(np.diff(cycles["t_s"]), 1e-3)  # no recording gap
    assert variant["amplifier_end_states"] == end_states
    return record, variant, cycles


def stopped_by(record, *words):
    message = record["faults"][0]["message"]
    assert all(w in message for w in words), message


def effects(variant):
    (fault,) = variant["faults_injected"]
    return fault["effects"]


@pytest.mark.slow
def test_isolated_sensor_frame_losses_are_held_counted_and_explained(tmp_path):
    record, variant, cycles = run(tmp_path, PAPER, "can-frame-loss:at_s=0.5,rate=0.02,duration_s=0.1", expect=0)
    dropped = effects(variant)["frames_dropped"]
    can = variant["can_counters"]
    assert dropped > 0 and can["missed_frames"] == dropped == cycles["missing_frames"].sum()
    assert can["counter_jumps"] == dropped  # the frame after each lost one shows the gap
    lossy = cycles["t_s"][cycles["missing_frames"] > 0]
    assert lossy.min() > 0.5 and lossy.max() <= 0.6 + 1e-9
    assert any("can-frame-loss" in n and "ride-through" in n for n in record["notes"])


@pytest.mark.slow
def test_lost_tpdos_are_held_and_counted(tmp_path):
    _, variant, cycles = run(tmp_path, PAPER, "can-frame-loss:at_s=0.5,channel=actuators,rate=0.02,duration_s=0.1",
                             expect=0)
    dropped = effects(variant)["frames_dropped"]
    assert dropped > 0 and variant["can_counters"]["missed_frames"] == dropped == cycles["missing_frames"].sum()
    assert variant["can_counters"]["counter_jumps"] == 0


@pytest.mark.slow
def test_a_loss_burst_longer_than_the_miss_bound_safe_stops(tmp_path):
    record, variant, _ = run(tmp_path, PAPER, "can-frame-loss:at_s=0.5,rate=1,burst=30,duration_s=0.05", expect=3)
    stopped_by(record, "sensor frames missing for 6 consecutive cycles", "board:pitch")
    assert variant["can_counters"]["missed_frames"] == effects(variant)["frames_dropped"] == 18


@pytest.mark.parametrize("delay_cycles", [1, 2])
@pytest.mark.slow
def test_late_frames_are_counted_stale_and_held_and_never_overtaken(tmp_path, delay_cycles):
    _, variant, cycles = run(tmp_path, PAPER, f"can-frame-delay:at_s=0.5,delay_cycles={delay_cycles},duration_s=0.003",
                             expect=0)
    can, fx = variant["can_counters"], effects(variant)
    assert can["stale_frames"] == fx["frames_delayed"] == fx["frames_sent_late"] == 9
    assert can["missed_cycles"] == 3 and can["missed_frames"] == 9 == cycles["missing_frames"].sum()
    assert can["counter_jumps"] == 0  # late frames arrive in order: the link catches up, FIFO


@pytest.mark.slow
def test_a_delay_lasting_beyond_the_miss_bound_safe_stops(tmp_path):
    record, _, _ = run(tmp_path, PAPER, "can-frame-delay:at_s=0.5,delay_cycles=2,duration_s=0.05", expect=3)
    stopped_by(record, "6 consecutive cycles")


@pytest.mark.slow
def test_sensors_bus_off_safe_stops(tmp_path):
    record, variant, _ = run(tmp_path, PAPER, "bus-off:at_s=0.5", expect=3)
    stopped_by(record, "missing", "board:roll", "board:pitch", "board:azimuth")
    assert variant["cycles_recorded"] == 505


@pytest.mark.slow
def test_actuators_bus_off_safe_stops_and_the_drives_stop_themselves(tmp_path):
    """The bench's SDO quick stop cannot reach drives that are bus-off: their own communication-loss
    reaction (0x6007 = quick stop) is what stops the motors, and the record says the SDO failed."""
    record, variant, _ = run(tmp_path, PAPER, "bus-off:at_s=0.5,channel=actuators", expect=3,
                             end_states=ALL_QUICK_STOPPED)
    stopped_by(record, "amplifier:roll", "amplifier:pitch", "amplifier:azimuth")
    assert any("no SDO answer" in e for e in variant["stop_errors"])


@pytest.mark.slow
def test_a_stuck_encoder_under_a_large_command_safe_stops(tmp_path):
    record, _, _ = run(tmp_path, PAPER, "stuck-encoder:at_s=0.2,axis=pitch", expect=3)
    stopped_by(record, "pitch axis: stuck encoder or jammed axis")


@pytest.mark.slow
def test_a_stuck_encoder_while_the_base_turns_safe_stops(tmp_path):
    """Pointing holds the camera inertially still, so the joint turns with the base and the command
    stays small: the jammed-axis check cannot see a stuck encoder; the gyros and the turntable do."""
    record, _, cycles = run(tmp_path, POINTING, "stuck-encoder:at_s=0.5,axis=pitch", expect=3)
    stopped_by(record, "pitch axis: encoder disagrees with the gyros and the turntable")
    assert cycles["t_s"][-1] < 1.5  # within a second of the fault, long before the step ends


@pytest.mark.slow
def test_gyro_faults_while_the_base_turns_degrade_and_do_not_trip(tmp_path):
    record, variant, _ = run(tmp_path, POINTING, "gyro-bias-step:at_s=0.3", "gyro-noise-burst:at_s=0.6",
                             expect=0)  # no trip, and the still-base correction keeps the step in its limits
    assert record["faults"] == [] and variant["steps"]
    assert [f["reaction"] for f in variant["faults_injected"]] == ["degrade", "degrade"]


@pytest.mark.slow
def test_a_gyro_bias_step_shows_in_the_record_and_the_run_goes_on(tmp_path):
    record, _, cycles = run(tmp_path, PAPER, "gyro-bias-step:at_s=1.0,bias_rad_s=0.001", expect=0)
    t, excess = cycles["t_s"], cycles["gyro_pitch_rad_s"] - cycles["rate_pitch_rad_s"]  # base still: gyro = θ'
    before, after = excess[(t > 0.5) & (t <= 1.0)].mean(), excess[t > 1.0].mean()
    assert after - before == pytest.approx(1e-3, abs=1e-4)
    assert any("gyro-bias-step" in n and "degrade" in n for n in record["notes"])


@pytest.mark.slow
def test_a_gyro_noise_burst_shows_in_the_record_for_its_duration(tmp_path):
    _, _, cycles = run(tmp_path, PAPER, "gyro-noise-burst:at_s=1.0,sigma_rad_s=0.001,duration_s=0.2", expect=0)
    t, excess = cycles["t_s"], cycles["gyro_pitch_rad_s"] - cycles["rate_pitch_rad_s"]
    burst = excess[(t > 1.0) & (t <= 1.2)].std()
    assert burst == pytest.approx(1e-3, rel=0.2)
    assert excess[(t > 1.3)].std() < 0.1 * burst


@pytest.mark.slow
def test_an_amplifier_output_offset_drives_the_axis_into_its_limit(tmp_path):
    record, _, _ = run(tmp_path, PAPER, "axis-limit:at_s=0.5,axis=pitch,offset_V=30", expect=3)
    stopped_by(record, "pitch axis at", "outside its limits")


@pytest.mark.parametrize("device", ["autocollimator", "turntable"])
@pytest.mark.slow
def test_serial_garbage_is_skipped_and_ridden_through(tmp_path, device):
    record, variant, _ = run(tmp_path, POINTING, f"serial-garbage:at_s=0.8,device={device},count=3,bytes=24",
                             expect=0)
    (step,) = variant["steps"]
    assert step["samples"] == 10 and step["invalid_samples"] == 0
    assert variant["turntable_end_state"] == TABLE_SAFE
    assert any("serial-garbage" in n and "ride-through" in n for n in record["notes"])
    counters = variant["serial_counters"]  # counted in the record, not silently dropped
    if device == "autocollimator":
        assert counters["autocollimator"]["garbage"] >= 3
    else:
        assert counters["turntable"]["garbage_replies"] >= 1 and counters["turntable"]["resends"] >= 1


@pytest.mark.slow
def test_a_turntable_silent_for_fewer_commands_than_the_retries_is_ridden_through(tmp_path):
    _, variant, _ = run(tmp_path, POINTING, "turntable-silent:at_s=0.5,commands=2", expect=0)
    assert variant["steps"][0]["samples"] == 10
    assert variant["turntable_end_state"] == TABLE_SAFE


@pytest.mark.slow
def test_a_silent_turntable_safe_stops_with_a_timeout(tmp_path):
    record, _, _ = run(tmp_path, POINTING, "turntable-silent:at_s=0.5", expect=3)
    stopped_by(record, "turntable", "no reply", "3 tries")
    assert record["faults"][0]["kind"] == "DeviceTimeout"
    assert "no reply" in record["variants"][-1]["turntable_end_state"]["error"]  # it could not be made safe


def test_frame_loss_is_repeatable_from_the_seed():
    def drops(seed):
        link = LinkFaults("sensors", seed)
        window = link.add(Window("loss", 1, 1001, rate=0.05, burst=2))
        sent = []
        for cycle in range(1, 1001):
            link.transmit(cycle, sent.append, cycle)
        return sent, window.stats["frames_dropped"]

    assert drops(7) == drops(7)
    assert drops(7)[0] != drops(8)[0]
    sent, dropped = drops(7)
    assert len(sent) + dropped == 1000 and 60 < dropped < 140  # ≈ 1000 · 0.05 · 2 / (1 + 0.05)


@pytest.mark.parametrize("bad, words", [
    ("can-frame-loss:rate=2", "fault can-frame-loss: rate: expected a number in [0.0, 1.0]"),
    ("can-frame-loss:burst=1.5", "fault can-frame-loss: burst: expected a whole number"),
    ("bus-off:channel=body", "fault bus-off: channel: unknown channel 'body'"),
    ("serial-garbage:device=gps", "fault serial-garbage: device: unknown device 'gps'"),
    ("serial-garbage", "needs the virtual serial twin"),
])
def test_bad_fault_parameters_exit_2(tmp_path, capsys, bad, words):
    assert main(["run", *PAPER, "--quiet", "--fault", bad, "--out", str(tmp_path / "r")]) == 2
    assert words in capsys.readouterr().err


def test_faults_list_names_every_fault_its_parameters_and_reaction(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")  # one table row per line
    assert main(["faults", "list"]) == 0
    text = capsys.readouterr().out
    for name in ("can-frame-loss", "can-frame-delay", "bus-off", "stuck-encoder", "gyro-bias-step",
                 "gyro-noise-burst", "axis-limit", "serial-garbage", "turntable-silent"):
        assert name in text
    assert "delay_cycles=1" in text and "safe-stop" in text and "degrade" in text


def _lockstep_outputs(out, record):
    """What lockstep promises to repeat bit for bit: every variant's cycle CSV, its CAN log and its
    autocollimator CSV without the host-time column `t_host_s`, the measurements, the frame counts."""
    import csv

    outputs = {"measurements": [v.get("measurements") for v in record["variants"]],
               "isolation": [v.get("isolation") for v in record["variants"]]}
    for variant in record["variants"]:
        outputs[variant["data"]] = (out / variant["data"]).read_bytes()
        outputs[variant["can_log"]] = (out / variant["can_log"]).read_bytes()
        outputs["counters " + variant["data"]] = variant["can_counters"]
        if variant.get("autocollimator_data"):
            with (out / variant["autocollimator_data"]).open() as f:
                rows = list(csv.reader(f))
            host = rows[0].index("t_host_s")
            outputs[variant["autocollimator_data"]] = [r[:host] + r[host + 1:] for r in rows]
    return outputs


@pytest.mark.slow
@pytest.mark.parametrize("protocol, fault", [
    ([*PAPER, "--set", "protocols.paper-sim.duration_s=0.7",
      "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.7]"],
     "can-frame-loss:at_s=0.5,channel=sensors,rate=0.05,duration_s=0.15"),
    ([*POINTING, "--controller", "smc-cmac", "--decoupling", "on",
      "--set", "protocols.pointing-accuracy.settle_s=0.3"], None),
    (["isolation", "--set", "protocols.isolation.axes=[pitch]", "--set", "protocols.isolation.frequencies_hz=[2.0,4.0]",
      "--set", "protocols.isolation.cycles_per_point=1"], None),
], ids=["paper-sim-lost-frames", "pointing-accuracy", "isolation"])
def test_lockstep_is_bit_identical_on_a_loaded_host(tmp_path, protocol, fault):
    """Lockstep reads no wall clock: the in-process rig answers each SYNC inside its send and the
    autocollimator's lines count in the cycle that wrote them, so the same run with two busy
    processes beside it gives the same bytes — cycle CSV, CAN log (stamped in bench time),
    autocollimator readings (but their host receive time) — the same measurements and the same
    frame accounting, lost frames included."""
    import subprocess
    import sys

    outcomes = []
    for loaded in (False, True):
        busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2 if loaded else 0)]
        try:
            record, _, _ = run(tmp_path / str(loaded), protocol, *([fault] if fault else []), expect=0)
        finally:
            for proc in busy:
                proc.kill()
                proc.wait()
        outcomes.append(_lockstep_outputs(tmp_path / str(loaded) / "run", record))
    if fault:
        assert outcomes[0]["counters " + record["variants"][0]["data"]]["missed_frames"] > 0
    else:
        assert any(k.endswith("autocollimator.csv") and len(v) > 10 for k, v in outcomes[0].items())
    assert outcomes[0].keys() == outcomes[1].keys()
    for key in outcomes[0]:
        assert outcomes[0][key] == outcomes[1][key], key
