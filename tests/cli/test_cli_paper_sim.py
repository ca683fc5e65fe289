"""CLI contract for `arssp-hil run paper-sim` and bad profiles (SPEC §7, §8)."""

import json
import subprocess
import sys

import pytest

from arssp_hil.cli import main

MEASUREMENTS = {"pitch_overshoot_pct", "pitch_settling_time_s", "pitch_coupling_rms_deg", "pitch_coupling_peak_deg"}
RECORD_KEYS = {"protocol", "profile", "controller", "decoupling", "pacing", "seed", "started", "finished",
               "passed", "exit_code", "measurements", "loop", "faults", "variants"}


def run_cli(*args, cwd="/"):
    """Run the installed CLI as a user would, in a separate process."""
    return subprocess.run([sys.executable, "-m", "arssp_hil", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


@pytest.mark.parametrize("profile", ["sim", "paper-2023"])
@pytest.mark.slow
def test_paper_sim_bare_writes_complete_record(tmp_path, profile):
    out = tmp_path / "run"
    proc = run_cli("run", "paper-sim", "--profile", profile, "--bare", "--quiet", "--out", str(out))
    assert proc.returncode in (0, 1), proc.stderr
    record = json.loads((out / "record.json").read_text())
    assert RECORD_KEYS <= record.keys()
    assert record["protocol"] == "paper-sim" and record["profile"] == profile
    assert record["finished"] and record["faults"] == []
    labels = [(v["controller"], v["decoupling"]) for v in record["variants"]]
    assert labels == [("cmac-pid", False), ("cmac-pid", True), ("smc-cmac", True)]
    for variant in record["variants"]:
        names = {m["name"] for m in variant["measurements"]}
        assert names == MEASUREMENTS
        for m in variant["measurements"]:
            assert set(m) >= {"name", "value", "unit", "low", "high", "passed"}
        rows = (out / variant["data"]).read_text().splitlines()
        assert len(rows) == 1 + 2000  # header + one row per 1 ms cycle of the 2 s run
    assert record["loop"]["cycles"] == 3 * 2000
    # the claims: 3 at each of the profile's 3 friction scales, from 15 extra runs (6 per scale, the
    # variants' own being the moving runs at ×1); with friction off the paper's claims hold, so exit 0
    assert len(record["claims"]) == 9 and len(record["claim_analysis"]["runs"]) == 15
    assert all(c["holds"] for c in record["claims"] if c["friction_scale"] == 0.0), record["claims"]
    assert proc.returncode == 0
    assert (out / "report.md").is_file()
    assert list((out / "plots").glob("*.png"))


@pytest.mark.slow
def test_controller_and_decoupling_pick_one_variant(tmp_path):
    out = tmp_path / "run"
    code = main(["run", "paper-sim", "--bare", "--quiet", "--controller", "smc", "--decoupling", "off",
                 "--out", str(out)])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"]
    assert [(v["controller"], v["decoupling"]) for v in record["variants"]] == [("smc", False)]


@pytest.mark.slow
def test_broken_profile_exits_2_naming_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("extends: sim\nname: bad\naxes:\n  pitch: {limits_deg: 5, voltage_limit_V: 24}\n")
    proc = run_cli("run", "paper-sim", "--bare", "--profile", str(bad), "--out", str(tmp_path / "r"))
    assert proc.returncode == 2
    assert "axes.pitch.limits_deg: expected two numbers" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "r").exists()


def test_unknown_protocol_and_controller_exit_2():
    assert main(["run", "no-such-protocol", "--quiet"]) == 2
    assert main(["run", "paper-sim", "--bare", "--quiet", "--controller", "lqr"]) == 2


def test_set_override_of_unknown_key_exits_2(capsys):
    assert main(["run", "paper-sim", "--bare", "--quiet", "--set", "plant.warp_drive=1"]) == 2
    assert "plant.warp_drive: unknown key" in capsys.readouterr().err


@pytest.mark.slow
def test_report_command_rerenders_from_the_recorded_data_alone(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper-sim", "--bare", "--quiet", "--controller", "smc", "--out", str(out)]) in (0, 1)
    first = (out / "report.md").read_text()
    for name in ("report.md", "report.html", "junit.xml"):
        (out / name).unlink()
    proc = run_cli("report", str(out))
    assert proc.returncode == 0, proc.stderr
    assert (out / "report.md").read_text() == first
    assert (out / "report.html").is_file() and (out / "junit.xml").is_file()
    assert run_cli("report", str(tmp_path / "nothing-here")).returncode == 2


@pytest.mark.slow
def test_realtime_pacing_records_jitter_and_scheduling(tmp_path):
    out = tmp_path / "run"
    code = main(["run", "paper-sim", "--bare", "--quiet", "--controller", "smc", "--pacing", "realtime",
                 "--rt-priority", "10", "--cpu", "0", "--set", "protocols.paper-sim.duration_s=0.3",
                 "--set", "protocols.paper-sim.coupling_window_s=[0.2,0.3]", "--out", str(out)])
    record = json.loads((out / "record.json").read_text())
    assert code in (0, 1) and code == record["exit_code"] and record["finished"] is not None
    loop = record["variants"][0]["loop"]
    assert loop["cycles"] == 300 and record["pacing"] == "realtime"
    assert loop["jitter_p50_s"] is not None and loop["jitter_max_s"] >= loop["jitter_p99_s"] >= loop["jitter_p50_s"]
    assert loop["sched"] in ("fifo:10", "other")  # SCHED_FIFO where permitted
    assert record["loop"]["deadline_misses"] == loop["deadline_misses"]
