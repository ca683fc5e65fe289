"""Driver of the two-axis turntable over pyserial, speaking drivers/turntable_commands.yaml.

Command/response: each command waits for its one reply line within `timeout_s`; on silence or an
unusable reply it is sent again, up to `retries` more times (stale input is flushed first). A reply is
usable only if it is this command's reply and every field keeps its grammar and the physical range
of the table's `readings` (the interlock reads closed only on exactly CLOSED); the last unusable reply
ends in `ProtocolViolation`, silence in `DeviceTimeout`. Settings are idempotent, so a repeat is
harmless (a repeated SINE restarts its phase). An error reply is not retried: it raises
`CommandRefused` with the device's code and text. A port that fails under the driver (hung up, a
device server gone) is a `DeviceError`. Demands are checked against the table's limits before they
are sent (`DemandOutOfRange`, naming the limit). SI at this API, degrees on the wire. Axes are named
`roll` (outer, wire axis 1) and `pitch` (inner, wire axis 2). Every error names the port.
"""

import logging
import math
import termios
import threading
from collections.abc import Mapping

import serial

from arssp_hil.errors import DeviceError, DeviceFault, DeviceTimeout, ProtocolViolation, UsageError
from arssp_hil.units import deg_to_rad, rad_to_deg

from .serial_port import open_port
from .serial_tables import BadReply, TurntableTable, parse_framing

log = logging.getLogger(__name__)


class CommandRefused(DeviceFault):
    """The turntable answered a command with an error reply."""

    def __init__(self, message: str, code: int, text: str):
        super().__init__(message)
        self.code = code
        self.text = text


class DemandOutOfRange(UsageError):
    """A demand beyond the turntable's limits, refused before it was sent."""


class TurntableDriver:
    def __init__(self, port: str, baudrate: int = 115200, timeout_s: float = 0.5, retries: int = 2,
                 framing: str | tuple | None = None, table: TurntableTable | None = None):
        self.table = table or TurntableTable()
        self.port = port
        self.baudrate = int(baudrate)
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        if isinstance(framing, str):
            framing = parse_framing(framing, "devices.turntable.framing")
        self.framing = tuple(framing or self.table.framing)
        self._serial = open_port("turntable", port, baudrate, timeout_s, self.framing)
        self._terminator = self.table.terminator.encode(self.table.encoding)
        self._lock = threading.Lock()
        self.counters = {"commands": 0, "resends": 0, "timeouts": 0, "garbage_replies": 0, "bad_replies": 0,
                         "refused": 0}
        lim = self.table.limits
        self.angle_limit_rad = deg_to_rad(float(lim["angle_deg"]))
        self.max_rate_rad_s = deg_to_rad(float(lim["max_rate_deg_s"]))
        self.min_rate_rad_s = deg_to_rad(float(lim["min_rate_deg_s"]))
        self.accel_limit_rad_s2 = deg_to_rad(float(lim["accel_deg_s2"]))

    @classmethod
    def from_config(cls, config: Mapping, port: str | None = None) -> "TurntableDriver":
        """From the profile section `devices.turntable`; `port` overrides it (a twin's slave path)."""
        return cls(port or config["port"], baudrate=config["baudrate"], timeout_s=config["timeout_s"],
                   retries=config.get("retries", 2), framing=config.get("framing"))

    # --- commands -------------------------------------------------------------------------------
    def identify(self) -> dict:
        """{maker, model, serial, firmware, port}."""
        return {**self._transact("identify"), "port": self.port}

    def set_mode(self, axis: str, mode: str) -> None:
        mode = mode.upper()
        if mode not in self.table.modes:
            raise UsageError(f"turntable: mode {mode!r} is not one of {', '.join(self.table.modes)}")
        self._transact("set_mode", axis=self._axis(axis), mode=mode)

    def mode(self, axis: str) -> str:
        return self._transact("get_mode", axis=self._axis(axis))["mode"]

    def move_to(self, axis: str, angle_rad: float, rate_rad_s: float | None = None) -> None:
        """Position demand (POS mode); with `rate_rad_s`, set the slew rate first."""
        number = self._axis(axis)
        self._check(f"{axis} position demand", abs(angle_rad), self.angle_limit_rad, rad_to_deg, "°")
        if rate_rad_s is not None:
            self._check_rate(f"{axis} slew rate", rate_rad_s)
            self._transact("slew_rate", axis=number, rate_deg_s=rad_to_deg(rate_rad_s))
        self._transact("position", axis=number, angle_deg=rad_to_deg(angle_rad))

    def set_rate(self, axis: str, rate_rad_s: float) -> None:
        """Rate demand (RATE mode)."""
        self._check_rate(f"{axis} rate demand", rate_rad_s)
        self._transact("rate", axis=self._axis(axis), rate_deg_s=rad_to_deg(rate_rad_s))

    def set_sine(self, axis: str, amplitude_rad: float, frequency_hz: float) -> None:
        """Sine about the axis's present angle (SINE mode)."""
        omega = 2.0 * math.pi * frequency_hz
        self._check(f"{axis} sine amplitude", abs(amplitude_rad), self.angle_limit_rad, rad_to_deg, "°")
        self._check(f"{axis} sine peak rate", abs(amplitude_rad) * omega, self.max_rate_rad_s, rad_to_deg, "°/s")
        self._check(f"{axis} sine peak acceleration", abs(amplitude_rad) * omega**2, self.accel_limit_rad_s2,
                    rad_to_deg, "°/s²")
        self._transact("sine", axis=self._axis(axis), amplitude_deg=rad_to_deg(amplitude_rad),
                       frequency_hz=frequency_hz)

    def read_position(self, axis: str) -> float:
        """Encoder angle, rad."""
        return deg_to_rad(self._transact("read_position", axis=self._axis(axis))["angle_deg"])

    def read_rate(self, axis: str) -> float:
        """Axis rate, rad/s."""
        return deg_to_rad(self._transact("read_rate", axis=self._axis(axis))["rate_deg_s"])

    def read_status(self, axis: str) -> dict:
        """The status bits by name (drivers/turntable_commands.yaml `status_bits`)."""
        bits = self._transact("read_status", axis=self._axis(axis))["bits"]
        return {name: bool(bits >> bit & 1) for name, bit in self.table.status_bits.items()}

    def limits(self, axis: str) -> dict:
        """The limits the device reports: min_rad, max_rad, max_rate_rad_s, accel_rad_s2."""
        reply = self._transact("read_limits", axis=self._axis(axis))
        return {"min_rad": deg_to_rad(reply["min_deg"]), "max_rad": deg_to_rad(reply["max_deg"]),
                "max_rate_rad_s": deg_to_rad(reply["max_rate_deg_s"]),
                "accel_rad_s2": deg_to_rad(reply["accel_deg_s2"])}

    def interlock(self, action: str) -> None:
        """`"open"` (no motion allowed; every axis brakes to OFF) or `"close"`."""
        if action not in ("open", "close"):
            raise UsageError(f"turntable: interlock action {action!r} is not 'open' or 'close'")
        self._transact("interlock", state=self.table.interlock_words[action])

    def interlock_state(self) -> str:
        """`"open"` or `"closed"`: closed only on exactly CLOSED, open only on exactly OPEN (anything else
        is retried, then a ProtocolViolation)."""
        words = self.table.interlock_words
        return {words["open"]: "open", words["closed"]: "closed"}[self._transact("read_interlock")["state"]]

    def stop(self) -> None:
        """Every axis to OFF: brake to rest at the acceleration limit and hold."""
        self._transact("stop")

    def status(self) -> dict:
        """A plain dict for status tables: port, interlock, and per axis mode, angle, rate, flags."""
        axes = {}
        for name in self.table.axis_numbers:
            axes[name] = {"mode": self.mode(name), "position_rad": self.read_position(name),
                          "rate_rad_s": self.read_rate(name), **self.read_status(name)}
        return {"port": self.port, "baudrate": self.baudrate, "interlock": self.interlock_state(), "axes": axes,
                **self.counters}

    def close(self) -> None:
        self._serial.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- the wire -------------------------------------------------------------------------------
    def _axis(self, axis: str) -> int:
        try:
            return self.table.axis_numbers[axis]
        except KeyError:
            raise UsageError(f"turntable: unknown axis {axis!r} (axes: {', '.join(self.table.axis_numbers)})") from None

    def _check(self, what: str, magnitude: float, limit: float, to_unit, unit: str) -> None:
        if magnitude > limit * (1.0 + 1e-12):
            raise DemandOutOfRange(f"turntable on {self.port}: {what} {to_unit(magnitude):.6g}{unit} "
                                   f"beyond limit ±{to_unit(limit):.6g}{unit}")

    def _check_rate(self, what: str, rate_rad_s: float) -> None:
        self._check(what, abs(rate_rad_s), self.max_rate_rad_s, rad_to_deg, "°/s")
        if 0.0 < abs(rate_rad_s) < self.min_rate_rad_s:
            raise DemandOutOfRange(f"turntable on {self.port}: {what} {rad_to_deg(abs(rate_rad_s)):.6g}°/s "
                                   f"below the minimum rate {rad_to_deg(self.min_rate_rad_s):.6g}°/s")

    def _transact(self, name: str, **fields) -> dict:
        """Send one command and return its reply's values (TurntableTable.read_reply), with resends."""
        command = self.table.commands[name]
        line = command.send.format(**fields)
        payload = self.table.encode(line)
        unusable = None  # (the reply as received, why it is no reply) of the last unusable one
        with self._lock:
            self.counters["commands"] += 1
            for attempt in range(self.retries + 1):
                if attempt:
                    self.counters["resends"] += 1
                raw = self._exchange(payload, line)
                if not raw:
                    self.counters["timeouts"] += 1
                    continue
                reply = self._decode(raw)
                if reply is None:
                    self.counters["garbage_replies"] += 1
                    unusable = (raw, None)
                    continue
                refusal = self.table.error.parse(reply)
                if refusal is not None:
                    self.counters["refused"] += 1
                    code = int(refusal["code"]) if refusal["code"].isdigit() else -1
                    meaning = self.table.errors.get(code, "unknown error")
                    raise CommandRefused(f"turntable on {self.port} refused {line!r}: error {code} ({meaning}): "
                                         f"{refusal['message']}", code, refusal["message"])
                try:
                    return self.table.read_reply(command, reply)
                except BadReply as why:
                    self.counters["bad_replies"] += 1
                    unusable = (reply, str(why))
        tries = self.retries + 1
        settings = f"{self.baudrate} baud {''.join(map(str, self.framing))}"
        if unusable is None:
            raise DeviceTimeout(f"turntable on {self.port}: no reply to {line!r} within {self.timeout_s} s "
                                f"({tries} tries); check the device is on and set to {settings}")
        reply, why = unusable
        if why is None:
            raise ProtocolViolation(f"turntable on {self.port}: unreadable reply {reply[:40]!r} to {line!r} "
                                    f"({tries} tries); check the baud rate and framing ({settings})")
        raise ProtocolViolation(f"turntable on {self.port}: reply {reply[:60]!r} to {line!r} is no valid reply: "
                                f"{why} ({tries} tries)")

    def _exchange(self, payload: bytes, line: str) -> bytes:
        """Flush stale input, send, read up to one reply line (b"" on silence)."""
        try:
            self._serial.reset_input_buffer()
            self._serial.write(payload)
            return self._serial.read_until(self._terminator, self.table.max_line_bytes + 2)
        except serial.SerialTimeoutException:
            raise DeviceTimeout(f"turntable on {self.port}: could not send {line!r} within {self.timeout_s} s "
                                "(the port does not take output)") from None
        except (serial.SerialException, OSError, termios.error) as exc:
            raise DeviceError(f"turntable on {self.port}: port lost sending {line!r} ({exc}); check the cable, "
                              "the device (server) and its power") from None

    def _decode(self, raw: bytes) -> str | None:
        if not raw.endswith(self._terminator):
            return None
        try:
            return raw.decode(self.table.encoding).strip()
        except UnicodeDecodeError:
            return None
