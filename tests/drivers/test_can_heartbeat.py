"""The bench's wall-clock heartbeat (drivers/can_heartbeat.py) against the independent drive in
another process: it keeps the drive's heartbeat consumer satisfied while the caller's thread does
nothing, and the consumer trips (EMCY 0x8130, FAULT) once it stops."""

import struct
import time

import can
import pytest

from arssp_hil.drivers.can_channel import profile_channel
from arssp_hil.drivers.can_heartbeat import HeartbeatProducer
from peers.process import DrivePeer, sdo


def test_heartbeat_frames_and_stop():
    channel = profile_channel("actuators", {"interface": "virtual", "channel": f"hb-{id(object())}",
                                            "bitrate": 1_000_000})
    channel.open()
    with can.Bus(interface="virtual", channel=channel.channel) as listener:
        producer = HeartbeatProducer(channel, 0x7F, 0.01).start()
        frames = [listener.recv(2.0) for _ in range(3)]
        producer.stop()
        while listener.recv(0.05) is not None:  # what was in flight when it stopped
            pass
        after = listener.recv(0.1)
    channel.close()
    assert [(f.arbitration_id, bytes(f.data)) for f in frames] == [(0x77F, b"\x05")] * 3
    assert after is None and producer.sent >= 3 and producer.send_errors == 0
    with pytest.raises(ValueError):
        HeartbeatProducer(channel, 0x7F, 0.0)


def test_wall_clock_heartbeat_keeps_a_drive_consumer_alive_while_the_loop_stalls(tmp_path):
    with DrivePeer(tmp_path, nodes=(4,)) as peer:
        cfg = {"interface": "udp_multicast", "channel": peer.group, "bitrate": 1_000_000,
               "bus_kwargs": {"port": peer.port}}
        channel = profile_channel("actuators", cfg).open()
        with can.Bus(interface="udp_multicast", channel=peer.group, port=peer.port) as bus:
            assert sdo(bus, 4, 0x1016, 1, struct.pack("<I", 0x7F << 16 | 500))[0] == 0x60
            for controlword in (0x06, 0x07, 0x0F):
                assert sdo(bus, 4, 0x6040, 0, struct.pack("<H", controlword))[0] == 0x60
        producer = HeartbeatProducer(channel, 0x7F, 0.02).start()
        try:
            time.sleep(1.5)  # the caller's thread stalls: 75 periods, 3 consumer times
            alive = peer.state()["drives"]["4"]
        finally:
            producer.stop()
            channel.close()
        tripped = peer.wait_for(lambda s: s["drives"]["4"]["state"] == "FAULT",
                                "FAULT after the consumer timeout")["drives"]["4"]
    assert alive["state"] == "OPERATION ENABLED" and alive["heartbeat_consumer_timeouts"] == 0
    assert tripped["heartbeat_consumer_timeouts"] == 1 and 0x8130 in tripped["emcy_sent"]
