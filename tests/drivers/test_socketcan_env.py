"""The SocketCAN environment the driver suite relies on: vcan0 and vcan1 exist, carry frames between
two buses, stay separate buses, and have the txqueuelen that avoids ENOBUFS (SPEC §11).

Skipped where /sys/class/net/vcan0 is absent; tools/vcan-vm runs these inside a VM that has vcan.
"""

from pathlib import Path

import can
import pytest

CHANNELS = ("vcan0", "vcan1")
SYS_NET = Path("/sys/class/net")

pytestmark = [
    pytest.mark.socketcan,
    pytest.mark.skipif(not (SYS_NET / "vcan0").exists(), reason="no vcan0 here (run tools/vcan-vm)"),
]


def _bus(channel: str) -> can.BusABC:
    return can.Bus(interface="socketcan", channel=channel)


@pytest.mark.parametrize("channel", CHANNELS)
def test_a_frame_sent_on_one_bus_arrives_on_another_bus_of_the_same_interface(channel):
    sent = can.Message(arbitration_id=0x181, data=bytes([1, 2, 3, 4, 5, 6, 7, 8]), is_extended_id=False)
    with _bus(channel) as tx, _bus(channel) as rx:
        tx.send(sent)
        got = rx.recv(timeout=2.0)
    assert got is not None, f"{channel}: no frame within 2 s"
    assert (got.arbitration_id, bytes(got.data), got.channel) == (0x181, sent.data, channel)


def test_vcan0_and_vcan1_are_separate_buses():
    with _bus("vcan0") as tx, _bus("vcan1") as other, _bus("vcan0") as same:
        tx.send(can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False))
        assert same.recv(timeout=2.0) is not None, "vcan0: the frame did not arrive on vcan0"
        assert other.recv(timeout=0.2) is None, "vcan1 received a frame sent on vcan0"


@pytest.mark.parametrize("channel", CHANNELS)
def test_txqueuelen_is_large_enough_for_bursts(channel):
    qlen = int((SYS_NET / channel / "tx_queue_len").read_text())
    assert qlen >= 1000, f"{channel}: txqueuelen {qlen}; run `ip link set {channel} txqueuelen 1000`"
