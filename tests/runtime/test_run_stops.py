"""Runs stopped from outside: SIGINT, SIGTERM and SIGHUP stop the bench (drives disabled) and keep
every finished β step; after SIGKILL `report` rebuilds what the files kept and says the run was cut
off. The run is a real subprocess; the test waits on the record (rewritten as each step completes),
never on the wall clock."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from arssp_hil.cli import main

POINTING = [sys.executable, "-m", "arssp_hil", "run", "pointing-accuracy", "--quiet", "--decoupling", "on",
            "--set", "protocols.pointing-accuracy.beta_deg=[-1.0, 0.0, 1.0]"]
STEP_KEYS = {"axis", "beta_deg", "error_arcsec", "spread_arcsec", "samples"}


def _steps(out: Path) -> list[dict]:
    try:
        record = json.loads((out / "record.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return []
    return record["variants"][0].get("steps", []) if record.get("variants") else []


def _start_and_wait_for_steps(out: Path, n: int) -> subprocess.Popen:
    proc = subprocess.Popen(POINTING + ["--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    while len(_steps(out)) < n:
        if proc.poll() is not None:
            raise AssertionError(f"run ended (rc {proc.returncode}) before {n} steps: {proc.stderr.read()}")
        time.sleep(0.05)
    return proc


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_disables_the_drives_and_keeps_the_finished_steps(tmp_path, sig):
    out = tmp_path / "run"
    proc = _start_and_wait_for_steps(out, 2)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 3, err
    assert "Traceback" not in err and f"{sig.name} received" in err
    record = json.loads((out / "record.json").read_text())
    (variant,) = record["variants"]
    assert record["exit_code"] == 3 and record["finished"] is not None
    assert [f["kind"] for f in record["faults"]] == ["OperatorStop"]
    assert len(variant["steps"]) >= 2 and all(STEP_KEYS <= set(s) for s in variant["steps"])
    assert [s["beta_deg"] for s in variant["steps"][:2]] == [-1.0, 0.0]
    assert variant["completed"] is False
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}
    assert variant["turntable_end_state"]["interlock"] == "open"


@pytest.mark.slow
def test_after_sigkill_report_rebuilds_what_the_files_kept(tmp_path, capsys):
    out = tmp_path / "run"
    proc = _start_and_wait_for_steps(out, 4)  # pitch's three steps done, roll begun
    proc.kill()
    proc.communicate(timeout=60)
    record = json.loads((out / "record.json").read_text())
    assert record["finished"] is None and len(record["variants"][0]["steps"]) >= 4
    assert main(["report", str(out)]) == 3
    err = capsys.readouterr().err
    assert "cut off" in err
    md = (out / "report.md").read_text()
    banner = next(line for line in md.splitlines() if line.startswith("> **ABORTED"))
    assert "cut off" in banner and "cycles recorded (t up to" in banner and "of 6 β steps completed" in banner
    assert "No measurements recorded" not in md
    assert "| pitch_pointing_rms_arcsec |" in md  # pitch's steps all completed: rebuilt
    assert "roll_pointing_rms_arcsec" not in md  # roll's did not


@pytest.mark.slow
def test_a_hung_up_terminal_stops_the_run_cleanly(tmp_path):
    """A dropped ssh session: the run's controlling terminal goes away (SIGHUP, then EIO on it)."""
    import os
    import pty

    out = tmp_path / "run"
    pid, master = pty.fork()
    if pid == 0:  # the child: the run on its own terminal (pty.fork made it the session leader)
        os.execv(sys.executable, POINTING + ["--out", str(out)])
    try:
        while len(_steps(out)) < 1:
            assert os.waitpid(pid, os.WNOHANG) == (0, 0), "the run ended before its first step"
            time.sleep(0.05)
    finally:
        os.close(master)  # hang up: the kernel sends SIGHUP to the terminal's session
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 3
    record = json.loads((out / "record.json").read_text())
    assert record["finished"] is not None and "SIGHUP received" in record["faults"][0]["message"]
    (variant,) = record["variants"]
    assert len(variant["steps"]) >= 1
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}
    assert (out / "report.html").is_file()
