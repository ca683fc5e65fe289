"""The master side of a pseudo-terminal pair, for a virtual serial device (SPEC §4).

The twin keeps both ends open: the driver (or any serial program) opens `slave_path` like a real
port, with real termios and real bytes. A service thread reads the master, splits lines at CR or LF
and hands each to `on_line`; writes never block the caller (what the pty cannot take yet waits
in a bounded buffer that the thread drains).

Baud rate and framing: a pty carries no bits, but it keeps the termios settings the opener chose,
and on Linux a termios query on the master reports the slave's. The twin is configured with its own
baud rate and framing; while the port is set differently it behaves like a real device on a
mismatched line: what it receives is garbled (discarded, counted in `garbled_bytes_in`) and what it
sends arrives garbled (high-bit bytes with no line terminator, which a reader counts as garbage).
Of the framing only the stop bits can be checked: the Linux pty driver forces CS8 and no parity on
every termios change (drivers/tty/pty.c, pty_set_termios), so a data-bit or parity mismatch, which
a real line would garble, goes unseen on a pty.
"""

import logging
import os
import select
import termios
import threading
import tty

from arssp_hil.errors import UsageError

log = logging.getLogger(__name__)

_CSIZE = {5: termios.CS5, 6: termios.CS6, 7: termios.CS7, 8: termios.CS8}
_OUT_BUFFER_BYTES = 65536


def _speed_constant(baudrate: int) -> int:
    constant = getattr(termios, f"B{int(baudrate)}", None)
    if constant is None:
        raise UsageError(f"virtual serial device: baud rate {baudrate} is not a standard termios speed")
    return constant


def _framing_cflag(framing: tuple[int, str, int]) -> int:
    bytesize, parity, stopbits = framing
    cflag = _CSIZE[bytesize]
    if parity != "N":
        cflag |= termios.PARENB | (termios.PARODD if parity == "O" else 0)
    if stopbits == 2:
        cflag |= termios.CSTOPB
    return cflag


_FRAMING_BITS = termios.CSIZE | termios.PARENB | termios.PARODD | termios.CSTOPB
_CHECKED_BITS = termios.CSTOPB  # the only framing bit a pty keeps (see the module docstring)


class PtyDevice:
    """One pty pair and its service thread; `on_line(line: bytes)` is called for each line received
    (without its terminator; a run of more than `max_line_bytes` without one is passed on as is)."""

    def __init__(self, name: str, baudrate: int, framing: tuple[int, str, int], max_line_bytes: int,
                 on_line):
        self.name = name
        self._on_line = on_line
        self.baudrate = int(baudrate)
        self._speed = _speed_constant(baudrate)
        self._framing = _framing_cflag(framing)
        self._max_line_bytes = max_line_bytes
        self.garbled_bytes_in = 0
        self.dropped_bytes_out = 0
        self.bytes_out = 0  # bytes accepted for the port (what a reader will get, garbled or not)
        self.bytes_in = 0  # bytes read from the port and handled (their lines answered), garbled or not
        self._in_cond = threading.Condition()
        self.overlong_lines = 0
        self._master, self._slave = os.openpty()
        self.slave_path = os.ttyname(self._slave)
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        attrs[2] = (attrs[2] & ~_FRAMING_BITS) | self._framing
        attrs[4] = attrs[5] = self._speed
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self._master, False)
        self._wake_r, self._wake_w = os.pipe()
        self._out = bytearray()
        self._out_lock = threading.Lock()
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name=f"{name}-pty", daemon=True)
        self._thread.start()

    def line_settings_match(self) -> bool:
        """True when the port is set to the twin's baud rate and framing."""
        attrs = termios.tcgetattr(self._master)
        same_framing = (attrs[2] & _CHECKED_BITS) == (self._framing & _CHECKED_BITS)
        return attrs[4] == self._speed and attrs[5] == self._speed and same_framing

    def write(self, data: bytes) -> None:
        """Queue bytes for the port (garbled if the line settings differ); never blocks."""
        if self._closed:
            return
        if not self.line_settings_match():
            data = bytes(0x80 | (b ^ 0x35) for b in data)
        with self._out_lock:
            room = _OUT_BUFFER_BYTES - len(self._out)
            if len(data) > room:
                self.dropped_bytes_out += len(data)
                return
            self.bytes_out += len(data)
            self._out += data
            self._flush_locked()
        if self._out:
            os.write(self._wake_w, b"w")

    def close(self) -> None:
        """Stop the service thread and close both ends of the pty."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        os.write(self._wake_w, b"x")
        self._thread.join()
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            os.close(fd)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _flush_locked(self) -> None:
        try:
            written = os.write(self._master, self._out)
        except BlockingIOError:
            return
        del self._out[:written]

    def _serve(self) -> None:
        pending = bytearray()
        while not self._stop.is_set():
            with self._out_lock:
                writers = [self._master] if self._out else []
            readable, writable, _ = select.select([self._master, self._wake_r], writers, [], 0.5)
            if self._wake_r in readable:
                os.read(self._wake_r, 4096)
            if writable:
                with self._out_lock:
                    self._flush_locked()
            if self._master not in readable:
                continue
            try:
                data = os.read(self._master, 4096)
            except (BlockingIOError, OSError):
                continue
            if not self.line_settings_match():
                self.garbled_bytes_in += len(data)
                pending.clear()
            else:
                pending += data
                pending = self._split_lines(pending)
            with self._in_cond:
                self.bytes_in += len(data)
                self._in_cond.notify_all()

    def wait_for_bytes_in(self, n_bytes: int, timeout_s: float) -> bool:
        """Block until `n_bytes` bytes in all have been read from the port and handled (the
        in-process lockstep: a command the master wrote takes effect before the next period);
        False if that took longer than `timeout_s`."""
        with self._in_cond:
            return self._in_cond.wait_for(lambda: self.bytes_in >= n_bytes or self._closed, timeout_s)

    def _split_lines(self, pending: bytearray) -> bytearray:
        while True:
            ends = [i for i in (pending.find(b"\r"), pending.find(b"\n")) if i >= 0]
            if not ends:
                break
            end = min(ends)
            line = bytes(pending[:end])
            del pending[:end + 1]
            if line:
                self._dispatch(line)
        if len(pending) > self._max_line_bytes:
            self.overlong_lines += 1
            self._dispatch(bytes(pending))
            pending = bytearray()
        return pending

    def _dispatch(self, line: bytes) -> None:
        try:
            self._on_line(line)
        except Exception:  # a twin bug must not kill the port: log it and keep serving
            log.exception("%s: error handling line %r", self.name, line)
