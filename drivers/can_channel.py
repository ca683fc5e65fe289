"""One owner per CAN bus: the `can.Bus`, who reads it when, fan-out by arbitration ID.

Design (python-can #716, #1667, #1865; SPEC §11): only one `recv` sees each frame, so exactly one
reader serves a bus at any time, and every frame it reads goes through the same dispatch: per-ID
callbacks (`subscribe`), whole-bus listeners (`add_listener`), and on the actuators channel
canopen's `MessageListener` through `CanopenNetwork`, a `canopen.Network` built on the channel's bus
that is never `connect()`ed (connect would start a Notifier of its own) and that sends through
`CanChannel.send` so every frame is counted and recorded. The reader is, by phase:

- acyclic (from `open()`, and again after `release()`): a `can.Notifier` thread — or, on a bus that
  delivers inside the sender's `send` (`SYNCHRONOUS`, the in-process rig's `RigBus`), no thread at
  all: the dispatch runs in the sender's thread. This serves canopen's blocking SDO client at
  start-up and shutdown.
- cyclic (after `take()`): the caller's thread — the control loop's — reads the bus itself
  (`read(timeout)`), the Notifier stopped (joined) first; frames queue in the bus meanwhile, none
  is lost across the hand-over. A `SYNCHRONOUS` bus keeps dispatching in the sender's thread: the
  cycle's frames are sent by the devices inside the loop's own SYNC and RPDO sends, so they are
  dispatched in the loop's thread before its `send` returns, with no queue to read.

Errors never kill a receive thread silently: callback exceptions are caught per callback and
counted; exceptions of the bus itself reach the error listener's `on_error` and are kept; `check()`
raises them as `CanBusError` in the caller's thread (`read` raises them at once). ENOBUFS on send is
counted and raised as `TxBufferFull` (SocketCAN's default txqueuelen 10 overflows at 1 kHz: `ip link
set vcanN txqueuelen 1000`).
"""

import errno
import logging
import os
import socket
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Callable

import can
import canopen

from arssp_hil.safe_files import create_fresh

from .can_errors import CanBusError, TxBufferFull

log = logging.getLogger(__name__)

FrameCallback = Callable[[can.Message], None]


def bus_key(cfg: dict) -> tuple:
    """What makes two profile channels (`devices.can.<role>`) one bus: interface, channel and the
    python-can bus keywords (`bus_kwargs`, e.g. udp_multicast's port)."""
    return cfg["interface"], str(cfg["channel"]), tuple(sorted(cfg.get("bus_kwargs", {}).items()))


# Linux's IP_MULTICAST_ALL / IPV6_MULTICAST_ALL (linux/in.h, linux/in6.h): with 1, the default, a
# socket receives the datagrams of every group any socket on the host joined on its port
_MULTICAST_ALL = ((socket.IPPROTO_IP, getattr(socket, "IP_MULTICAST_ALL", 49)),
                  (socket.IPPROTO_IPV6, getattr(socket, "IPV6_MULTICAST_ALL", 29)))


def hear_only_own_group(bus: can.BusABC) -> None:
    """A python-can udp_multicast bus receives only its own group's frames, not those of another
    group that shares its UDP port (Linux; elsewhere a no-op)."""
    if not sys.platform.startswith("linux"):
        return
    sock = socket.socket(fileno=os.dup(bus.fileno()))
    try:
        level, option = _MULTICAST_ALL[0] if sock.family == socket.AF_INET else _MULTICAST_ALL[1]
        sock.setsockopt(level, option, 0)
    finally:
        sock.close()


def profile_channel(name: str, cfg: dict, **kwargs) -> "CanChannel":
    """The `CanChannel` of profile channel `cfg`, its `bus_kwargs` passed on to `can.Bus`."""
    return CanChannel(name, cfg["interface"], cfg["channel"], int(cfg["bitrate"]), **kwargs,
                      **cfg.get("bus_kwargs", {}))


class CandumpWriter(can.CanutilsLogWriter):
    """python-can's candump writer with one line format for the common frame: a classic data frame
    on a named channel, in time order, written by a single f-string (python-can's composes each
    line in several steps: 3.4 → 2.1 µs a frame, 11 frames a cycle), its " channel ID#" part
    composed once per channel and ID and its "(seconds)" once per timestamp (in lockstep a cycle's
    frames share one). Every other frame — error, remote, FD, a numbered or missing channel, a
    timestamp going back — goes to python-can's own code; the bytes are the same either way
    (tests/drivers/test_can_channel.py)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._heads: dict[tuple, str] = {}  # (channel, ID, extended) -> " channel ID#" of a plain frame
        self._stamp = (None, "")  # the last timestamp and its "(seconds)"

    def on_message_received(self, msg: can.Message) -> None:
        t, last = msg.timestamp, self.last_timestamp
        if last is None or t is None or t < last or msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
            super().on_message_received(msg)
            return
        key = (msg.channel, msg.arbitration_id, msg.is_extended_id)
        head = self._heads.get(key)
        if head is None:
            channel = msg.channel
            if not isinstance(channel, str) or channel.isdigit():
                super().on_message_received(msg)
                return
            can_id = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
            head = self._heads[key] = f" {channel} {can_id}#"
        stamp, text = self._stamp
        if t != stamp or not t:  # 0.0 and -0.0 are equal but print differently
            text = f"({t:f})"
            self._stamp = (t, text)
        self.file.write(f"{text}{head}{msg.data.hex().upper()}{' R' if msg.is_rx else ' T'}\n")


LOG_FORMATS = {"candump": (".log", CandumpWriter), "blf": (".blf", can.BLFWriter),
               "asc": (".asc", can.ASCWriter)}  # --can-log: suffix and python-can writer


class CanRecorder:
    """The run's CAN log through a python-can writer (`fmt`: candump, blf or asc — `LOG_FORMATS`; each
    readable by `can.LogReader`), both directions.

    Shared by the channels of a run; thread-safe. Received frames are marked R, sent frames T. A write
    the disk refuses (from whichever thread) stops the log and is kept in `error` (an OSError) for the
    bench to raise; frames are then no longer logged. `clock` (None: each frame's own timestamp, the
    wall clock) stamps every frame instead — the bench's time in lockstep, so the log is the same
    bytes for the same run.
    """

    def __init__(self, path: str | Path, clock: Callable[[], float] | None = None, fmt: str = "candump"):
        self.path = Path(path)
        self.clock = clock
        # created here, never through a planted link, and below a held run directory relative to it
        self._writer = LOG_FORMATS[fmt][1](create_fresh(self.path, "wb" if fmt == "blf" else "w"))
        self._lock = threading.Lock()
        self.frames = 0
        self.error: OSError | None = None

    def record(self, msg: can.Message) -> None:
        with self._lock:
            if self._writer is not None:
                if self.clock is not None:
                    msg.timestamp = self.clock()
                try:
                    self._writer.on_message_received(msg)
                except OSError as exc:
                    self._fail(exc)
                    return
                self.frames += 1

    def _fail(self, exc: OSError) -> None:
        self.error = exc
        writer, self._writer = self._writer, None
        try:
            writer.stop()
        except OSError:
            pass

    def close(self) -> None:
        with self._lock:
            if self._writer is not None:
                try:
                    self._writer.stop()
                except OSError as exc:
                    self.error = exc
                self._writer = None


class _Echoes:
    """The frames a bus hands back to its own sender (python-can udp_multicast: every datagram
    loops back to the sending socket, `receive_own_messages` notwithstanding): each frame sent is
    dropped once when it comes back. Sound because every CAN ID has one sender; bounded to the
    last `MAX` frames sent."""

    INTERFACES = ("udp_multicast",)
    MAX = 4096

    def __init__(self):
        self._sent: deque = deque(maxlen=self.MAX)
        self._lock = threading.Lock()

    @staticmethod
    def _key(msg: can.Message) -> tuple:
        return msg.arbitration_id, msg.is_extended_id, bytes(msg.data)

    def expect(self, msg: can.Message) -> None:
        with self._lock:
            self._sent.append(self._key(msg))

    def take(self, msg: can.Message) -> bool:
        """Is `msg` the echo of a frame sent here (then it is forgotten)?"""
        key = self._key(msg)
        with self._lock:
            try:
                self._sent.remove(key)
            except ValueError:
                return False
        return True


class _Dispatcher(can.Listener):
    """Routes each received frame to the callbacks registered for its arbitration ID."""

    def __init__(self, owner: "CanChannel"):
        self.owner = owner

    def on_message_received(self, msg: can.Message) -> None:
        owner = self.owner
        if owner.echoes is not None and owner.echoes.take(msg):
            return
        owner.rx_frames += 1
        msg.is_rx = True  # SocketCAN marks frames looped back from local sockets as not rx
        if owner.recorder is not None:
            owner.recorder.record(msg)
        if msg.is_error_frame:
            owner.error_frames += 1
            return
        callbacks = owner._routes.get(msg.arbitration_id) or owner._default
        for callback in callbacks:
            try:
                callback(msg)
            except Exception as exc:  # one bad callback must not starve the others
                owner.callback_errors += 1
                owner.last_callback_error = exc
                log.exception("CAN channel %s: callback for 0x%X failed", owner.name, msg.arbitration_id)

    def on_error(self, exc: Exception) -> None:
        self.owner.bus_errors.append(exc)
        log.error("CAN channel %s: receive error: %s", self.owner.name, exc)

    def stop(self) -> None:
        """Nothing to release: the recorder is closed by its owner."""


class CanChannel:
    """One CAN bus and its one reader at a time; frames fan out by arbitration ID.

    `name` is the profile's channel name (``actuators``/``sensors``); `interface`, `channel` and
    `bitrate` go to `can.Bus`. Counters: `rx_frames`, `tx_frames`, `tx_overruns` (ENOBUFS),
    `error_frames`, `callback_errors`.
    """

    NOTIFIER_TIMEOUT_S = 0.05  # receive-thread poll: bounds how long close() waits for the thread
    HANDOVER_TIMEOUT_S = 30.0  # take(): the most to wait for the reader thread to finish its last
    # frame (normally one poll; a starved host, e.g. the emulated VM, can stall for seconds)

    def __init__(self, name: str, interface: str, channel: str, bitrate: int, *,
                 recorder: CanRecorder | None = None, **bus_kwargs):
        self.name, self.interface, self.channel, self.bitrate = name, interface, channel, bitrate
        self.recorder = recorder
        self._bus_kwargs = bus_kwargs
        self.echoes = _Echoes() if interface in _Echoes.INTERFACES else None
        self.bus: can.BusABC | None = None
        self.notifier: can.Notifier | None = None
        self._routes: dict[int, list[FrameCallback]] = {}
        self._default: list[FrameCallback] = []
        self._listeners: list[can.Listener] = []
        self._send_lock = threading.RLock()  # a synchronous bus may send again from inside a send
        self._dispatcher = _Dispatcher(self)
        self.taken = False  # the caller's thread reads the bus (cyclic phase)
        self.synchronous = False  # the open bus delivers each frame inside the sender's `send`
        self.rx_frames = self.tx_frames = self.tx_overruns = 0
        self.error_frames = self.callback_errors = 0
        self.last_callback_error: Exception | None = None
        self.bus_errors: list[Exception] = []

    def __repr__(self) -> str:
        return f"CanChannel({self.name!r}, {self.interface}:{self.channel})"

    def open(self) -> "CanChannel":
        """Create the bus and start serving it (acyclic phase)."""
        if self.bus is not None:
            return self
        try:
            self.bus = can.Bus(interface=self.interface, channel=self.channel, bitrate=self.bitrate,
                               **self._bus_kwargs)
        except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:  # TypeError: a bus_kwargs key
            raise CanBusError(f"CAN channel {self.name} ({self.interface}:{self.channel}): "
                              f"cannot open: {exc}") from exc
        if self.interface == "udp_multicast":
            hear_only_own_group(self.bus)
        self.synchronous = bool(getattr(self.bus, "SYNCHRONOUS", False))  # the in-process rig's bus
        self._serve()
        return self

    def _serve(self) -> None:
        if self.synchronous:
            self.bus.deliver_to(self._deliver)
        else:
            self.notifier = can.Notifier(self.bus, [self._dispatcher, *self._listeners],
                                         timeout=self.NOTIFIER_TIMEOUT_S)

    def _deliver(self, msg: can.Message) -> None:
        """Dispatch one received frame: routes, then every whole-bus listener."""
        self._dispatcher.on_message_received(msg)
        for listener in self._listeners:
            try:
                listener.on_message_received(msg)
            except Exception as exc:  # noqa: BLE001 - as the Notifier: one listener must not stop the bus
                self.callback_errors += 1
                self.last_callback_error = exc
                log.exception("CAN channel %s: listener %r failed", self.name, listener)

    def take(self) -> None:
        """Cyclic phase: from now the caller's thread reads the bus (`read`); the Notifier is stopped
        (its thread joined) so no frame has two readers. A synchronous bus goes on dispatching in
        the sender's thread (module doc). Idempotent."""
        if self.taken or self.bus is None:
            return
        if self.notifier is not None:
            self.notifier.stop(timeout=self.HANDOVER_TIMEOUT_S)
            if any(t.is_alive() for t in self.notifier._readers if isinstance(t, threading.Thread)):
                raise CanBusError(f"CAN channel {self.name} ({self.channel}): the receive thread did not "
                                  f"stop within {self.HANDOVER_TIMEOUT_S} s; the bus cannot be handed over")
            self.check()
            self.notifier = None
        self.taken = True

    def release(self) -> None:
        """Acyclic phase again: what the caller left unread and all that follows is served by a
        Notifier (or, synchronous, in the sender's thread). Idempotent."""
        if not self.taken or self.bus is None:
            return
        self.taken = False
        if not self.synchronous:
            self._serve()

    def read(self, timeout_s: float) -> can.Message | None:
        """Receive one frame in the caller's thread (cyclic phase: after `take`) within `timeout_s`
        (0: only one already there) and dispatch it (an echo of this channel's own frame is
        dropped, `_Echoes`); None if there was none. A bus error raises
        `CanBusError` here."""
        try:
            msg = self.bus.recv(timeout_s)
        except (can.CanError, OSError) as exc:
            raise CanBusError(f"CAN channel {self.name} ({self.channel}): receive failed: {exc}") from exc
        if msg is not None:
            self._deliver(msg)
        return msg

    def subscribe(self, arbitration_id: int, callback: FrameCallback) -> None:
        """Call `callback(msg)` (in whichever thread reads the bus) for every frame with this ID."""
        self._routes.setdefault(arbitration_id, []).append(callback)

    def on_unrouted(self, callback: FrameCallback) -> None:
        """Call `callback(msg)` for frames whose ID nobody subscribed (unknown IDs)."""
        self._default.append(callback)

    def add_listener(self, listener: can.Listener) -> None:
        """A listener that sees every frame (e.g. canopen's MessageListener)."""
        self._listeners.append(listener)
        if self.notifier is not None:
            self.notifier.add_listener(listener)

    def send(self, msg: can.Message) -> None:
        """Send one frame; count it and record it. ENOBUFS → `TxBufferFull`, other → `CanBusError`."""
        if self.bus is None:
            raise CanBusError(f"CAN channel {self.name}: not open")
        msg.channel = self.channel
        msg.is_rx = False
        with self._send_lock:
            if self.recorder is not None and self.synchronous:  # the answers arrive inside send:
                self._record_sent(msg)                          # log the cause first
            if self.echoes is not None:
                self.echoes.expect(msg)
            try:
                self.bus.send(msg)
            except can.CanError as exc:
                if self.echoes is not None:
                    self.echoes.take(msg)
                self._send_failed(msg, exc)
            self.tx_frames += 1
            if self.recorder is not None and not self.synchronous:
                self._record_sent(msg)

    def _send_failed(self, msg: can.Message, exc: can.CanError):
        """ENOBUFS → `TxBufferFull` (counted), any other error → `CanBusError`."""
        if isinstance(exc, can.CanOperationError) and exc.error_code == errno.ENOBUFS:
            self.tx_overruns += 1
            raise TxBufferFull(f"CAN channel {self.name} ({self.channel}): transmit queue "
                               f"full (ENOBUFS) sending 0x{msg.arbitration_id:X}; raise "
                               f"txqueuelen") from exc
        raise CanBusError(f"CAN channel {self.name}: send 0x{msg.arbitration_id:X} "
                          f"failed: {exc}") from exc

    def _record_sent(self, msg: can.Message) -> None:
        if self.recorder.clock is None:  # else the recorder stamps it
            msg.timestamp = time.time()
        self.recorder.record(msg)

    def check(self) -> None:
        """Raise `CanBusError` if the receive thread hit a bus error (python-can #1667/#1865)."""
        exc = self.bus_errors[0] if self.bus_errors else (
            self.notifier.exception if self.notifier is not None else None)
        if exc is not None:
            raise CanBusError(f"CAN channel {self.name} ({self.channel}): receive failed: {exc}") from exc

    def close(self) -> None:
        """Stop the Notifier (joins its thread) and shut the bus down. Idempotent."""
        if self.notifier is not None:
            self.notifier.stop(timeout=5 * self.NOTIFIER_TIMEOUT_S + 1.0)
            self.notifier = None
        if self.bus is not None:
            if self.synchronous:
                self.bus.deliver_to(None)
            self.bus.shutdown()
            self.bus = None
            self.synchronous = False


class CanopenNetwork(canopen.Network):
    """A `canopen.Network` riding on a `CanChannel`: no Notifier of its own, sends via the channel.

    Everything canopen sends is acyclic (SDO requests, NMT; the bench sends SYNC and PDOs on the
    channel itself), and its SDO client then blocks for an answer: so each send first hands the
    channel back to a reader (`release`), whoever calls canopen (a driver or a script between
    cycles). The next SYNC takes the channel again."""

    def __init__(self, channel: CanChannel):
        if channel.bus is None:
            raise CanBusError(f"CAN channel {channel.name}: open it before attaching canopen")
        super().__init__(channel.bus)
        self.channel = channel
        channel.add_listener(self.listeners[0])

    def send_message(self, can_id: int, data, remote: bool = False) -> None:
        self.channel.release()
        self.channel.send(can.Message(arbitration_id=can_id, data=bytes(data or b""),
                                      is_extended_id=can_id > 0x7FF, is_remote_frame=remote))

    def check(self) -> None:
        self.channel.check()
