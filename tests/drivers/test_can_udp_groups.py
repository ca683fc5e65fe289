"""udp_multicast channels on one UDP port but different groups do not hear each other: Linux
delivers every group joined on a port to each socket bound to it unless IP_MULTICAST_ALL is off,
so two benches (or two tests) whose ports coincide would take each other's heartbeats and PDOs."""

import sys
import time

import can
import pytest

from peers.udp import unique_group

from arssp_hil.drivers.can_channel import CanChannel


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="IP_MULTICAST_ALL is Linux's")
def test_a_channel_hears_only_its_own_group_on_a_shared_port():
    (group_a, port), (group_b, _) = unique_group(), unique_group()
    ours = CanChannel("ours", "udp_multicast", group_a, 1_000_000, port=port).open()
    try:
        with can.Bus(interface="udp_multicast", channel=group_b, port=port) as other, \
                can.Bus(interface="udp_multicast", channel=group_a, port=port) as same:
            ours.take()   # this thread reads the bus from here on
            other.send(can.Message(arbitration_id=0x77F, data=[5], is_extended_id=False))
            same.send(can.Message(arbitration_id=0x123, data=[1], is_extended_id=False))
            end, ids = time.monotonic() + 2.0, []
            while time.monotonic() < end and 0x123 not in ids:
                msg = ours.bus.recv(timeout=0.1)
                if msg is not None:
                    ids.append(msg.arbitration_id)
    finally:
        ours.close()
    assert 0x123 in ids, "the channel's own group was not heard"
    assert 0x77F not in ids, "a frame of another group on the same port reached the channel"
