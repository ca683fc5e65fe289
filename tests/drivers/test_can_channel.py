"""CanChannel against each bus interface: one reader per bus (a Notifier, or none on the synchronous
rig bus; the caller's thread after `take`), fan-out by ID, errors counted and surfaced, ENOBUFS
typed, the CAN log readable by can.LogReader, nothing left running."""

import errno
import queue
import threading

import can
import pytest

from arssp_hil.drivers.can_channel import CandumpWriter, CanChannel, CanopenNetwork, CanRecorder
from arssp_hil.drivers.can_errors import CanBusError, TxBufferFull

pytestmark = pytest.mark.usefixtures("no_can_threads_left")


@pytest.fixture
def pair(can_profile):
    cfg = can_profile["devices"]["can"]["actuators"]
    a = CanChannel("a", cfg["interface"], cfg["channel"], cfg["bitrate"])
    b = CanChannel("b", cfg["interface"], cfg["channel"], cfg["bitrate"])
    yield a, b
    a.close()
    b.close()


def _frame(can_id, data=b"\x01"):
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def _wait(q, n=1, timeout_s=2.0):
    return [q.get(timeout=timeout_s) for _ in range(n)]


def test_frames_fan_out_by_arbitration_id_to_every_registered_callback(pair):
    a, b = pair
    first, second, other = queue.Queue(), queue.Queue(), queue.Queue()
    b.subscribe(0x181, lambda m: first.put(bytes(m.data)))
    b.subscribe(0x181, lambda m: second.put(bytes(m.data)))
    b.subscribe(0x182, lambda m: other.put(bytes(m.data)))
    a.open(), b.open()
    a.send(_frame(0x181, b"\xAA"))
    a.send(_frame(0x182, b"\xBB"))
    assert _wait(first) == [b"\xAA"] and _wait(second) == [b"\xAA"] and _wait(other) == [b"\xBB"]
    assert first.empty() and other.empty()


def test_one_notifier_per_bus_even_with_canopen_attached(pair):
    a, _ = pair
    a.open()
    CanopenNetwork(a)
    if a.synchronous:  # the rig bus delivers in the sender's thread: no reader thread at all
        assert can.Notifier.find_instances(a.bus) == () and a.notifier is None
        return
    assert len(can.Notifier.find_instances(a.bus)) == 1
    with pytest.raises(ValueError):
        can.Notifier(a.bus, [])


def test_a_taken_channel_is_read_in_the_callers_thread_and_hands_back_what_it_left(pair):
    """Cyclic phase: no Notifier, the frames reach the callbacks only through `read`, in the
    caller's thread; after `release` the rest (and what follows) reaches them without it."""
    a, b = pair
    got = []
    b.subscribe(0x181, lambda m: got.append((bytes(m.data), threading.current_thread())))
    a.open(), b.open()
    b.take()
    assert b.notifier is None and can.Notifier.find_instances(b.bus) == ()
    if b.synchronous:
        pytest.skip("the rig bus dispatches inside the sender's send: the next test")
    for i in range(3):
        a.send(_frame(0x181, bytes([i])))
    assert b.read(2.0) is not None and b.read(2.0) is not None
    assert got == [(b"\x00", threading.current_thread()), (b"\x01", threading.current_thread())]
    b.release()
    a.send(_frame(0x181, b"\x03"))
    deadline = threading.Event()
    for _ in range(200):
        if len(got) == 4:
            break
        deadline.wait(0.01)
    assert [data for data, _ in got] == [b"\x00", b"\x01", b"\x02", b"\x03"]


def test_a_taken_rig_channel_dispatches_inside_the_senders_send():
    """The in-process rig bus (synchronous): in the cyclic phase too, each frame reaches the callbacks
    before the sender's `send` returns, in the sender's thread — the loop's own, for the frames the
    twins send in answer to its SYNC — and nothing is left for `read`. (Buses with receive threads
    queue for `read` instead: the test above.)"""
    a = CanChannel("a", "arssp_rig", "dispatch-test", 1_000_000)
    b = CanChannel("b", "arssp_rig", "dispatch-test", 1_000_000)
    try:
        a.open(), b.open()
        assert b.synchronous
        got = []
        b.subscribe(0x181, lambda m: got.append((bytes(m.data), threading.current_thread())))
        b.take()
        a.send(_frame(0x181, b"\x00"))
        assert got == [(b"\x00", threading.current_thread())] and b.read(0) is None
        sender = threading.Thread(target=a.send, args=(_frame(0x181, b"\x01"),))
        sender.start()
        sender.join()
        assert got[1] == (b"\x01", sender)
    finally:
        a.close()
        b.close()


def test_a_failing_callback_is_counted_and_does_not_starve_the_others(pair):
    a, b = pair
    got = queue.Queue()

    def broken(msg):
        raise RuntimeError("listener bug")

    b.subscribe(0x300, broken)
    b.subscribe(0x300, lambda m: got.put(m.arbitration_id))
    a.open(), b.open()
    a.send(_frame(0x300))
    a.send(_frame(0x300))
    assert _wait(got, 2) == [0x300, 0x300]
    assert b.callback_errors == 2
    b.check()  # callback bugs are counted, not bus failures


def test_a_receive_error_in_the_callers_thread_is_a_typed_error(pair):
    a, b = pair
    a.open(), b.open()
    b.take()

    def broken(timeout=None):
        raise can.CanOperationError("controller went bus-off")

    b.bus.recv = broken
    with pytest.raises(CanBusError, match="CAN channel b .*receive failed.*bus-off"):
        b.read(0.1)


def test_a_receive_error_is_kept_and_raised_by_check_while_frames_keep_flowing(pair):
    a, b = pair
    got = queue.Queue()
    b.subscribe(0x301, lambda m: got.put(m.arbitration_id))
    a.open(), b.open()
    if b.synchronous:
        pytest.skip("the rig bus has no receive thread (its errors are raised by read)")
    real_recv, failed = b.bus.recv, threading.Event()

    def recv_once_broken(timeout=None):
        if not failed.is_set():
            failed.set()
            raise can.CanOperationError("controller went bus-off")
        return real_recv(timeout)

    b.bus.recv = recv_once_broken
    assert failed.wait(2.0)
    a.send(_frame(0x301))
    assert _wait(got) == [0x301]
    with pytest.raises(CanBusError, match="CAN channel b .*bus-off"):
        b.check()


def test_enobufs_on_send_is_counted_and_raised_as_tx_buffer_full(pair):
    a, _ = pair
    a.open()

    def full(msg, timeout=None):
        raise can.CanOperationError("Failed to transmit: No buffer space available", errno.ENOBUFS)

    a.bus.send = full
    with pytest.raises(TxBufferFull, match="ENOBUFS.*txqueuelen"):
        a.send(_frame(0x80))
    assert (a.tx_overruns, a.tx_frames) == (1, 0)


def test_sending_on_a_closed_channel_is_a_typed_error(pair):
    a, _ = pair
    with pytest.raises(CanBusError, match="CAN channel a: not open"):
        a.send(_frame(0x80))


def test_the_recorded_can_log_reads_back_with_every_frame_in_both_directions(pair, tmp_path):
    a, b = pair
    recorder = CanRecorder(tmp_path / "can.log")
    a.recorder = b.recorder = recorder
    got = queue.Queue()
    b.subscribe(0x200, got.put)
    a.open(), b.open()
    sent = [_frame(0x200, bytes([i, i + 1])) for i in range(5)]
    for msg in sent:
        a.send(msg)
    _wait(got, 5)
    a.close(), b.close()
    recorder.close()
    frames = list(can.LogReader(tmp_path / "can.log"))
    assert len(frames) == 10 == recorder.frames
    assert sorted((f.is_rx, bytes(f.data)) for f in frames) == sorted(
        [(False, bytes([i, i + 1])) for i in range(5)] + [(True, bytes([i, i + 1])) for i in range(5)])
    assert {f.arbitration_id for f in frames} == {0x200}


def test_the_candump_log_is_byte_for_byte_python_cans_own(tmp_path):
    """CandumpWriter's one-line format for the common frame writes what python-can's writer does,
    and every other kind of frame goes to python-can's code."""
    def frame(**kw):
        return can.Message(**{"timestamp": 2.5, "arbitration_id": 0x181, "data": b"\x01\xAB",
                              "is_extended_id": False, "channel": "arssp-actuators", **kw})

    frames = [frame(), frame(is_rx=False), frame(timestamp=3.000001, data=b""),
              frame(arbitration_id=0x18FF00AB, is_extended_id=True), frame(timestamp=1.0),
              frame(timestamp=None), frame(channel=None), frame(channel=0), frame(channel="1"),
              frame(is_remote_frame=True, data=b"", dlc=2), frame(is_error_frame=True),
              frame(is_fd=True, bitrate_switch=True, data=bytes(range(12))), frame(timestamp=4.0, data=bytes(8)),
              frame(channel="arssp-sensors", timestamp=4.5), frame(channel="1"), frame(is_extended_id=True),
              frame(timestamp=5.0, is_rx=False, data=b"\xff" * 8)]  # the heads each writer composes once
    from_zero = [frame(timestamp=0.0), frame(timestamp=0.0), frame(timestamp=-0.0), frame(timestamp=0.0),
                 frame(timestamp=1e-3), frame(timestamp=1e-3, is_rx=False)]  # signed zeros print apart
    for frames in (frames, from_zero):
        for cls, name in ((CandumpWriter, "ours.log"), (can.CanutilsLogWriter, "python-can.log")):
            writer = cls(tmp_path / name, channel="vcan9")
            for msg in frames:
                writer.on_message_received(msg)
            writer.stop()
        ours, theirs = ((tmp_path / n).read_bytes() for n in ("ours.log", "python-can.log"))
        assert ours == theirs and ours.count(b"\n") == len(frames)


def test_echo_round_trip_keeps_every_frame_and_its_order(pair):
    """300 frames out, each echoed back by the peer: every echo arrives, in order, with its payload.
    (The round-trip time is measured by tools/benchmark, not here.)"""
    a, b = pair
    echo = queue.Queue()
    b.subscribe(0x101, lambda m: b.send(_frame(0x581, m.data)))
    a.subscribe(0x581, echo.put)
    a.open(), b.open()
    payloads = []
    for i in range(300):
        a.send(_frame(0x101, bytes([i & 0xFF, i >> 8])))
        payloads.append(bytes(echo.get(timeout=5.0).data))
    assert payloads == [bytes([i & 0xFF, i >> 8]) for i in range(300)]
    assert echo.empty()
