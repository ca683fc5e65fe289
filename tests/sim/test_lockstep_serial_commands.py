"""In-process lockstep: a command with no reply (the autocollimator's continuous mode) takes effect
before the next period, however late the twin's thread gets to it — so the stream's phase, and every
reading a pointing step averages, is the bench's, not the host's (on a loaded host
the same seed gives the same numbers). A turntable reply the host reads late moves only the
driver's host-timed counters (`HOST_TIMED`); the others are the exchange's and repeat."""

import time

import pytest

from arssp_hil.drivers.serial_turntable import TurntableDriver
from arssp_hil.sim.serial_autocollimator import AutocollimatorTwin
from arssp_hil.sim.serial_turntable import TurntableTwin
from conftest import run_cli as run

POINTING = ["pointing-accuracy", "--bare", "--decoupling", "on", "--set", "protocols.pointing-accuracy.axes=[pitch]",
            "--set", "protocols.pointing-accuracy.beta_deg=[2]", "--set", "protocols.pointing-accuracy.settle_s=0.3"]


def _readings(out, record):
    rows = (out / record["variants"][0]["autocollimator_data"]).read_text().splitlines()
    return [r.split(",")[:2] + r.split(",")[3:] for r in rows]  # without the host receive time


@pytest.mark.slow
def test_a_slow_twin_thread_does_not_move_the_autocollimator_stream(tmp_path, monkeypatch):
    prompt_out, prompt = run(tmp_path, "prompt", *POINTING)
    handle = AutocollimatorTwin._on_line

    def late(self, raw):  # the twin's pty thread stalls 30 ms (30 periods' worth) on every command
        time.sleep(0.03)
        handle(self, raw)

    monkeypatch.setattr(AutocollimatorTwin, "_on_line", late)
    answer, lines = TurntableTwin._on_line, []

    def stalled(self, raw):  # two of the turntable's replies come after its 0.5 s timeout
        lines.append(raw)
        if len(lines) in (4, 9):
            time.sleep(0.7)
        answer(self, raw)

    monkeypatch.setattr(TurntableTwin, "_on_line", stalled)
    late_out, delayed = run(tmp_path, "late", *POINTING)
    assert len(_readings(prompt_out, prompt)) > 20
    assert _readings(late_out, delayed) == _readings(prompt_out, prompt)
    assert delayed["variants"][0]["steps"] == prompt["variants"][0]["steps"]
    table = [record["variants"][0]["serial_counters"]["turntable"] for record in (prompt, delayed)]
    assert table[1]["late_replies"] == 2 and table[0]["late_replies"] == 0
    exchange = [{k: n for k, n in c.items() if k not in TurntableDriver.HOST_TIMED} for c in table]
    assert exchange[0] == exchange[1]
    assert [r["variants"][0]["serial_counters"]["autocollimator"] for r in (prompt, delayed)] == [
        prompt["variants"][0]["serial_counters"]["autocollimator"]] * 2
