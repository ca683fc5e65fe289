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
    assert after.as_dict() == {"instrument": "sensor_boards", "due": "2027-03-01", "checked": "2027-03-02",
                               "expired": True}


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
