"""`devices.can.<role>.bus_kwargs`: python-can bus keywords per channel, validated, passed to
`can.Bus`, and part of what makes two channels one bus."""

import time

import can
import pytest

from arssp_hil.drivers.can_channel import bus_key, profile_channel
from arssp_hil.drivers.can_errors import CanBusError
from arssp_hil.drivers.can_load import check_bus_load
from arssp_hil.errors import ProfileError
from arssp_hil.profile import load_profile
from peers.udp import unique_group


def problems(*sets):
    with pytest.raises(ProfileError) as info:
        load_profile("sim", list(sets))
    return info.value.problems


def test_bus_kwargs_are_validated_with_their_path():
    assert problems("devices.can.actuators.bus_kwargs=[1]") == [
        "devices.can.actuators.bus_kwargs: expected a mapping of python-can bus keywords, got [1]"]
    assert problems("devices.can.sensors.bus_kwargs={port: [1, 2]}") == [
        "devices.can.sensors.bus_kwargs.port: expected a string, number or true/false, got [1, 2]"]
    assert problems("devices.can.sensors.bus_kwargs={channel: x}") == [
        "devices.can.sensors.bus_kwargs.channel: set it on the channel itself, not in bus_kwargs"]
    assert problems("devices.can.sensors.bus_kwargs={2x: 1}") == [
        "devices.can.sensors.bus_kwargs: '2x' is not a keyword name"]


def test_bus_kwargs_reach_the_bus_and_tell_buses_apart():
    group, port = unique_group()
    cfg = {"interface": "udp_multicast", "channel": group, "bitrate": 1_000_000,
           "bus_kwargs": {"port": port, "hop_limit": 1}}
    channel = profile_channel("actuators", cfg).open()
    try:
        with can.Bus(interface="udp_multicast", channel=group, port=port) as listener:
            channel.send(can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False))
            msg = listener.recv(2.0)
        assert (msg.arbitration_id, bytes(msg.data)) == (0x123, b"\x01\x02")
    finally:
        channel.close()
    other = {**cfg, "bus_kwargs": {"port": port + 1}}
    assert bus_key(cfg) != bus_key(other)
    assert bus_key(cfg) == bus_key({**cfg, "bus_kwargs": dict(reversed(cfg["bus_kwargs"].items()))})


def test_two_roles_on_one_group_but_different_ports_are_two_buses_for_the_load_check():
    sets = ["devices.can.actuators.interface=udp_multicast", "devices.can.sensors.interface=udp_multicast",
            "devices.can.actuators.channel=239.1.1.1", "devices.can.sensors.channel=239.1.1.1"]
    with pytest.raises(ProfileError, match="put actuators and sensors on separate channels"):
        check_bus_load(load_profile("sim", sets).data)
    data = load_profile("sim", [*sets, "devices.can.actuators.bus_kwargs={port: 43200}"]).data
    assert max(check_bus_load(data).values()) < 0.8


def test_a_udp_multicast_channel_drops_the_echo_of_its_own_frames_only():
    group, port = unique_group()
    cfg = {"interface": "udp_multicast", "channel": group, "bitrate": 1_000_000, "bus_kwargs": {"port": port}}
    channel = profile_channel("sensors", cfg).open()
    seen = []
    channel.on_unrouted(lambda msg: seen.append((msg.arbitration_id, bytes(msg.data))))
    try:
        channel.take()
        with can.Bus(interface="udp_multicast", channel=group, port=port) as other:
            channel.send(can.Message(arbitration_id=0x110, data=b"\x00", is_extended_id=False))
            other.send(can.Message(arbitration_id=0x101, data=b"\x07", is_extended_id=False))
            channel.send(can.Message(arbitration_id=0x110, data=b"\x00", is_extended_id=False))
            end = time.monotonic() + 2.0
            while len(seen) < 1 and time.monotonic() < end:
                channel.read(0.1)
            while channel.read(0.2) is not None:
                pass
    finally:
        channel.close()
    assert seen == [(0x101, b"\x07")]
    assert channel.rx_frames == 1 and channel.tx_frames == 2


def test_the_udp_profile_puts_each_channel_on_a_group_and_port_of_its_own():
    data = load_profile("udp").data
    act, sen = data["devices"]["can"]["actuators"], data["devices"]["can"]["sensors"]
    assert act["interface"] == sen["interface"] == "udp_multicast"
    assert bus_key(act) != bus_key(sen) and act["bus_kwargs"]["port"] != sen["bus_kwargs"]["port"]
    assert data["backend"] == "external" and max(check_bus_load(data).values()) < 0.8


def test_a_keyword_the_interface_does_not_take_is_one_line_naming_the_channel():
    group, port = unique_group()
    cfg = {"interface": "udp_multicast", "channel": group, "bitrate": 1_000_000,
           "bus_kwargs": {"port": port, "receive_own_messages": True}}
    with pytest.raises(CanBusError, match=r"CAN channel sensors \(udp_multicast:239\.[0-9.]+\): cannot open: "
                                          "receiving own messages is not yet implemented"):
        profile_channel("sensors", cfg).open()
