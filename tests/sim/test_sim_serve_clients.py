"""`arssp-hil sim serve --profile vcan` in one process on udp_multicast groups of the test's own, plain
python-can, canopen, cantools and pyserial clients in this one (not our driver code): they see the
amplifiers' heartbeats, send SYNC, get the board frames and the autocollimator's stream."""

import time

import can
import canopen
import cantools

from arssp_hil.drivers.files import path as wire_file
from sim_serve import udp_channels

def test_second_process_sees_heartbeats_and_board_frames(sim_serve):
    served = sim_serve("vcan", *udp_channels(), clock="sync")
    assert set(served.ports) == {"turntable", "autocollimator"}
    db = cantools.database.load_file(str(wire_file("sensor_boards.dbc")))
    board_ids = {m.frame_id: m for m in db.messages}
    network = canopen.Network()
    network.connect(**served.bus_config("actuators"))
    sensors = can.Bus(**served.bus_config("sensors"))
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


def test_wall_clock_devices_answer_a_master_that_waits_for_heartbeats_before_any_sync(sim_serve):
    """`sim serve` (default `--clock wall`): a plain canopen master that, like canopen's BaseNode402
    examples, waits for each node's heartbeat before it starts SYNC hears them (no SYNC is ever
    sent here), and a plain pyserial client gets the autocollimator's continuous stream."""
    import serial

    served = sim_serve("vcan", *udp_channels())
    assert "clock wall" in served.banner.splitlines()[0], served.banner
    network = canopen.Network()
    network.connect(**served.bus_config("actuators"))
    try:
        for node_id in (1, 2, 3):
            node = network.add_node(node_id, str(wire_file("amplifier.eds")))
            node.sdo.RESPONSE_TIMEOUT = 10.0  # canopen's 0.3 s default is for hardware, not a loaded host
            node.sdo[0x1017].raw = 100  # heartbeat producer on (off in the EDS), by SDO
            assert node.nmt.wait_for_heartbeat(timeout=60) == "PRE-OPERATIONAL"
        lines = []
        with serial.Serial(served.ports["autocollimator"], 115200, timeout=0.5) as port:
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
