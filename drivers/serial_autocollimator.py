"""Driver of the two-axis autocollimator over pyserial, reading drivers/autocollimator_lines.yaml.

A background thread reads the port for as long as the driver is open. Each measurement line becomes a
`Sample` (host receive time, a running counter, x and y in rad, validity, status, kind) in a bounded
deque; the info line is kept for `identify()`. Bytes that do not form a known line (garbage, a line cut
short and run into the next, an overlong run without a terminator) are counted and skipped, and the
stream goes on. Readings whose status is not in the format's `valid_status` are kept but flagged
invalid and never averaged in. A line in the measurement format whose reading is impossible (beyond
the acquisition range, or not a number of the template's grammar) is no sample: it is counted
(`bad_readings`), and past the file's `bad_readings` thresholds it is a `ProtocolViolation`; a
single-shot reply that is impossible fails its `single()` at once.

The reader thread's errors — that violation, or the port failing under it (hung up, a device server
gone: a `DeviceError`) — reach the caller: the next public call raises it (`counter`, `samples_since`,
`latest`, `mean`, `wait_for_count` and every command), and once the port is lost every command raises
it again; the samples received before stay readable. The counter, not the host clock, is what the
bench uses to pick a window of samples (`samples_since`, `wait_for_count`): the twin streams in
virtual time. `bytes_read` counts every byte taken from the port once its lines are handled;
`wait_for_bytes(n)` lets an in-process lockstep bench wait until the reader has caught up with
what its twin wrote (so a line counts in the cycle that produced it, however late the thread runs).
`AutocollimatorDriver` implements `Autocollimator` (`autocollimator.py`).
"""

import logging
import math
import termios
import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import serial

from arssp_hil.errors import DeviceError, DeviceFault, DeviceTimeout, ProtocolViolation
from arssp_hil.text import excerpt
from arssp_hil.units import arcsec_to_rad

from .autocollimator import Autocollimator, Sample
from .serial_port import open_port
from .serial_tables import FIELD_GRAMMAR, TERMINATORS, BadReply, LineFormat, parse_framing

log = logging.getLogger(__name__)

_POLL_S = 0.05


@dataclass(frozen=True)
class MeanReading:
    x_rad: float
    y_rad: float
    n_valid: int
    n_invalid: int
    std_x_rad: float  # sample standard deviation of the valid readings (0 for one)
    std_y_rad: float


class AutocollimatorDriver(Autocollimator):
    def __init__(self, port: str, baudrate: int = 115200, timeout_s: float = 1.0, line_format: str = "elcomat",
                 framing: str | tuple | None = None, history: int = 4096, *,
                 command_terminator: str | None = None, reply_terminator: str | None = None):
        self.format = LineFormat.load(line_format)
        if isinstance(framing, str):
            framing = parse_framing(framing, "devices.autocollimator.framing")
        self.framing = tuple(framing or self.format.framing)
        self.port = port
        self.baudrate = int(baudrate)
        self.timeout_s = float(timeout_s)
        self._serial = open_port("autocollimator", port, baudrate, timeout_s, self.framing)
        self._serial.timeout = _POLL_S
        self._kinds = {code: kind for kind, code in self.format.types.items()}
        self._command_end = TERMINATORS.get(command_terminator, self.format.command_terminator).encode("ascii")
        self._end = TERMINATORS.get(reply_terminator, self.format.line_terminator).encode("ascii")  # whole
        self._samples = deque(maxlen=history)
        self._cond = threading.Condition()
        self._info = None
        self._bad_info = None  # a ProtocolViolation for an info line that is no identity
        self._bad_single = None  # a ProtocolViolation for an impossible single-shot reply
        self._count = 0
        self.bytes_read = 0
        self.bytes_sent = 0  # command bytes written to the port
        self.counters = {"lines": 0, "garbage": 0, "invalid": 0, "bad_readings": 0}
        self.streaming = False
        self.read_error = None  # the reader thread's last error (a DeviceError), also raised to the caller
        self._pending = None    # read_error, until a public call has raised it
        self._lost = None       # the port failed under the reader: every command raises this
        self._bad_in_a_row = 0
        self._recent_bad = deque(maxlen=self.format.bad_readings["window_lines"])
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read_loop, name="autocollimator-reader", daemon=True)
        self._thread.start()

    @classmethod
    def from_config(cls, config: Mapping, port: str | None = None) -> "AutocollimatorDriver":
        """From the profile section `devices.autocollimator`; `port` overrides it (a twin's slave path)."""
        return cls(port or config["port"], baudrate=config["baudrate"], timeout_s=config["timeout_s"],
                   line_format=config.get("line_format", "elcomat"), framing=config.get("framing"),
                   command_terminator=config.get("command_terminator"), reply_terminator=config.get("reply_terminator"))

    @property
    def rate_hz(self) -> float:
        """The line format's measuring rate (`instrument.rate_hz`)."""
        return float(self.format.instrument["rate_hz"])

    # --- commands -------------------------------------------------------------------------------
    def identify(self) -> dict:
        """{model, serial, firmware, focal_length_mm, rate_hz, port} from the info line."""
        with self._cond:
            self._raise_pending(command=True)
            self._info = self._bad_info = None
            self._send("info")
            if not self._cond.wait_for(lambda: self._info is not None or self._bad_info is not None
                                       or self._pending is not None, self.timeout_s):
                raise self._timeout("no info reply")
            self._raise_pending()
            if self._bad_info is not None:
                raise self._bad_info
            return {**self._info, "port": self.port}

    def single(self) -> Sample:
        """One single-shot reading (which may be flagged invalid); ProtocolViolation if it is impossible."""
        with self._cond:
            self._raise_pending(command=True)
            start = self._count
            self._bad_single = None
            self._send("single")
            answered = (lambda: self._first_single_after(start) is not None or self._bad_single is not None
                        or self._pending is not None)
            if not self._cond.wait_for(answered, self.timeout_s):
                raise self._timeout("no single-shot reading")
            self._raise_pending()
            if self._bad_single is not None:
                raise self._bad_single
            return self._first_single_after(start)

    def start_continuous(self) -> None:
        """Start the stream (one line per measuring period); it does not wait for the first line."""
        with self._cond:
            self._raise_pending(command=True)
            self._send("continuous")
            self.streaming = True

    def stop(self) -> None:
        """End the stream (lines already on their way are still read)."""
        with self._cond:
            self._raise_pending(command=True)
            self._send("stop")
            self.streaming = False

    # --- samples --------------------------------------------------------------------------------
    @property
    def counter(self) -> int:
        """Readings received so far (the last sample's counter; impossible readings are no samples)."""
        with self._cond:
            self._raise_pending()
            return self._count

    def samples_since(self, counter: int) -> list[Sample]:
        """Every kept sample with a counter above `counter`, oldest first."""
        with self._cond:
            self._raise_pending()
            return [s for s in self._samples if s.counter > counter]

    def latest(self) -> Sample | None:
        with self._cond:
            self._raise_pending()
            return self._samples[-1] if self._samples else None

    def wait_for_count(self, count: int, timeout_s: float | None = None) -> None:
        """Block until the counter reaches `count` (DeviceTimeout otherwise; the lost port's DeviceError
        if it fails first)."""
        with self._cond:
            self._raise_pending()
            self._cond.wait_for(lambda: self._count >= count or self._pending is not None or self._lost is not None,
                                timeout_s or self.timeout_s)
            self._raise_pending()
            if self._count < count:
                self._raise_pending(command=True)
                raise self._timeout(f"{self._count} of {count} readings")

    def wait_for_bytes(self, n_bytes: int, timeout_s: float) -> None:
        """Block until the reader has read and handled `n_bytes` bytes from the port in all
        (DeviceTimeout otherwise; the lost port's DeviceError if it fails first)."""
        with self._cond:
            if self.bytes_read >= n_bytes:
                return
            self._cond.wait_for(lambda: self.bytes_read >= n_bytes or self._lost is not None, timeout_s)
            if self.bytes_read < n_bytes:
                self._raise_pending(command=True)
                raise DeviceTimeout(f"autocollimator on {self.port}: {self.bytes_read} of the {n_bytes} bytes "
                                    f"the twin wrote read within {timeout_s} s")

    def mean(self, window: int | Sequence[Sample]) -> MeanReading:
        """Mean of the valid readings among the last `window` samples (or of the samples given)."""
        with self._cond:
            self._raise_pending()
            samples = (list(self._samples)[-window:] if window > 0 else []) if isinstance(window, int) else list(window)
        valid = [s for s in samples if s.valid]
        if not valid:
            raise DeviceFault(f"autocollimator on {self.port}: no valid reading among {len(samples)} samples "
                              f"({self._describe_invalid(samples)})")
        n = len(valid)
        mx = math.fsum(s.x_rad for s in valid) / n
        my = math.fsum(s.y_rad for s in valid) / n
        sx = math.sqrt(math.fsum((s.x_rad - mx) ** 2 for s in valid) / (n - 1)) if n > 1 else 0.0
        sy = math.sqrt(math.fsum((s.y_rad - my) ** 2 for s in valid) / (n - 1)) if n > 1 else 0.0
        return MeanReading(mx, my, n, len(samples) - n, sx, sy)

    def status(self) -> dict:
        """A plain dict for status tables: port, line format, stream state, counters, last reading, and
        the reader's last error (None; status() itself never raises it)."""
        with self._cond:
            last = self._samples[-1] if self._samples else None
        return {"port": self.port, "baudrate": self.baudrate, "line_format": self.format.name,
                "streaming": self.streaming, "samples": self._count, **self.counters,
                "error": None if self.read_error is None else str(self.read_error),
                "last": None if last is None else {"x_rad": last.x_rad, "y_rad": last.y_rad, "valid": last.valid,
                                                    "status": self.format.status.get(last.status, "unknown")}}

    def close(self) -> None:
        """Stop the reader thread and close the port."""
        self._stop.set()
        self._thread.join()
        self._serial.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- the wire -------------------------------------------------------------------------------
    def _send(self, command: str) -> None:
        data = self.format.commands[command].encode(self.format.encoding) + self._command_end
        try:
            self._serial.write(data)
            self.bytes_sent += len(data)
        except serial.SerialTimeoutException:
            raise DeviceTimeout(f"autocollimator on {self.port}: could not send {command!r} within "
                                f"{self.timeout_s} s (the port does not take output)") from None
        except (serial.SerialException, OSError, termios.error) as exc:
            with self._cond:
                self._lost = self.read_error = self._port_lost(f"sending {command!r}", exc)
            raise self._lost from None

    def _port_lost(self, doing: str, exc: Exception) -> DeviceError:
        return DeviceError(f"autocollimator on {self.port}: port lost {doing} ({exc}); check the cable, the "
                           "device (server) and its power")

    def _raise_pending(self, command: bool = False) -> None:
        """Raise the reader's error at the first call after it; once the port is lost, at every command.
        Called holding the condition."""
        error, self._pending = self._pending, None
        if error is None and command:
            error = self._lost
        if error is not None:
            raise type(error)(*error.args)

    def _timeout(self, what: str) -> DeviceTimeout:
        hint = f"; {self.counters['garbage']} garbage lines seen" if self.counters["garbage"] else ""
        settings = f"{self.baudrate} baud {''.join(map(str, self.framing))}"
        return DeviceTimeout(f"autocollimator on {self.port}: {what} within {self.timeout_s} s{hint}; "
                             f"check the device is on and set to {settings}")

    def _first_single_after(self, counter: int) -> Sample | None:
        return next((s for s in self._samples if s.counter > counter and s.kind == "single"), None)

    def _describe_invalid(self, samples: list[Sample]) -> str:
        kinds = {self.format.status.get(s.status, f"status {s.status}") for s in samples}
        return ", ".join(sorted(kinds)) or "none received"

    def _read_loop(self) -> None:
        pending = bytearray()
        skipping = False  # inside an overlong run, already counted: drop up to the next terminator
        while not self._stop.is_set():
            try:
                data = self._serial.read(self._serial.in_waiting or 1)
            except (serial.SerialException, OSError, termios.error) as exc:
                with self._cond:
                    self._lost = self._pending = self.read_error = self._port_lost("reading", exc)
                    self._cond.notify_all()
                log.error("%s", self.read_error)
                return
            if not data:
                continue
            pending += data
            while (end := pending.find(self._end)) >= 0:  # the whole terminator sequence ends a line
                line = bytes(pending[:end])
                del pending[:end + len(self._end)]
                if not skipping:
                    self._handle(line, time.monotonic())
                skipping = False
            if len(pending) > self.format.max_line_bytes:
                del pending[:len(pending) - _partial_terminator(pending, self._end)]
                if not skipping:
                    with self._cond:
                        self.counters["garbage"] += 1
                skipping = True
            with self._cond:
                self.bytes_read += len(data)
                self._cond.notify_all()

    def _handle(self, raw: bytes, t_host_s: float) -> None:
        try:
            text = raw.decode(self.format.encoding).strip()
        except UnicodeDecodeError:
            text = None
        if text == "":
            return
        with self._cond:
            try:
                reading = None if text is None else self.format.read_measurement(text)
            except BadReply as why:
                self._bad_reading(text, why)
                return
            if reading is not None:
                sample = self._sample(reading, t_host_s)
                self.counters["lines"] += 1
                self.counters["invalid"] += not sample.valid
                self._samples.append(sample)
                self._bad_in_a_row = 0
                self._recent_bad.append(False)
            elif text is not None and (info := self.format.info.parse(text)) is not None:
                self.counters["lines"] += 1
                bad = [name for name, value in info.items() if not FIELD_GRAMMAR["text"].fullmatch(value)]
                if bad:
                    self._bad_info = ProtocolViolation(
                        f"autocollimator on {self.port}: info line '{excerpt(text)}' is no identity: "
                        f"{', '.join(bad)} not printable ASCII")
                else:
                    self._info = info
            else:
                self.counters["garbage"] += 1
                return
            self._cond.notify_all()

    def _sample(self, reading: tuple[int, int, float, float], t_host_s: float) -> Sample:
        kind, status, x_arcsec, y_arcsec = reading
        self._count += 1
        return Sample(t_host_s, self._count, arcsec_to_rad(x_arcsec), arcsec_to_rad(y_arcsec),
                      status in self.format.valid_status, status, self._kinds[kind])

    def _bad_reading(self, text: str, why: BadReply) -> None:
        """Count an impossible reading; past a threshold it is the reader's error (held: the condition)."""
        self.counters["bad_readings"] += 1
        self._bad_in_a_row += 1
        self._recent_bad.append(True)
        kind = self._kinds[int(self.format.measurement.parse(text)["type"])]
        what = (f"autocollimator on {self.port}: impossible reading '{excerpt(text)}' in reply to "
                f"{self.format.commands[kind]!r} ({kind}): {why}")
        limits, in_window = self.format.bad_readings, sum(self._recent_bad)
        if kind == "single":
            self._bad_single = ProtocolViolation(what)
        elif self._bad_in_a_row >= limits["in_a_row"] or in_window >= limits["in_window"]:
            how = (f"{self._bad_in_a_row} in a row" if self._bad_in_a_row >= limits["in_a_row"]
                   else f"{in_window} among the last {len(self._recent_bad)} measurement lines")
            self.read_error = ProtocolViolation(f"{what}; {how}, the limit is {limits['in_a_row']} in a row or "
                                                f"{limits['in_window']} in {limits['window_lines']} lines")
            self._pending = self._pending or self.read_error
            self._bad_in_a_row = 0
            self._recent_bad.clear()
            log.error("%s", self.read_error)
        self._cond.notify_all()


def _partial_terminator(pending: bytearray, end: bytes) -> int:
    """How many of `pending`'s last bytes begin the terminator `end` (a CR whose LF is still on
    the wire): they stay when an overlong run is dropped, or that line's end would be lost."""
    for k in range(min(len(end) - 1, len(pending)), 0, -1):
        if pending.endswith(end[:k]):
            return k
    return 0
