"""The operator arms the turntable's interlock: the bench reads it and refuses to move while it is
open (exit 3, one line saying what to do); only a profile with `devices.turntable.remote_arming: true`
(the twins') has the bench close it, and an open door (the `interlock-open` fault) cannot be armed.
Checked on the twin's end state: interlock open, both axes OFF and at rest, never moved."""

import json

import pytest

from arssp_hil.cli import main
from arssp_hil.sim.serial_turntable import TurntableTwin

POINTING = ["pointing-accuracy", "--set", "protocols.pointing-accuracy.beta_deg=[-2]",
            "--set", "protocols.pointing-accuracy.axes=[pitch]"]
WHAT_TO_DO = ("turntable interlock open: close the enclosure door and arm the interlock at the turntable "
              "controller, then run again")


@pytest.fixture
def twins(monkeypatch):
    """Every turntable twin a run builds, kept for a look at its end state."""
    made = []
    init = TurntableTwin.__init__

    def keep(self, *args, **kwargs):
        init(self, *args, **kwargs)
        made.append(self)
    monkeypatch.setattr(TurntableTwin, "__init__", keep)
    return made


def run(tmp_path, *args):
    out = tmp_path / "run"
    code = main(["run", *POINTING, "--quiet", "--out", str(out), *args])
    return code, json.loads((out / "record.json").read_text())


def assert_never_moved(twin):
    assert twin.interlock_open
    for axis in twin._axes.values():
        assert axis.mode == "OFF" and axis.rate_rad_s == 0.0 and axis.angle_rad == 0.0


def test_without_remote_arming_an_open_interlock_refuses_the_run(tmp_path, twins, capsys):
    code, record = run(tmp_path, "--set", "devices.turntable.remote_arming=false")
    assert code == record["exit_code"] == 3
    assert record["faults"][0]["message"] == WHAT_TO_DO
    (twin,) = twins
    assert_never_moved(twin)
    (line,) = [text for text in capsys.readouterr().err.splitlines() if "interlock" in text]
    assert WHAT_TO_DO in line


def test_a_door_open_before_the_run_cannot_be_armed_remotely(tmp_path, twins):
    code, record = run(tmp_path, "--fault", "interlock-open:at_s=0")
    assert code == record["exit_code"] == 3
    assert record["faults"][0]["message"].startswith(WHAT_TO_DO)
    (twin,) = twins
    assert twin.door_open
    assert_never_moved(twin)
    assert record["variants"][-1]["turntable_end_state"] == {"interlock": "open",
                                                              "modes": {"roll": "OFF", "pitch": "OFF"}}


@pytest.mark.slow
def test_the_bench_arms_the_twin_only_where_the_profile_allows(tmp_path, twins, monkeypatch):
    sent = []
    on_line = TurntableTwin._on_line

    def logged(self, raw):
        sent.append(raw.strip().decode())
        on_line(self, raw)
    monkeypatch.setattr(TurntableTwin, "_on_line", logged)
    code, record = run(tmp_path / "sim")
    assert code == 0 and "ILK CLOSE" in sent
    counters = record["variants"][0]["serial_counters"]["turntable"]  # the exchange counters reach the record
    assert counters["late_replies"] == counters["discarded_replies"] == 0
    sent.clear()
    code, _ = run(tmp_path / "operator", "--set", "devices.turntable.remote_arming=false")
    assert code == 3 and "ILK CLOSE" not in sent and "ILK?" in sent


def test_lab_leaves_arming_to_the_operator_and_sim_arms_its_twin():
    from arssp_hil.profile import load_profile

    assert load_profile("lab").data["devices"]["turntable"]["remote_arming"] is False
    assert load_profile("sim").data["devices"]["turntable"]["remote_arming"] is True
    assert load_profile("vcan").data["devices"]["turntable"]["remote_arming"] is True
