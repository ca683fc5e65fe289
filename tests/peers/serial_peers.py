"""Serial peers with the quirks real devices have, written from drivers/SERIAL.md (not from the
project's twins), on real pseudo-terminals: the test opens `peer.path` with a driver.

`TurntablePeer` speaks the turntable's command set as SERIAL.md's table gives it — one reply line per
line, in order — with switchable quirks: `delay_s` (every reply that much later, still in order),
`echo` (each line sent back before its reply), `reply_end` (the bytes ending a reply: CR-only, CRLF),
`scpi` (settings get no reply; `*OPC?` answers `1` once everything before it is done) and
`refuse` (the raw error line sent for every `MODE` setting). Its axes stand at distinct angles
(roll 10°, pitch −20°), so an answer taken for the wrong axis shows.

`AutocollimatorPeer` answers the info command (`i`) with a given line and writes whatever bytes a
test hands it (`send`), as an instrument's stream.
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections import deque

ANGLES_DEG = {1: 10.0, 2: -20.0}  # roll (outer, axis 1), pitch (inner, axis 2)


class _Pty:
    """The master side of an os.openpty() pair: lines in (ended by CR or LF), bytes out."""

    def __init__(self):
        self.master, self._slave = os.openpty()
        self.path = os.ttyname(self._slave)
        self.received: list[str] = []
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, daemon=True)
        self._reader.start()

    def write(self, data: bytes) -> None:
        if self._stop.is_set():
            return
        try:
            os.write(self.master, data)
        except OSError:
            pass

    def on_line(self, line: str) -> None:
        raise NotImplementedError

    def _read_loop(self) -> None:
        pending = b""
        while not self._stop.is_set():
            try:
                if not select.select([self.master], [], [], 0.05)[0]:
                    continue
                data = os.read(self.master, 4096)
            except OSError:
                return
            pending += data
            while (cut := min((i for i in (pending.find(b"\r"), pending.find(b"\n")) if i >= 0), default=-1)) >= 0:
                line, pending = pending[:cut], pending[cut + 1:]
                if line.strip():
                    text = line.decode("ascii", "replace").strip()
                    self.received.append(text)
                    self.on_line(text)

    def close(self) -> None:
        """Stop the threads first: no write may reach a descriptor number reused after the close."""
        self._stop.set()
        for thread in self._threads():
            thread.join(5.0)
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def _threads(self) -> list[threading.Thread]:
        return [self._reader]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class TurntablePeer(_Pty):
    SETTINGS = ("MODE", "POS", "VLIM", "RATE", "SINE", "ILK", "STOP")

    def __init__(self, *, delay_s: float = 0.0, echo: bool = False, reply_end: bytes = b"\n",
                 scpi: bool = False, refuse: bytes | None = None):
        self.delay_s, self.echo, self.reply_end, self.scpi, self.refuse = delay_s, echo, reply_end, scpi, refuse
        self.modes = {1: "OFF", 2: "OFF"}
        self.interlock = "OPEN"
        self._out = deque()  # (due monotonic time, bytes), in order
        self._wake = threading.Condition()
        super().__init__()
        self._writer = threading.Thread(target=self._write_loop, daemon=True)
        self._writer.start()

    def on_line(self, line: str) -> None:
        if self.echo:
            self._queue(line.encode() + self.reply_end, 0.0)
        reply = self._answer(line)
        if reply is not None:
            self._queue(reply if isinstance(reply, bytes) else reply.encode() + self.reply_end, self.delay_s)

    def _queue(self, data: bytes, delay_s: float) -> None:
        with self._wake:
            self._out.append((time.monotonic() + delay_s, data))
            self._wake.notify()

    def _write_loop(self) -> None:
        while not self._stop.is_set():
            with self._wake:
                while not self._out and not self._stop.is_set():
                    self._wake.wait(0.05)
                if not self._out:
                    return
                due, data = self._out[0]
            if self._stop.wait(max(0.0, due - time.monotonic())):
                return
            with self._wake:
                self._out.popleft()
            self.write(data)

    def _threads(self) -> list[threading.Thread]:
        return [self._reader, self._writer]

    def _answer(self, line: str):
        word, _, args = line.upper().partition(" ")
        fields = [a.strip() for a in args.split(",")] if args else []
        if word == "*IDN?":
            return "PEERWORKS,TT-2,0042,1.0"
        if word == "*OPC?":
            return "1"
        if word == "POS?":
            return f"{ANGLES_DEG[int(fields[0])]:.6f}"
        if word == "STAT?":
            axis = int(fields[0])
            return str((self.modes[axis] != "OFF") | (16 if self.interlock == "OPEN" else 0))
        if word == "MODE?":
            return self.modes[int(fields[0])]
        if word == "ILK?":
            return "OPEN" if self.interlock == "OPEN" else "CLOSED"
        if word not in self.SETTINGS:
            return "ERR 100,unknown command"
        if word == "MODE" and self.refuse is not None:
            return self.refuse
        if word == "MODE":
            self.modes[int(fields[0])] = fields[1]
        elif word == "ILK":
            self.interlock = "OPEN" if fields == ["OPEN"] else "CLOSED"
        elif word == "STOP":
            self.modes = {1: "OFF", 2: "OFF"}
        return None if self.scpi else "OK"


class AutocollimatorPeer(_Pty):
    def __init__(self, info_line: bytes):
        self.info_line = info_line
        super().__init__()

    def on_line(self, line: str) -> None:
        if line == "i":
            self.write(self.info_line)

    def send(self, data: bytes) -> None:
        self.write(data)
