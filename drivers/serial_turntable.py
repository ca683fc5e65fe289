"""Driver of the two-axis turntable over pyserial, speaking its command table (the profile's
`devices.turntable.commands`, else drivers/turntable_commands.yaml).

Command/response, one line in flight: input already there is drained before a line is written (no
line of it can be the new line's reply: discarded and counted, `discarded_replies`); the reply is due
within `timeout_s`, and one that comes later but within `late_reply_s` (default 2 × `timeout_s`; one
shorter than `timeout_s` is refused) is still this line's reply (`late_replies`): only after that
window is the line resent, up to `retries` more times. So a device answering in order, late, never has one line's reply taken for another's.
A line that failed through every try still owes its replies: each that arrives later is discarded
and counted, never returned (one that can only be the new line's reply, where the owed one's could
not, counts the owed one lost). With `echo` the device's copy of each line is skipped; terminators
per direction (`command_terminator`, `reply_terminator`: CR, LF, CRLF) are the profile's, else the
table's. A setting the table says gets no reply (`reply: none`) is written once and confirmed by the
table's confirming query (`confirm:`, e.g. `*OPC?`), which alone is resent. A reply is usable only
if every field keeps its grammar and the physical range of the table's `readings` (the interlock
reads closed only on exactly CLOSED); the last unusable reply ends in `ProtocolViolation` (a reply
ended by another terminator says which), silence in `DeviceTimeout`. An error reply is not retried:
it raises `CommandRefused` with the device's code and text (escaped, bounded). A port that fails
under the driver (hung up, a device server gone) is a `DeviceError`. Demands are checked against the
table's limits before they are sent (`DemandOutOfRange`, naming the limit). SI at this API, degrees
on the wire. Axes are named `roll` (outer, wire axis 1) and `pitch` (inner, wire axis 2). Every error
names the port.

Split phase, for the control loop (docs/decisions/turntable-queue.md; `runtime/turntable_queue.py`
is its one user in a run): `send_query` writes one query (interlock, an axis's angle or status),
`send_setting` one line of a setting (`setting_lines`: the lines a setting writes, its demands
checked as the blocking method checks them), and each returns at once; `take_reply` takes the reply
when it is there — without waiting (None while it has not come) or, with `wait=True`, blocking like a
command. The same timeout, late window, resends and errors as a command: a reply that has not come
within `late_reply_s` of its send is resent, and after the last try is a `DeviceTimeout`; the last unusable one
a `ProtocolViolation`, an error reply `CommandRefused`. One line is in flight at a time. A blocking
command sent while one is in flight first waits for that reply and keeps it (or its error) for
`take_reply`, so no reply is read by the wrong caller.

`TurntableDriver` implements `Turntable` (`turntable.py`). Of its `counters`, `HOST_TIMED` are
those the host's clock decides — `timeouts`, `resends`, `late_replies`, `discarded_replies`: when
the host reads a reply against the deadlines — the others are decided by the bytes exchanged.
"""

import logging
import math
import termios
import threading
import time
from collections import deque
from collections.abc import Mapping

import serial

from arssp_hil.errors import BenchError, DeviceError, DeviceTimeout, ProtocolViolation, UsageError
from arssp_hil.text import excerpt
from arssp_hil.units import deg_to_rad, rad_to_deg

from .serial_port import open_port
from .serial_tables import TERMINATORS, BadReply, TurntableTable, parse_framing, turntable_table
from .turntable import SETTINGS, CommandRefused, DemandOutOfRange, Turntable

log = logging.getLogger(__name__)


def late_window_problem(late_reply_s: float, timeout_s: float) -> str:
    """Why a late window shorter than the timeout is refused (the profile's check says it too)."""
    return (f"devices.turntable.late_reply_s: {late_reply_s:g} s is shorter than timeout_s {timeout_s:g} s; "
            "a reply is due within timeout_s and taken as late until late_reply_s, so give at least "
            "timeout_s (equal: no late window; unset: 2 × timeout_s)")


class _Exchange:
    """One command on the wire: its line, the try it is on and where that try's reply stands."""

    def __init__(self, command, line: str, payload: bytes):
        self.command, self.line, self.payload = command, line, payload
        self.attempt = 0
        self.unusable = None  # (the reply as received, why it is no reply) of the last unusable one
        self.sent = line.strip()  # the line as an echo of it reads
        self.silent = 0  # tries that got no reply through their late window
        self.phase = 0  # this try's reply: 0 due, 1 late, 2 taken as lost (`_receive`)
        self.deadline = 0.0  # time.monotonic() by which this try's reply is due
        self.late_deadline = 0.0  # ... and after which it is taken as lost (the try resent)
        self.convert = None  # the query's reply values -> its SI value (split phase)
        self.outcome = None  # (value, error) once a blocking command finished it for `take_reply`


class TurntableDriver(Turntable):
    HOST_TIMED = ("timeouts", "resends", "late_replies", "discarded_replies")
    # what `send_query` asks: the command it sends, and the method that turns the reply into its value
    QUERIES = {"interlock": ("read_interlock", "_interlock_word"), "position": ("read_position", "_angle"),
               "status": ("read_status", "_status_bits")}
    SETTINGS = SETTINGS  # each also a blocking method of the same name

    def __init__(self, port: str, baudrate: int = 115200, timeout_s: float = 0.5, retries: int = 2,
                 framing: str | tuple | None = None, table: TurntableTable | None = None, *,
                 echo: bool | None = None, command_terminator: str | None = None, reply_terminator: str | None = None,
                 late_reply_s: float | None = None):
        self.table = table or turntable_table()
        self.port = port
        self.baudrate = int(baudrate)
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.late_reply_s = float(late_reply_s) if late_reply_s is not None else 2.0 * self.timeout_s
        if self.late_reply_s < self.timeout_s:
            raise UsageError(late_window_problem(self.late_reply_s, self.timeout_s))
        if isinstance(framing, str):
            framing = parse_framing(framing, "devices.turntable.framing")
        self.framing = tuple(framing or self.table.framing)
        self._serial = open_port("turntable", port, baudrate, timeout_s, self.framing)
        self.echo = self.table.echo if echo is None else bool(echo)
        self._command_end = _ending(command_terminator, self.table.command_terminator)
        self._reply_end = _ending(reply_terminator, self.table.reply_terminator)
        self._rx = bytearray()  # bytes received and not yet taken as a line
        self._owed = deque()  # commands of lines that got no reply yet may: an arriving one is discarded
        self._echoes = deque(maxlen=8)  # with `echo`: lines written whose copy has not come back yet
        self._lock = threading.Lock()
        self._in_flight = None  # the split-phase line whose reply `take_reply` has not taken
        self.counters = {"commands": 0, "resends": 0, "timeouts": 0, "garbage_replies": 0, "bad_replies": 0,
                         "refused": 0, "late_replies": 0, "discarded_replies": 0}
        lim = self.table.limits
        self.angle_limit_rad = deg_to_rad(float(lim["angle_deg"]))
        self.max_rate_rad_s = deg_to_rad(float(lim["max_rate_deg_s"]))
        self.min_rate_rad_s = deg_to_rad(float(lim["min_rate_deg_s"]))
        self.accel_limit_rad_s2 = deg_to_rad(float(lim["accel_deg_s2"]))

    @classmethod
    def from_config(cls, config: Mapping, port: str | None = None,
                    table: TurntableTable | None = None) -> "TurntableDriver":
        """From the profile section `devices.turntable`; `port` overrides it (a twin's slave path),
        `table` its command table (else the section's `commands` file, else the built-in one)."""
        return cls(port or config["port"], baudrate=config["baudrate"], timeout_s=config["timeout_s"],
                   retries=config.get("retries", 2), framing=config.get("framing"),
                   table=table or turntable_table(config),
                   echo=config.get("echo"), command_terminator=config.get("command_terminator"),
                   reply_terminator=config.get("reply_terminator"), late_reply_s=config.get("late_reply_s"))

    # --- commands -------------------------------------------------------------------------------
    def identify(self) -> dict:
        """{maker, model, serial, firmware, port}."""
        return {**self._transact("identify"), "port": self.port}

    def set_mode(self, axis: str, mode: str) -> None:
        self._write(self._set_mode_lines(axis, mode))

    def mode(self, axis: str) -> str:
        return self._transact("get_mode", axis=self._axis(axis))["mode"]

    def move_to(self, axis: str, angle_rad: float, rate_rad_s: float | None = None) -> None:
        """Position demand (POS mode); with `rate_rad_s`, set the slew rate first."""
        self._write(self._move_to_lines(axis, angle_rad, rate_rad_s))

    def set_rate(self, axis: str, rate_rad_s: float) -> None:
        """Rate demand (RATE mode)."""
        self._write(self._set_rate_lines(axis, rate_rad_s))

    def set_sine(self, axis: str, amplitude_rad: float, frequency_hz: float) -> None:
        """Sine about the axis's present angle (SINE mode)."""
        self._write(self._set_sine_lines(axis, amplitude_rad, frequency_hz))

    def read_position(self, axis: str) -> float:
        """Encoder angle, rad."""
        return self._angle(self._transact("read_position", axis=self._axis(axis)))

    def read_rate(self, axis: str) -> float:
        """Axis rate, rad/s."""
        return deg_to_rad(self._transact("read_rate", axis=self._axis(axis))["rate_deg_s"])

    def read_status(self, axis: str) -> dict:
        """The status bits by name (drivers/turntable_commands.yaml `status_bits`)."""
        return self._status_bits(self._transact("read_status", axis=self._axis(axis)))

    def limits(self, axis: str) -> dict:
        """The limits the device reports: min_rad, max_rad, max_rate_rad_s, accel_rad_s2."""
        reply = self._transact("read_limits", axis=self._axis(axis))
        return {"min_rad": deg_to_rad(reply["min_deg"]), "max_rad": deg_to_rad(reply["max_deg"]),
                "max_rate_rad_s": deg_to_rad(reply["max_rate_deg_s"]),
                "accel_rad_s2": deg_to_rad(reply["accel_deg_s2"])}

    def interlock(self, action: str) -> None:
        """`"open"` (no motion allowed; every axis brakes to OFF) or `"close"`."""
        self._write(self._interlock_lines(action))

    def interlock_state(self) -> str:
        """`"open"` or `"closed"`: closed only on exactly CLOSED, open only on exactly OPEN (anything else
        is retried, then a ProtocolViolation)."""
        return self._interlock_word(self._transact("read_interlock"))

    # --- split phase (module doc) ---------------------------------------------------------------
    def send_query(self, what: str, axis: str | None = None) -> None:
        """Write one query — `"interlock"`, or an axis's `"position"` or `"status"` — and return without
        waiting; `take_reply` gives its reply as `interlock_state`, `read_position` or `read_status` would."""
        name, convert = self.QUERIES[what]
        fields = {} if what == "interlock" else {"axis": self._axis(axis)}
        self._send_split(name, fields, getattr(self, convert))

    def setting_lines(self, what: str, *args) -> list[tuple[str, dict]]:
        """The lines (command name, fields) the setting `what` — one of SETTINGS — writes for `args`,
        its demands checked here as the blocking method checks them (`DemandOutOfRange`, `UsageError`)."""
        if what not in self.SETTINGS:
            raise UsageError(f"turntable: {what!r} is not a setting ({', '.join(self.SETTINGS)})")
        return self._confirmed(getattr(self, f"_{what}_lines")(*args))

    def _confirmed(self, lines: list[tuple[str, dict]]) -> list[tuple[str, dict]]:
        """`lines`, each one the table says gets no reply followed by its confirming query (`*OPC?`, a
        status query: its reply says the setting is done), never resent itself."""
        out = []
        for name, fields in lines:
            out.append((name, fields))
            confirm = self.table.commands[name].confirm
            if confirm:
                wanted = self.table.commands[confirm].send.fields
                out.append((confirm, {key: value for key, value in fields.items() if key in wanted}))
        return out

    def send_setting(self, line: tuple[str, dict]) -> None:
        """Write one line of `setting_lines` and return without waiting; `take_reply` gives {} once the
        table has acknowledged it (`OK`), or raises as the blocking setting would."""
        name, fields = line
        self._send_split(name, fields, dict)

    def take_reply(self, wait: bool = False):
        """The reply to the line in flight as its value, or None while it has not come (`wait=False`);
        `wait=True` blocks for it as a command does. A reply overdue is resent, as an unusable one is."""
        with self._lock:
            exchange = self._in_flight
            if exchange is None:
                raise RuntimeError(f"turntable on {self.port}: nothing in flight")
            if exchange.outcome is None:
                try:
                    values = self._settle(exchange, wait)
                except BaseException:
                    self._in_flight = None
                    raise
                if values is None:
                    return None
                exchange.outcome = (exchange.convert(values), None)
            self._in_flight = None
        value, error = exchange.outcome
        if error is not None:
            raise error
        return value

    def _send_split(self, name: str, fields: dict, convert) -> None:
        with self._lock:
            if self._in_flight is not None:
                raise RuntimeError(f"turntable on {self.port}: a line is in flight "
                                   f"({self._in_flight.line!r}); take its reply first")
            exchange = self._start(name, fields)
            exchange.convert = convert
            self._in_flight = exchange

    # --- the settings' lines, checked (blocking and split phase alike) ---------------------------
    def _set_mode_lines(self, axis: str, mode: str) -> list[tuple[str, dict]]:
        mode = mode.upper()
        if mode not in self.table.modes:
            raise UsageError(f"turntable: mode {mode!r} is not one of {', '.join(self.table.modes)}")
        return [("set_mode", {"axis": self._axis(axis), "mode": mode})]

    def _move_to_lines(self, axis: str, angle_rad: float, rate_rad_s: float | None = None) -> list[tuple[str, dict]]:
        number = self._axis(axis)
        self._check(f"{axis} position demand", abs(angle_rad), self.angle_limit_rad, rad_to_deg, "°")
        lines = []
        if rate_rad_s is not None:
            self._check_rate(f"{axis} slew rate", rate_rad_s)
            lines.append(("slew_rate", {"axis": number, "rate_deg_s": rad_to_deg(rate_rad_s)}))
        return [*lines, ("position", {"axis": number, "angle_deg": rad_to_deg(angle_rad)})]

    def _set_rate_lines(self, axis: str, rate_rad_s: float) -> list[tuple[str, dict]]:
        self._check_rate(f"{axis} rate demand", rate_rad_s)
        return [("rate", {"axis": self._axis(axis), "rate_deg_s": rad_to_deg(rate_rad_s)})]

    def _set_sine_lines(self, axis: str, amplitude_rad: float, frequency_hz: float) -> list[tuple[str, dict]]:
        omega = 2.0 * math.pi * frequency_hz
        self._check(f"{axis} sine amplitude", abs(amplitude_rad), self.angle_limit_rad, rad_to_deg, "°")
        self._check(f"{axis} sine peak rate", abs(amplitude_rad) * omega, self.max_rate_rad_s, rad_to_deg, "°/s")
        self._check(f"{axis} sine peak acceleration", abs(amplitude_rad) * omega**2, self.accel_limit_rad_s2,
                    rad_to_deg, "°/s²")
        return [("sine", {"axis": self._axis(axis), "amplitude_deg": rad_to_deg(amplitude_rad),
                          "frequency_hz": frequency_hz})]

    def _interlock_lines(self, action: str) -> list[tuple[str, dict]]:
        if action not in ("open", "close"):
            raise UsageError(f"turntable: interlock action {action!r} is not 'open' or 'close'")
        return [("interlock", {"state": self.table.interlock_words[action]})]

    def _stop_lines(self) -> list[tuple[str, dict]]:
        return [("stop", {})]

    def stop(self) -> None:
        """Every axis to OFF: brake to rest at the acceleration limit and hold."""
        self._write(self._stop_lines())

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

    def _angle(self, reply: dict) -> float:
        return deg_to_rad(reply["angle_deg"])

    def _status_bits(self, reply: dict) -> dict:
        return {name: bool(reply["bits"] >> bit & 1) for name, bit in self.table.status_bits.items()}

    def _interlock_word(self, reply: dict) -> str:
        words = self.table.interlock_words
        return {words["open"]: "open", words["closed"]: "closed"}[reply["state"]]

    def _write(self, lines: list[tuple[str, dict]]) -> None:
        """A setting's lines, one blocking transaction each."""
        for name, fields in self._confirmed(lines):
            self._transact(name, **fields)

    def _transact(self, name: str, **fields) -> dict:
        """Send one command and return its reply's values (TurntableTable.read_reply), with resends."""
        with self._lock:
            self._finish_in_flight()
            return self._settle(self._start(name, fields), wait=True)

    def _finish_in_flight(self) -> None:
        """A query in flight gets its reply (or its error) before a command goes out, kept for
        `take_reply`: the command's flush of stale input must not throw it away."""
        exchange = self._in_flight
        if exchange is None or exchange.outcome is not None:
            return
        try:
            exchange.outcome = (exchange.convert(self._settle(exchange, wait=True)), None)
        except BenchError as exc:
            exchange.outcome = (None, exc)

    def _start(self, name: str, fields: dict) -> _Exchange:
        command = self.table.commands[name]
        line = command.send.format(**fields)
        exchange = _Exchange(command, line, line.encode(self.table.encoding) + self._command_end)
        self.counters["commands"] += 1
        self._send(exchange)
        return exchange

    def _settle(self, exchange: _Exchange, wait: bool) -> dict | None:
        """The command's reply values once a usable reply is in; None while it is still due (`wait`
        False). Silence (through the late window) or an unusable reply resends while tries are left;
        a line the table says gets no reply is done once written."""
        if not exchange.command.answered:
            return {}
        while True:
            raw = self._receive(exchange, wait)
            if raw is None:
                return None
            values = self._evaluate(exchange, raw)
            if values is not None:
                return values
            exchange.attempt += 1
            if exchange.attempt > self.retries:
                raise self._failure(exchange)
            self.counters["resends"] += 1
            self._send(exchange)

    def _evaluate(self, exchange: _Exchange, raw: bytes) -> dict | None:
        """The reply's values, or None for silence or an unusable reply (counted, kept for the error)."""
        if not raw:
            return None
        reply = self._decode(raw)
        if reply is None:
            self.counters["garbage_replies"] += 1
            exchange.unusable = (raw, self._framing_problem(raw))
            return None
        refusal = self.table.error.parse(reply)
        if refusal is not None:
            self.counters["refused"] += 1
            code = int(refusal["code"]) if refusal["code"].isdigit() else -1
            meaning = self.table.errors.get(code, "unknown error")
            raise CommandRefused(f"turntable on {self.port} refused {exchange.line!r}: error {code} ({meaning}): "
                                 f"{excerpt(refusal['message'])}", code, refusal["message"])
        try:
            return self.table.read_reply(exchange.command, reply)
        except BadReply as why:
            self.counters["bad_replies"] += 1
            if not self.echo and reply == exchange.line.strip():
                why = BadReply(f"it is the command line itself: the device echoes its input "
                               f"(devices.turntable.echo: true)")
            exchange.unusable = (reply, str(why))
            return None

    def _usable(self, command, line: str) -> bool:
        """Whether `line` would be a reply (values or an error line) to `command`."""
        if self.table.error.parse(line) is not None:
            return True
        try:
            self.table.read_reply(command, line)
        except BadReply:
            return False
        return True

    def _failure(self, exchange: _Exchange) -> DeviceError:
        line, tries = exchange.line, self.retries + 1
        settings = f"{self.baudrate} baud {''.join(map(str, self.framing))}"
        if exchange.unusable is None:
            self._owed.extend([exchange.command] * exchange.silent)  # they may still come: discarded then
            hint = ("; a device that answers settings with nothing (SCPI style) needs a command table "
                    "saying `reply: none` with its `confirm:` query (devices.turntable.commands)"
                    if exchange.command.reply is None else "")
            return DeviceTimeout(f"turntable on {self.port}: no reply to {line!r} within {self.timeout_s} s "
                                 f"({tries} tries, each awaited {self.late_reply_s:g} s); check the device is on "
                                 f"and set to {settings}{hint}")
        reply, why = exchange.unusable
        if isinstance(reply, bytes):
            shown = excerpt(reply.decode("ascii", "backslashreplace"), 40)
            return ProtocolViolation(f"turntable on {self.port}: unreadable reply '{shown}' to "
                                     f"{line!r} ({tries} tries); {why or f'check the baud rate and framing ({settings})'}")
        return ProtocolViolation(f"turntable on {self.port}: reply '{excerpt(reply, 60)}' to {line!r} is no valid "
                                 f"reply: {why} ({tries} tries)")

    def _framing_problem(self, raw: bytes) -> str | None:
        """What a reply's end says about the line settings when it is not the expected terminator."""
        expected = self._reply_end
        if raw.endswith(expected):
            return None
        for name, ending in sorted(TERMINATORS.items(), key=lambda item: -len(item[1])):
            if raw.endswith(ending.encode()) and ending.encode() != expected:
                return (f"turntable reply ended with {name}, expected {_terminator_name(expected)} "
                        "(devices.turntable.reply_terminator)")
        return None

    def _send(self, exchange: _Exchange) -> None:
        """Drain stale input (late replies to earlier lines: discarded and counted), then write the line."""
        exchange.phase = 0
        try:
            self._drain()
            self._serial.write(exchange.payload)
            if self.echo:
                self._echoes.append(exchange.sent)
        except serial.SerialTimeoutException:
            raise DeviceTimeout(f"turntable on {self.port}: could not send {exchange.line!r} within "
                                f"{self.timeout_s} s (the port does not take output)") from None
        except (serial.SerialException, OSError, termios.error) as exc:
            raise self._port_lost(exchange, exc) from None
        now = time.monotonic()
        exchange.deadline = now + self.timeout_s
        exchange.late_deadline = now + self.late_reply_s

    def _drain(self) -> None:
        """Every line already in is no reply to the line about to be written: discard and count it
        (a reply owed to an earlier line pays its debt); a partial line is kept only while a reply is
        owed (its start), else it is noise and dropped."""
        waiting = self._serial.in_waiting
        if waiting:
            self._rx += self._serial.read(waiting)
        while (line := self._next_line()) is not None:
            if self._is_echo(line):
                continue
            self.counters["discarded_replies"] += 1
            if self._owed:
                self._owed.popleft()
        if self._rx and not self._owed:
            self.counters["discarded_replies"] += 1
            self._rx.clear()

    def _next_line(self) -> bytes | None:
        end = self._rx.find(self._reply_end)
        if end < 0:
            return None
        line = bytes(self._rx[:end + len(self._reply_end)])
        del self._rx[:end + len(self._reply_end)]
        return line

    def _receive(self, exchange: _Exchange, wait: bool) -> bytes | None:
        """This try's reply: a line; what came by the deadline without a terminator (the unusable
        reply); b"" on silence through the late window. None while the reply is still due (`wait`
        False: only the bytes already there are read). A line that is an owed reply to an earlier
        line, or the command's echo, is skipped. The try's phase: 0 due, 1 late (past `timeout_s`:
        still this try's reply), 2 lost (past `late_reply_s`: resent) — by the clock, and when
        blocking also by the port's read timeout running out."""
        room = self.table.max_line_bytes + len(self._reply_end)
        while True:
            line = self._next_line()
            if line is not None:
                if self._skip(exchange, line):
                    continue
                if exchange.phase:
                    self.counters["late_replies"] += 1
                return line
            now = time.monotonic()
            self._enter(exchange, 2 if now > exchange.late_deadline else 1 if now > exchange.deadline else 0)
            if self._rx and (exchange.phase or len(self._rx) >= room):
                raw, self._rx = bytes(self._rx), bytearray()
                return raw
            if exchange.phase == 2:
                exchange.silent += 1
                return b""
            try:
                if wait:
                    chunk = self._read_until(exchange, room - len(self._rx))
                else:
                    waiting = self._serial.in_waiting
                    chunk = self._serial.read(min(waiting, room)) if waiting else b""
            except (serial.SerialException, OSError, termios.error) as exc:
                raise self._port_lost(exchange, exc) from None
            if not wait and not chunk:
                return None
            self._rx += chunk
            if wait and self._rx.find(self._reply_end) < 0:  # the read's timeout ran out
                self._enter(exchange, exchange.phase + 1)

    def _enter(self, exchange: _Exchange, phase: int) -> None:
        if phase > exchange.phase:
            if exchange.phase == 0:
                self.counters["timeouts"] += 1
            exchange.phase = phase

    def _read_until(self, exchange: _Exchange, size: int) -> bytes:
        """Blocking read of a line until the try's deadline (phase 0) or the end of its late window:
        the port's own timeout for a try just sent, else the time left."""
        rest = (exchange.deadline if exchange.phase == 0 else exchange.late_deadline) - time.monotonic()
        if rest <= 0:
            return b""
        if exchange.phase == 0 and rest >= 0.9 * self.timeout_s:
            return self._serial.read_until(self._reply_end, size)
        self._serial.timeout = rest
        try:
            return self._serial.read_until(self._reply_end, size)
        finally:
            self._serial.timeout = self.timeout_s

    def _skip(self, exchange: _Exchange, raw: bytes) -> bool:
        """Whether a received line is not this try's reply: the command's echo, or an owed reply to an
        earlier line (discarded and counted; an owed reply that cannot be that line's, where this
        one's can, was lost: forgotten)."""
        if self._is_echo(raw):
            return True
        line = self._decode(raw)
        while self._owed:
            owed = self._owed[0]
            if line is not None and self._usable(exchange.command, line) and not self._usable(owed, line):
                self._owed.popleft()  # that reply was lost; this is the command's
                continue
            self._owed.popleft()
            self.counters["discarded_replies"] += 1
            return True
        return False

    def _is_echo(self, raw: bytes) -> bool:
        """With `echo`: whether `raw` is the copy of a line written (then no longer expected)."""
        line = self._decode(raw) if self.echo else None
        if line is None or line not in self._echoes:
            return False
        self._echoes.remove(line)
        return True

    def _port_lost(self, exchange: _Exchange, exc: Exception) -> DeviceError:
        return DeviceError(f"turntable on {self.port}: port lost sending {exchange.line!r} ({exc}); check the "
                           "cable, the device (server) and its power")

    def _decode(self, raw: bytes) -> str | None:
        if not raw.endswith(self._reply_end):
            return None
        try:
            text = raw.decode(self.table.encoding).strip()
        except UnicodeDecodeError:
            return None
        return text if text.isascii() else None


def _ending(name: str | None, default: str) -> bytes:
    """A terminator's bytes from its profile name (CR, LF, CRLF), else the table's."""
    return (TERMINATORS[name] if name else default).encode("ascii")


def _terminator_name(ending: bytes) -> str:
    return next((name for name, text in TERMINATORS.items() if text.encode() == ending), repr(ending))
