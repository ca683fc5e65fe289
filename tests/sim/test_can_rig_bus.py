"""The in-process rig's bus `arssp_rig`: a python-can interface found by its entry point, delivering
each frame inside `send` — to a receiver in the sender's thread or into the queue — so the bench
reads a whole cycle with no wait and no receive thread."""

import threading
import uuid

import can
import numpy as np
import pytest

from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.model.base_motion import Still
from arssp_hil.model.plant import Plant, PlantParams
from arssp_hil.sim.can_rig import CanRig
from arssp_hil.sim.rig_bus import RigBus


@pytest.fixture
def channel():
    return f"rig-{uuid.uuid4().hex[:8]}"


def _frame(can_id, data=b"\x01"):
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def test_any_python_can_tool_opens_it_by_interface_name(channel):
    with can.Bus(interface="arssp_rig", channel=channel) as a, can.Bus(interface="arssp_rig", channel=channel) as b:
        assert isinstance(a, RigBus) and RigBus.SYNCHRONOUS
        assert {"interface": "arssp_rig", "channel": channel} in can.detect_available_configs(["arssp_rig"])
        a.send(_frame(0x181, b"\xAA\xBB"))
        got = b.recv(0)  # already there: delivered inside send
        assert (got.arbitration_id, bytes(got.data), got.is_rx, got.channel) == (0x181, b"\xAA\xBB", True, channel)
        assert a.recv(0) is None  # no echo of its own frames
        assert b.recv(0.01) is None


def test_a_receiver_gets_each_frame_in_the_senders_thread_and_may_answer_at_once(channel):
    with RigBus(channel) as master, RigBus(channel) as device:
        seen = []

        def answer(msg):
            seen.append(threading.current_thread())
            device.send(_frame(0x580 + 1, msg.data))  # an SDO-like reply from inside the delivery

        device.deliver_to(answer)
        request = _frame(0x601, b"\x40\x00\x10\x00")
        master.send(request)
        reply = master.recv(0)
        assert seen == [threading.current_thread()]
        assert reply.arbitration_id == 0x581 and bytes(reply.data) == b"\x40\x00\x10\x00"
        request.data[0] = 0x23  # the receiver got a copy: the sender may reuse its message
        device.deliver_to(None)
        master.send(_frame(0x602))
        assert device.recv(0).arbitration_id == 0x602


@pytest.mark.parametrize("sent", [
    can.Message(arbitration_id=0x181, data=b"\x01\x02", is_extended_id=False, timestamp=5.0),
    can.Message(arbitration_id=0x1ABCDEF0, data=bytearray(8), is_extended_id=True, dlc=8),
    can.Message(arbitration_id=0x601, is_remote_frame=True, dlc=4, is_extended_id=False),
    can.Message(arbitration_id=0, is_error_frame=True, data=b"\x04"),
    can.Message(arbitration_id=0x7E0, data=bytes(range(12)), is_fd=True, bitrate_switch=True,
                error_state_indicator=True, is_extended_id=False),
], ids=["data", "extended", "remote", "error", "fd"])
def test_a_delivered_frame_is_python_cans_copy_with_the_receivers_channel_and_time(channel, sent):
    """What the receiving end gets equals copy.copy of the sent frame with its channel, is_rx and
    timestamp set (python-can's own copy); the sender's frame is left as it was."""
    import copy

    before = copy.copy(sent)
    with RigBus(channel) as a, RigBus(channel) as b:
        a.send(sent)
        got = b.recv(0)
    expected = copy.copy(sent)
    expected.channel, expected.is_rx, expected.timestamp = channel, True, got.timestamp
    slots = [s for s in can.Message.__slots__ if s != "__weakref__"]
    assert {s: getattr(got, s) for s in slots} == {s: getattr(expected, s) for s in slots}
    assert type(got.data) is bytearray
    assert {s: getattr(sent, s) for s in slots} == {s: getattr(before, s) for s in slots}


def test_filters_and_shutdown_behave_as_for_any_bus(channel):
    a = RigBus(channel)
    b = RigBus(channel, can_filters=[{"can_id": 0x181, "can_mask": 0x7FF}])
    a.send(_frame(0x180))
    a.send(_frame(0x181))
    assert b.recv(0).arbitration_id == 0x181 and b.recv(0) is None
    b.shutdown()
    a.send(_frame(0x181))  # nobody left on the channel but the sender: nothing to deliver
    a.shutdown()
    with pytest.raises(can.CanOperationError, match="shut down"):
        a.send(_frame(0x181))
    assert {"interface": "arssp_rig", "channel": channel} not in RigBus._detect_available_configs()


@pytest.mark.parametrize("can_interface", ["arssp_rig"])
def test_every_frame_of_a_cycle_is_queued_when_the_sync_send_returns(can_profile):
    """On the rig bus the twins step the plant and answer inside the bench's SYNC send: a collect
    that waits for nothing (timeout 0) has all six frames, cycle after cycle, and no Notifier runs."""
    with CanRig(can_profile, Plant(PlantParams.from_profile(can_profile), Still())), \
            BenchCan(can_profile) as bench:
        bench.start()
        for _ in range(50):
            sample = bench.collect(bench.sync(), timeout_s=0.0)
            assert sample.missing == ()
            bench.send_voltages(np.array([1.0, -1.0, 0.5]))
        assert bench.actuators.notifier is None and bench.sensors.notifier is None
        assert not [t.name for t in threading.enumerate() if t.name.startswith("Notifier")]
        assert bench.counters["missed_frames"] == 0 and bench.counters["frames_rx"] >= 300
