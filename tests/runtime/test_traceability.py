"""Traceability: the instruments' identities in the record and the report, and calibration due dates
(a warning, or with --require-calibration a refusal before anything moves)."""

import datetime as dt
import json

import pytest

from arssp_hil.cli import main
from arssp_hil.profile import load_profile
from arssp_hil.runtime.calibration import calibration_states

EXPIRED = "devices.autocollimator.calibration_due=2020-01-01"
VALID = "devices.turntable.calibration_due=2999-12-31"
SHORT_POINTING = ["pointing-accuracy", "--set", "protocols.pointing-accuracy.beta_deg=[-1]",
                  "--set", "protocols.pointing-accuracy.axes=[pitch]"]


def test_an_instrument_is_expired_from_the_day_after_its_due_date():
    data = load_profile("sim", ["devices.sensor_boards.calibration_due=2027-03-01"]).data
    (on_the_day,) = calibration_states(data, dt.date(2027, 3, 1))
    (after,) = calibration_states(data, dt.date(2027, 3, 2))
    assert (on_the_day.expired, after.expired) == (False, True)
    assert (after.instrument, after.due, after.checked) == ("sensor_boards", "2027-03-01", "2027-03-02")


@pytest.mark.parametrize("how", [["--require-calibration"], ["--set", "require_calibration=true"]])
def test_an_expired_instrument_is_refused_before_anything_moves_when_calibration_is_required(
        tmp_path, capsys, how):
    out = tmp_path / "run"
    code = main(["run", "paper-sim", "--bare", "--out", str(out), "--set", EXPIRED, *how])
    err = capsys.readouterr().err
    assert code == 2
    assert "devices.autocollimator.calibration_due 2020-01-01 has passed" in err
    assert "Traceback" not in err and not out.exists()


def test_a_calibration_date_that_is_no_date_is_a_profile_error(capsys):
    assert main(["run", "paper-sim", "--bare", "--set", "devices.turntable.calibration_due=next week"]) == 2
    assert "devices.turntable.calibration_due: expected a date YYYY-MM-DD" in capsys.readouterr().err


@pytest.mark.slow
def test_a_run_records_every_device_s_identity_and_warns_of_an_expired_calibration(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", *SHORT_POINTING, "--quiet", "--out", str(out), "--set", EXPIRED, "--set", VALID]) == 0
    assert "warning: autocollimator calibration expired: due 2020-01-01" in capsys.readouterr().err
    record = json.loads((out / "record.json").read_text())
    devices = record["variants"][0]["devices"]
    assert set(devices) == {"amplifiers", "sensor_boards", "turntable", "autocollimator"}
    assert [devices["amplifiers"][a]["node_id"] for a in ("roll", "pitch", "azimuth")] == [1, 2, 3]
    assert all("serial" in devices["sensor_boards"][a] for a in ("roll", "pitch", "azimuth"))
    assert devices["turntable"]["model"] == "TURNTABLE-TWIN-2AX" and devices["autocollimator"]["model"] == "NORMAT5000"
    assert {c["instrument"]: c["expired"] for c in record["calibration"]} == {"turntable": False,
                                                                            "autocollimator": True}
    assert any("autocollimator calibration expired" in n for n in record["notes"])
    report = (out / "report.md").read_text()
    assert "## Instruments" in report and "2020-01-01 (EXPIRED)" in report and "2999-12-31" in report
    assert "model NORMAT5000" in report and "device_name ARSSP axis amplifier" in report


@pytest.mark.slow
def test_the_record_says_who_ran_which_software_on_what_and_the_resolved_profile_reruns_it(tmp_path):
    import hashlib

    from arssp_hil.runtime.recorder import read_cycles

    short = ["paper-sim", "--bare", "--quiet", "--controller", "smc-cmac", "--set", "protocols.paper-sim.duration_s=1.0",
             "--set", "protocols.paper-sim.coupling_window_s=[0.45,1.0]"]
    first, again = tmp_path / "first", tmp_path / "again"
    assert main(["run", *short, "--out", str(first), "--dut", "ARSSP-0042", "--operator", "A. Tester",
                 "--set", "station.id=bench-3", "--set", "station.location=Lab B"]) == 0
    record = json.loads((first / "record.json").read_text())
    assert (record["dut"], record["operator"]) == ("ARSSP-0042", "A. Tester")
    assert record["station"] == {"id": "bench-3", "location": "Lab B"}
    assert record["software"]["version"] and record["software"]["libraries"]["python-can"]
    raw = (first / "profile.yaml").read_bytes()
    assert record["profile_sha256"] == hashlib.sha256(raw).hexdigest()
    resolved = load_profile(str(first / "profile.yaml")).data
    assert resolved["protocols"]["paper-sim"]["duration_s"] == 1.0 and resolved["station"]["id"] == "bench-3"
    assert main(["run", *short, "--out", str(again), "--profile", str(first / "profile.yaml")]) == 0
    data = record["variants"][0]["data"]
    a, b = read_cycles(first / data), read_cycles(again / data)
    assert all((a[k] == b[k]).all() for k in a)  # the same run again, from the record's profile alone
    report = (first / "report.md").read_text()
    assert "| device under test | ARSSP-0042 |" in report and "| station | bench-3, Lab B |" in report


@pytest.mark.parametrize("flag, value", [("--dut", ""), ("--dut", "x" * 65), ("--operator", "a\nb")])
def test_a_dut_or_operator_that_is_not_one_short_line_is_refused(tmp_path, capsys, flag, value):
    assert main(["run", "paper-sim", "--bare", "--out", str(tmp_path / "run"), flag, value]) == 2
    assert f"{flag}: expected one printable line" in capsys.readouterr().err


def test_the_software_version_names_the_checkout_s_commit_and_whether_it_was_dirty(tmp_path):
    import subprocess

    from arssp_hil.runtime.provenance import _git
    from arssp_hil.runtime.record import GitCommit

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)
    assert _git(tmp_path) is None  # not a checkout
    git("init", "-q")
    (tmp_path / "f.txt").write_text("1")
    git("add", "f.txt")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = subprocess.run(["git", "-C", str(tmp_path), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    assert _git(tmp_path) == GitCommit(commit=head, dirty=False)
    (tmp_path / "f.txt").write_text("2")
    assert _git(tmp_path) == GitCommit(commit=head, dirty=True)
