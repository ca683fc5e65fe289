"""In-process lockstep: a command with no reply (the autocollimator's continuous mode) takes effect
before the next period, however late the twin's thread gets to it — so the stream's phase, and every
reading a pointing step averages, is the bench's, not the host's (on a loaded host
the same seed gives the same numbers)."""

import time

import pytest

from arssp_hil.sim.serial_autocollimator import AutocollimatorTwin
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
    late_out, delayed = run(tmp_path, "late", *POINTING)
    assert len(_readings(prompt_out, prompt)) > 20
    assert _readings(late_out, delayed) == _readings(prompt_out, prompt)
    assert delayed["variants"][0]["steps"] == prompt["variants"][0]["steps"]
