"""`run --can-log candump|blf|asc|none`: the CAN log in the format asked for, every frame readable by
python-can's `LogReader`, stamped in bench time in lockstep; none writes no log."""

import json

import can
import pytest

from arssp_hil.cli import main

SHORT = ["paper-sim", "--controller", "smc", "--decoupling", "on", "--quiet",
         "--set", "protocols.paper-sim.duration_s=0.5", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.5]"]


@pytest.mark.parametrize("fmt, suffix", [("candump", ".log"), ("blf", ".blf"), ("asc", ".asc")])
def test_each_log_format_holds_every_frame_of_the_run_in_bench_time(tmp_path, fmt, suffix):
    out = tmp_path / "run"
    assert main(["run", *SHORT, "--can-log", fmt, "--out", str(out)]) == 0
    record = json.loads((out / "record.json").read_text())
    (variant,) = record["variants"]
    assert variant["can_log"] == f"can-smc-decoupling-on{suffix}"
    frames = list(can.LogReader(out / variant["can_log"]))
    syncs = [f for f in frames if f.arbitration_id == 0x80]
    assert len(syncs) == 2 * variant["loop"]["syncs_sent"]  # SYNC on both channels, every cycle
    per_cycle = sorted({round(f.timestamp, 9) for f in syncs})
    assert per_cycle[:3] == pytest.approx([0.001, 0.002, 0.003])  # bench time, not the wall clock
    assert len(frames) >= 11 * variant["loop"]["cycles"]  # SYNC ×2, 3 RPDOs, 3 TPDOs, 3 board frames


def test_no_can_log_writes_none_and_says_so(tmp_path):
    out = tmp_path / "run"
    assert main(["run", *SHORT, "--can-log", "none", "--out", str(out)]) == 0
    record = json.loads((out / "record.json").read_text())
    assert record["variants"][0]["can_log"] is None and record["can_log"] is None
    assert not list(out.glob("can-*"))
