"""`arssp-hil sim serve --profile vcan` in one process, a plain python-can + cantools client in this
one (not our driver code): it sees the amplifiers' heartbeats, sends SYNC, gets the board frames."""

import os
import signal
import subprocess
import sys
import time

import can
import canopen
import cantools
import pytest

from arssp_hil.drivers.files import path as wire_file

pytestmark = [pytest.mark.socketcan,
              pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"), reason="no vcan0 here (run tools/vcan-vm)")]


@pytest.fixture
def served(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "arssp_hil", "sim", "serve", "--profile", "vcan", "--clock", "sync"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    lines = []  # the banner: under emulation the serve process's imports alone can take a minute
    for line in proc.stdout:
        lines.append(line)
        if "serving until Ctrl-C" in line:
            break
    assert any("CAN actuators: socketcan:vcan0" in l for l in lines), lines
    yield proc, "".join(lines)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(120) == 0


def test_second_process_sees_heartbeats_and_board_frames(served):
    _, banner = served
    assert "turntable: /dev/pts/" in banner and "autocollimator: /dev/pts/" in banner
    db = cantools.database.load_file(str(wire_file("sensor_boards.dbc")))
    board_ids = {m.frame_id: m for m in db.messages}
    network = canopen.Network()
    network.connect(interface="socketcan", channel="vcan0")
    sensors = can.Bus(interface="socketcan", channel="vcan1")
    heartbeats, boards = set(), {}
    for node_id in (1, 2, 3):
        network.subscribe(0x700 + node_id, lambda cob_id, data, ts: heartbeats.add(cob_id))
    try:
        for node_id in (1, 2, 3):  # heartbeat producer off by default (EDS): switch it on by SDO
            node = network.add_node(node_id, str(wire_file("amplifier.eds")))
            node.sdo[0x1017].raw = 100
        for k in range(1, 301):  # 300 SYNCs = 300 ms of the rig's virtual time: three heartbeat periods
            counter = bytes([(k - 1) % 240 + 1])
            network.send_message(0x80, counter)
            sensors.send(can.Message(arbitration_id=0x80, data=counter, is_extended_id=False))
            got, end = 0, time.monotonic() + 2.0
            while got < 3 and time.monotonic() < end:
                msg = sensors.recv(0.2)
                if msg is not None and msg.arbitration_id in board_ids:
                    boards[msg.arbitration_id] = board_ids[msg.arbitration_id].decode(msg.data)
                    got += 1
        time.sleep(0.2)
    finally:
        network.disconnect()
        sensors.shutdown()
    assert heartbeats == {0x701, 0x702, 0x703}
    assert len(boards) == 3
    for decoded in boards.values():
        assert len(decoded) >= 3  # rate, angle, counter and status signals decoded from our DBC


def test_wall_clock_devices_answer_a_master_that_waits_for_heartbeats_before_any_sync():
    """`sim serve` (default `--clock wall`): a plain canopen master that, like canopen's BaseNode402
    examples, waits for each node's heartbeat before it starts SYNC hears them (no SYNC is ever
    sent here), and a plain pyserial client gets the autocollimator's continuous stream."""
    import re

    import serial

    proc = subprocess.Popen([sys.executable, "-m", "arssp_hil", "sim", "serve", "--profile", "vcan"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    network = canopen.Network()
    try:
        banner = []
        for line in proc.stdout:
            banner.append(line)
            if "serving until Ctrl-C" in line:
                break
        assert "clock wall" in banner[0], banner
        network.connect(interface="socketcan", channel="vcan0")
        for node_id in (1, 2, 3):
            node = network.add_node(node_id, str(wire_file("amplifier.eds")))
            node.sdo.RESPONSE_TIMEOUT = 10.0  # canopen's 0.3 s default is for hardware, not an emulated VM
            node.sdo[0x1017].raw = 100  # heartbeat producer on (off in the EDS), by SDO
            assert node.nmt.wait_for_heartbeat(timeout=60) == "PRE-OPERATIONAL"
        path = re.search(r"autocollimator: (/dev/pts/\d+)", "".join(banner)).group(1)
        lines = []
        with serial.Serial(path, 115200, timeout=0.5) as port:
            port.write(b"a\r")
            deadline = time.monotonic() + 120
            while len(lines) < 5 and time.monotonic() < deadline:
                line = port.readline()
                if line.endswith(b"\n"):
                    lines.append(line.split())
            port.write(b"s\r")
        assert len(lines) == 5 and all(f[0] == b"2" for f in lines)
    finally:
        network.disconnect()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(120) == 0
