"""`arssp-hil devices check` and `arssp-hil sim serve` on the built-in virtual profile."""

import re
import time

import pytest

from arssp_hil.cli import main
from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_turntable import TurntableDriver


def test_devices_check_finds_and_identifies_every_device(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")  # one table row per line
    assert main(["devices", "check"]) == 0
    out = capsys.readouterr().out
    for node, axis in ((1, "roll"), (2, "pitch"), (3, "azimuth")):
        assert re.search(rf"ok\s*│\s*amplifier node {node} \({axis}\)", out), out
        assert re.search(rf"ok\s*│\s*sensor board {node} \({axis}\)", out), out
    assert "SWITCH ON DISABLED" in out and "PRE-OPERATIONAL" in out and "error" in out
    assert "TURNTABLE-TWIN-2AX" in out and "NORMAT5000" in out


def test_devices_check_lists_every_missing_device_of_the_lab_template(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")
    code = main(["devices", "check", "--profile", "lab"])  # nothing of the rig is on this machine
    captured = capsys.readouterr()
    assert code == 3 and "Traceback" not in captured.err
    for device in ("CAN channel socketcan:can0", "CAN channel socketcan:can1", "turntable /dev/ttyUSB0",
                   "autocollimator /dev/ttyUSB1"):
        assert re.search(rf"missing\s*│\s*{device}", captured.out), captured.out
    assert "it should carry actuators: amplifier nodes 1 (roll), 2 (pitch), 3 (azimuth)" in captured.out


@pytest.mark.slow
def test_sim_serve_prints_the_pty_paths_that_serial_clients_then_use(sim_serve):
    ports = sim_serve("sim").ports
    assert set(ports) == {"turntable", "autocollimator"}
    turntable = TurntableDriver(ports["turntable"])
    try:
        assert turntable.identify()["model"] == "TURNTABLE-TWIN-2AX"
        assert turntable.interlock_state() == "open"  # the twin powers up with its interlock open
    finally:
        turntable.close()
    collimator = AutocollimatorDriver(ports["autocollimator"])
    try:
        assert collimator.identify()["model"] == "NORMAT5000"
    finally:
        collimator.close()


def _stream_lines(path, wanted, timeout_s):
    """A plain pyserial client: ask for continuous output (`a`), read lines until `wanted` or timeout."""
    import serial

    lines = []
    with serial.Serial(path, 115200, timeout=0.2) as port:
        port.write(b"a\r")
        deadline = time.monotonic() + timeout_s
        while len(lines) < wanted and time.monotonic() < deadline:
            line = port.readline()
            if line.endswith(b"\n"):
                lines.append(line.decode("ascii").split())
        port.write(b"s\r")
    return lines


@pytest.mark.slow
def test_sim_serve_wall_clock_streams_the_autocollimator_without_any_sync(sim_serve):
    served = sim_serve("sim", clock="wall")
    lines = _stream_lines(served.ports["autocollimator"], 5, timeout_s=60)
    assert len(lines) == 5
    assert all(len(f) == 4 and f[0] == "2" for f in lines)  # type 2: continuous measurement lines
    # the devices ran on their own clock, and say how far they fell behind it (a slow host)
    assert re.search(r"stopped after [1-9]\d* periods, \d+ periods skipped behind the wall clock", served.stop())


@pytest.mark.slow
def test_sim_serve_sync_clock_keeps_still_until_a_master_sends_sync(sim_serve):
    served = sim_serve("sim", clock="sync")
    assert _stream_lines(served.ports["autocollimator"], 1, timeout_s=1.0) == []  # no SYNC, no virtual time, no line
