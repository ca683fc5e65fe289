"""A serial instrument that dies or lies during a run stops it like any device fault (SPEC §7): exit 3,
the record's fault naming the port, every recorded cycle on disk (pointing-accuracy, lockstep)."""

import json

import numpy as np
import pytest

from arssp_hil.cli import main
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.sim.serial_autocollimator import AutocollimatorTwin
from arssp_hil.sim.serial_turntable import TurntableTwin

POINTING = ["pointing-accuracy", "--set", "protocols.pointing-accuracy.beta_deg=[-2]",
            "--set", "protocols.pointing-accuracy.axes=[pitch]"]
TABLE_SAFE = {"interlock": "open", "modes": {"roll": "OFF", "pitch": "OFF"}}


def at(monkeypatch, twin_class, t_s, action):
    """Once the twin's virtual time reaches `t_s`, `action(twin)` — from inside its `advance`."""
    advance = twin_class.advance

    def advance_then_act(self, dt_s):
        advance(self, dt_s)
        if self.t_s >= t_s and not getattr(self, "acted", False):
            self.acted = True
            action(self)

    monkeypatch.setattr(twin_class, "advance", advance_then_act)


def run(tmp_path):
    """The run's exit code and its variant, having checked the record and that no cycle went unrecorded."""
    out = tmp_path / "run"
    code = main(["run", *POINTING, "--quiet", "--out", str(out)])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"] == 3
    variant = record["variants"][-1]
    cycles = read_cycles(out / variant["data"])
    assert len(cycles["t_s"]) == variant["cycles_recorded"] == variant["loop"]["cycles"] > 0
    assert np.allclose(np.diff(cycles["t_s"]), 1e-3)
    (fault,) = record["faults"]
    return fault, variant


@pytest.mark.slow
def test_an_autocollimator_losing_power_stops_the_run_naming_its_port(tmp_path, monkeypatch):
    at(monkeypatch, AutocollimatorTwin, 0.5, lambda twin: twin.close())
    fault, variant = run(tmp_path)
    assert fault["kind"] == "DeviceError"
    assert "autocollimator on /dev/pts/" in fault["message"] and "port lost" in fault["message"]
    assert variant["turntable_end_state"] == TABLE_SAFE  # the turntable still answers: made safe


@pytest.mark.slow
def test_an_autocollimator_reading_beyond_its_range_stops_the_run(tmp_path, monkeypatch):
    at(monkeypatch, AutocollimatorTwin, 0.5,
       lambda twin: setattr(twin.optics, "read", lambda *args: ("valid", 5000.0, 0.0)))
    fault, variant = run(tmp_path)
    assert fault["kind"] == "ProtocolViolation"
    assert "'2 0 +5000.00 +0000.00'" in fault["message"] and "acquisition range; 3 in a row" in fault["message"]
    assert variant["serial_counters"]["autocollimator"]["bad_readings"] >= 3  # more may arrive before the poll
    assert variant["turntable_end_state"] == TABLE_SAFE


@pytest.mark.slow
def test_a_turntable_losing_power_stops_the_run_naming_its_port(tmp_path, monkeypatch):
    at(monkeypatch, TurntableTwin, 0.5, lambda twin: twin.close())
    fault, variant = run(tmp_path)
    assert fault["kind"] == "DeviceError"
    assert "turntable on /dev/pts/" in fault["message"] and "port lost" in fault["message"]
    assert "port lost" in variant["turntable_end_state"]["error"]  # it could not be made safe


@pytest.mark.parametrize("word", ["closed", "0"])
@pytest.mark.slow
def test_an_interlock_answering_neither_open_nor_closed_stops_the_run(tmp_path, monkeypatch, word):
    """Read as closed this would be safe to move: it is a protocol violation and a stop."""
    at(monkeypatch, TurntableTwin, 0.5, lambda twin: setattr(twin, "_do_read_interlock", lambda: {"state": word}))
    fault, _ = run(tmp_path)
    assert fault["kind"] == "ProtocolViolation"
    assert f"reply {word!r} to 'ILK?'" in fault["message"] and "not one of OPEN, CLOSED" in fault["message"]
