"""Open a serial port with pyserial from a profile section, with typed errors naming the port.

A port is a device path (`/dev/ttyUSB0`) or a pyserial URL (`socket://host:port`, `rfc2217://host:port`,
anything `serial.serial_for_url` takes with a scheme): a serial port on a lab's device server.
"""

import errno
import os
import pkgutil
import re
from urllib.parse import urlsplit

import serial
import serial.urlhandler

from arssp_hil.errors import DeviceError, UsageError

_PARITY = {"N": serial.PARITY_NONE, "E": serial.PARITY_EVEN, "O": serial.PARITY_ODD}
_URL = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*://")
_NETWORK_SCHEMES = ("socket", "rfc2217")  # these need host and port


def url_schemes() -> list[str]:
    """The URL schemes pyserial handles (its `serial.urlhandler.protocol_*` modules)."""
    return sorted(module.name.removeprefix("protocol_") for module in pkgutil.iter_modules(serial.urlhandler.__path__)
                  if module.name.startswith("protocol_"))


def is_url(port: str) -> bool:
    return _URL.match(port) is not None


def port_problem(port: str) -> str | None:
    """What is wrong with `port` as a port name (None if nothing): empty, a URL whose scheme pyserial
    does not handle, or a socket:// or rfc2217:// URL without host and port number."""
    if not port.strip():
        return "empty port name"
    if not is_url(port):
        return None
    scheme = port.split("://", 1)[0].lower()
    if scheme not in url_schemes():
        return f"unknown URL scheme {scheme!r} (pyserial handles: {', '.join(url_schemes())})"
    if scheme in _NETWORK_SCHEMES:
        parts = urlsplit(port)
        try:
            number = parts.port
        except ValueError:  # not a number, or beyond 65535
            number = None
        if not parts.hostname or not number:
            return f"expected {scheme}://HOST:PORT with a port number 1-65535"
    return None


def open_port(device: str, port: str, baudrate: int, timeout_s: float,
              framing: tuple[int, str, int] = (8, "N", 1)) -> serial.SerialBase:
    """A configured, open pyserial port.

    UsageError (exit 2) for a device path that does not exist, or the placeholders `virtual`/`auto`
    (the rig resolves those to a twin's pty); DeviceError for a port that exists but cannot be opened,
    a bad URL, or a device server that refuses or does not answer.
    """
    if port in ("virtual", "auto"):
        raise UsageError(f"{device}: port {port!r} is resolved by the bench (a twin or `sim serve`); "
                         "a driver needs a device path or URL")
    bytesize, parity, stopbits = framing
    settings = dict(baudrate=int(baudrate), bytesize=bytesize, parity=_PARITY[parity], stopbits=stopbits,
                    timeout=timeout_s, write_timeout=timeout_s)
    if is_url(port):
        problem = port_problem(port)
        if problem:
            raise DeviceError(f"{device}: serial port URL {port}: {problem}")
        if port.lower().startswith("rfc2217://"):
            del settings["write_timeout"]  # pyserial's RFC 2217 client has none (it refuses to open with one)
        try:
            return serial.serial_for_url(port, **settings)
        except (serial.SerialException, ValueError, OSError) as exc:
            reason = exc.__context__ if isinstance(exc.__context__, OSError) else exc  # the socket's own error
            raise DeviceError(f"{device}: cannot connect to serial port {port}: {reason}") from None
    if not os.path.exists(port):
        raise UsageError(f"{device}: serial port {port} does not exist")
    try:
        return serial.Serial(port, **settings)
    except (serial.SerialException, ValueError, OSError) as exc:
        if getattr(exc, "errno", None) == errno.ENOENT:
            raise UsageError(f"{device}: serial port {port} does not exist") from None
        raise DeviceError(f"{device}: cannot open serial port {port}: {exc}") from None
