"""A serial device server for a twin, on the loopback interface (SPEC §4).

Labs put turntables and autocollimators on serial-to-Ethernet converters and the bench reaches them
by pyserial URL. `SerialTcpBridge` is such a converter for a twin: it opens the twin's port (the pty
slave, as a converter opens its serial line) and relays bytes between it and one TCP connection at a
time, on 127.0.0.1:

- raw (`url` ``socket://127.0.0.1:PORT``): bytes as they are; the line runs at the bridge's own baud
  rate and framing, as a converter configured in its web page;
- RFC 2217 (``rfc2217://127.0.0.1:PORT``, pyserial's `serial.rfc2217.PortManager`): telnet-framed
  bytes, and the client sets the line's baud rate and framing, so a client set differently from the
  twin gets the silence and garbage of a mismatched line.

Bytes the device sends while no client is connected are dropped. When the device hangs up (the twin
closed) the connection is closed and no new one accepted. One service thread; every wait in it is a
bounded `select`, a send to a client that stops reading gives up after `SEND_TIMEOUT_S`; `close()`
ends the connection and the thread.
"""

import logging
import os
import select
import socket
import threading
from types import SimpleNamespace

import serial
import serial.rfc2217

from arssp_hil.errors import UsageError

log = logging.getLogger(__name__)

_SELECT_S = 0.1
SEND_TIMEOUT_S = 1.0
_LOOPBACK = ("127.0.0.1", "::1")


class _PtyLine(serial.Serial):
    """pyserial on a pty slave. A pty has no modem lines (their ioctls fail with ENOTTY): they read
    inactive and setting DTR/RTS does nothing, so RFC 2217 clients can set them."""

    cts = dsr = ri = cd = property(lambda self: False)

    def _update_dtr_state(self):
        pass

    def _update_rts_state(self):
        pass


class SerialTcpBridge:
    """Serve the serial port at `port_path` on `url` (``socket://`` or, with `rfc2217`, ``rfc2217://``)."""

    def __init__(self, port_path: str, baudrate: int = 115200, framing: tuple[int, str, int] = (8, "N", 1),
                 rfc2217: bool = False, host: str = "127.0.0.1", port: int = 0):
        if host not in _LOOPBACK:
            raise UsageError(f"serial bridge: host {host!r} is not a loopback address ({', '.join(_LOOPBACK)})")
        bytesize, parity, stopbits = framing
        self._line = _PtyLine(port_path, baudrate=baudrate, bytesize=bytesize, parity=parity, stopbits=stopbits,
                              timeout=0, write_timeout=SEND_TIMEOUT_S)
        self._server = socket.create_server((host, port), family=socket.AF_INET6 if ":" in host else socket.AF_INET)
        self.rfc2217 = rfc2217
        address = f"[{host}]" if ":" in host else host
        self.url = f"{'rfc2217' if rfc2217 else 'socket'}://{address}:{self._server.getsockname()[1]}"
        self.connections = 0
        self.device_lost = False
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name=f"serial-tcp {self.url}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """End the connection and the service thread; close the listening socket and the line."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join()
        self._server.close()
        self._line.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _serve(self) -> None:
        while not self._stop.is_set() and not self.device_lost:
            ready = select.select([self._server, self._line.fd], [], [], _SELECT_S)[0]
            if self._line.fd in ready:
                self._from_device()  # no client: dropped
            if self._server in ready and not self.device_lost:
                connection, _ = self._server.accept()
                connection.settimeout(SEND_TIMEOUT_S)
                self.connections += 1
                self._relay(connection)
                if self.device_lost:
                    self._server.close()  # refused before the client sees its connection end
                connection.close()
        self._server.close()  # a dead line serves no one

    def _relay(self, connection: socket.socket) -> None:
        """Relay until the client leaves, the device hangs up or the bridge closes."""
        manager = serial.rfc2217.PortManager(self._line, SimpleNamespace(write=connection.sendall)) \
            if self.rfc2217 else None
        try:
            while not self._stop.is_set():
                ready = select.select([connection, self._line.fd], [], [], _SELECT_S)[0]
                if connection in ready:
                    data = connection.recv(4096)
                    if not data:
                        return  # the client closed
                    self._to_device(b"".join(manager.filter(data)) if manager else data)
                if self._line.fd in ready:
                    data = self._from_device()
                    if self.device_lost:
                        return
                    connection.sendall(b"".join(manager.escape(data)) if manager else data)
        except OSError as exc:  # the client reset the connection, or stopped reading
            log.info("%s: connection ended: %s", self.url, exc)

    def _from_device(self) -> bytes:
        try:
            data = os.read(self._line.fd, 4096)
        except BlockingIOError:
            return b""
        except OSError:
            data = b""
        if not data:  # a hung-up pty reads EIO
            self.device_lost = True
        return data

    def _to_device(self, data: bytes) -> None:
        try:
            self._line.write(data)
        except serial.SerialException:
            self.device_lost = True
