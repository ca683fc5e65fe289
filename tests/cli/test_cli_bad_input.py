"""Bad input found by a hostile tester: each refused with one message (exit 2), or done right."""

from __future__ import annotations

import os

import pytest

from arssp_hil.cli import main
from arssp_hil.profile import load_profile
from arssp_hil.protocols import paper_sim, pointing, registry, tracking
from arssp_hil.runtime.pacing import RealtimePacer
from arssp_hil.runtime.recorder import CYCLE_COLUMNS, CycleRecorder

BARE = ["run", "paper-sim", "--bare", "--quiet", "--controller", "pid", "--decoupling", "on"]


def _refused(capsys, args, *needles):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err
    return err


@pytest.mark.parametrize("text, value", [("2e-5", 2e-5), ("2E+1", 20.0), ("-3e2", -300.0), ("2.0e-5", 2e-5)])
def test_exponent_without_a_dot_is_a_number(text, value):
    data = load_profile("sim", [f"sensors.gyro_noise_rad_s={text}" if value >= 0 else
                                f"sensors.gyro_bias_rad_s={text}"]).data
    assert value in (data["sensors"]["gyro_noise_rad_s"], data["sensors"]["gyro_bias_rad_s"])


@pytest.mark.parametrize("protocol", ["pointing-accuracy", "tracking"])
def test_a_protocol_that_would_measure_nothing_is_refused(tmp_path, capsys, protocol):
    _refused(capsys, ["run", protocol, "--quiet", "--out", str(tmp_path / "r"), "--set",
                      f"protocols.{protocol}.axes=[]"], f"protocols.{protocol}.axes: expected at least one item")
    assert not (tmp_path / "r").exists()


def test_a_misspelt_limit_key_is_refused(tmp_path, capsys):
    _refused(capsys, ["run", "pointing-accuracy", "--quiet", "--out", str(tmp_path / "r"), "--set",
                      "protocols.pointing-accuracy.limits.pich_pointing_rms_arcsec=[0, 1]"],
             "protocols.pointing-accuracy.limits.pich_pointing_rms_arcsec: pointing-accuracy measures no such")


def test_declared_limit_keys_are_accepted():
    data = load_profile("sim", ["protocols.tracking.limits.roll_coupling_rms_deg=[0, 1]"]).data
    assert data["protocols"]["tracking"]["limits"]["roll_coupling_rms_deg"] == [0, 1]


@pytest.mark.parametrize("duration, message", [
    ("1.0", "protocols.paper-sim.duration_s: shorter than the coupling window"),
    ("1e12", "protocols.paper-sim.duration_s: expected a number in (0, 3600.0]")])
def test_paper_sim_duration_outside_what_it_can_measure(tmp_path, capsys, duration, message):
    _refused(capsys, BARE + ["--out", str(tmp_path / "r"), "--set", f"protocols.paper-sim.duration_s={duration}"],
             message)


@pytest.mark.parametrize("extra, message", [
    (["--seed", "-5"], "--seed -5: expected a whole number ≥ 0"),
    (["--pacing", "realtime", "--cpu", "-1"], "--cpu -1: this process may run on CPU"),
    (["--pacing", "realtime", "--cpu", "4096"], "--cpu 4096: this process may run on CPU"),
    (["--pacing", "realtime", "--rt-priority", "999"], "--rt-priority 999: SCHED_FIFO priorities are 1 … 99"),
    (["--cpu", "0"], "--cpu: applies to --pacing realtime only"),
])
def test_run_options_the_run_could_not_honour(tmp_path, capsys, extra, message):
    _refused(capsys, ["run", "paper-sim", "--quiet", "--out", str(tmp_path / "r")] + extra, message)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("seed", ["-5", "x"])
def test_sim_serve_refuses_a_seed_its_noise_generators_cannot_take(capsys, seed):
    _refused(capsys, ["sim", "serve", "--profile", "sim", "--seed", seed], f"--seed {seed}: expected a whole number ≥ 0")


@pytest.mark.slow
def test_quiet_prints_only_the_verdict(tmp_path, capsys):
    assert main(BARE + ["--out", str(tmp_path / "r")]) in (0, 1)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("paper-sim: ")
    assert main(BARE[:3] + BARE[4:] + ["--out", str(tmp_path / "loud")]) in (0, 1)
    assert "pitch_overshoot_pct" in capsys.readouterr().out


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one CPU: nothing to restore")
def test_realtime_pacer_restores_the_cpu_affinity():
    before = os.sched_getaffinity(0)
    pacer = RealtimePacer(1e-3, cpu=min(before))
    pacer.start()
    try:
        assert os.sched_getaffinity(0) == {min(before)}
    finally:
        pacer.stop()
    assert os.sched_getaffinity(0) == before


def test_protocols_measure_only_what_they_declare(tmp_path):
    steps = [{"axis": a, "beta_deg": b, "error_arcsec": 1.0, "dynamic_rms_arcsec": 1.0, "dynamic_peak_arcsec": 2.0,
              "dynamic_samples": 10} for a in ("pitch", "roll") for b in (-1.0, 1.0)]
    cfg = {"axes": ["pitch", "roll"], "limits": {}}
    names = {m.name for m in pointing.evaluate(steps, cfg)}
    csv_path = tmp_path / "c.csv"
    with CycleRecorder(csv_path) as rec:
        for k in range(3000):
            rec.write([k * 1e-3] + [0.0] * (len(CYCLE_COLUMNS) - 1))
    protocols = load_profile("sim").data["protocols"]
    names = {"pointing-accuracy": names,
             "tracking": {m.name for m in tracking.evaluate(csv_path, {**protocols["tracking"], "segment_s": 1.0})},
             "paper-sim": {m.name for m in paper_sim.evaluate(csv_path, protocols["paper-sim"])}}
    assert [len(n) for n in names.values()] == [8, 12, 4]
    assert {p: [n for n in ns if not registry.protocol(p).declares(n)] for p, ns in names.items()} == {p: [] for p in names}
    assert not registry.protocol("tracking").declares("pich_tracking_rms_deg")
    assert not registry.protocol("tracking").declares("pitch_pointing_rms_arcsec")
