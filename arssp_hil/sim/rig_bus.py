"""`RigBus`: the in-process rig's CAN bus, a python-can interface that delivers inside `send`.

Registered as python-can interface `arssp_rig` (entry point `can.interface` in pyproject.toml), so
`can.Bus(interface="arssp_rig", channel="arssp-actuators")` works for any python-can tool. Like
python-can's `virtual` interface, every bus opened on a channel name in this process sees every
frame another bus on that channel sends (the bench side and the twins' side are two such buses);
unlike it, there is no receive thread: `send` hands a copy of the frame to each other bus before it
returns — to the receiver that bus was given with `deliver_to` (called in the sender's thread), or
else into its queue for `recv`. So when the bench's SYNC `send` returns, the twins have already
stepped the plant and every frame of the cycle has reached the bench (its receiver, or its queue):
lockstep needs no wall-clock deadline to know that nothing more is coming (`SYNCHRONOUS`).

Delivered copies carry the receiving bus's channel name, `is_rx` and a `time.time()` timestamp
(the CAN log restamps them in bench time in lockstep). A bus is thread-safe; a receiver may send
from inside its call (a twin answering an SDO request does), which delivers on at once.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import can

_channels: dict[str, tuple["RigBus", ...]] = {}  # replaced, never changed in place: `send` iterates it
_channels_lock = threading.Lock()


class RigBus(can.BusABC):
    """One end on rig channel `channel` (any name; buses on the same name see each other)."""

    SYNCHRONOUS = True  # frames reach the other ends inside `send` (CanChannel reads this)

    def __init__(self, channel: str = "arssp-rig", can_filters=None, receive_own_messages: bool = False,
                 **kwargs):
        self.channel_id = str(channel)
        self.channel_info = f"arssp_rig channel {self.channel_id!r}"
        self.receive_own_messages = receive_own_messages
        self._queue: deque[can.Message] = deque()
        self._ready = threading.Condition()
        self._receiver = None
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)
        with _channels_lock:
            _channels[self.channel_id] = (*_channels.get(self.channel_id, ()), self)

    def deliver_to(self, receiver) -> None:
        """Hand every frame for this bus to `receiver(msg)` in the sender's thread; None: queue
        them for `recv` again. Frames already queued stay queued."""
        self._receiver = receiver

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info}: the bus is shut down")
        stamp = time.time()
        for peer in _channels.get(self.channel_id, ()):
            if peer is not self or self.receive_own_messages:
                peer._take(msg, stamp)

    def _take(self, msg: can.Message, stamp: float) -> None:
        frame = _received(msg, stamp, self.channel_id)
        receiver = self._receiver
        if receiver is not None:
            if self._filters is None or self._matches_filters(frame):  # None: no filters set
                receiver(frame)
            return
        with self._ready:
            self._queue.append(frame)
            self._ready.notify()

    def _recv_internal(self, timeout: float | None):
        """The oldest queued frame that passes the filters (filtered here: a `recv(0)` must not
        stop at a frame the filters drop while a matching one waits behind it)."""
        with self._ready:
            if not self._queue and timeout != 0:
                self._ready.wait_for(lambda: self._queue or self._is_shutdown, timeout)
            while self._queue:
                frame = self._queue.popleft()
                if self._matches_filters(frame):
                    return frame, True
            return None, True

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        with _channels_lock:
            peers = tuple(peer for peer in _channels.get(self.channel_id, ()) if peer is not self)
            if peers:
                _channels[self.channel_id] = peers
            else:
                _channels.pop(self.channel_id, None)
        super().shutdown()
        with self._ready:
            self._ready.notify_all()

    @staticmethod
    def _detect_available_configs():
        """The rig channels open in this process (each can take another bus)."""
        with _channels_lock:
            return [{"interface": "arssp_rig", "channel": name} for name in _channels]


_new_message = can.Message.__new__


def _received(msg: can.Message, stamp: float, channel: str) -> can.Message:
    """The copy of `msg` a receiving bus hands on, as received on `channel` at `stamp`: the fields
    `Message.__copy__` copies (the data bytearray shared, as there), set directly — without the
    keyword `__init__`, a third of the cost, 11 frames a cycle."""
    frame = _new_message(can.Message)
    frame.timestamp, frame.channel, frame.is_rx = stamp, channel, True
    frame.arbitration_id, frame.is_extended_id, frame.dlc = msg.arbitration_id, msg.is_extended_id, msg.dlc
    frame.is_remote_frame, frame.is_error_frame, frame.is_fd = msg.is_remote_frame, msg.is_error_frame, msg.is_fd
    data = msg.data
    frame.data = data if type(data) is bytearray else bytearray(data)  # as Message.__init__ makes it
    frame.bitrate_switch = msg.bitrate_switch
    frame.error_state_indicator = msg.error_state_indicator
    return frame
