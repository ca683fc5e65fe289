"""Fuzzing the turntable driver's reply parsing: whatever bytes come back to a command, the call
returns a value read exactly from the reply it used and inside the table's physical range (paper
Table 1), or raises ProtocolViolation — CommandRefused only for an error reply, DeviceTimeout only for
silence — never another exception, never a value that is no reading, never a hang (hypothesis,
derandomized)."""

import math
import os
import threading
import time
from collections import deque
from unittest import mock

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from arssp_hil.drivers import serial_turntable
from arssp_hil.drivers.serial_tables import TurntableTable
from arssp_hil.drivers.serial_turntable import CommandRefused, TurntableDriver
from arssp_hil.errors import DeviceFault, DeviceTimeout, ProtocolViolation
from arssp_hil.units import deg_to_rad, rad_to_deg

import hang_guard

TABLE = TurntableTable()
RETRIES = 2
CALL_S = 10.0  # bound on one command against the scripted port; reaching it means a hang
TYPED = (ProtocolViolation, DeviceFault, DeviceTimeout)
ANGLE_DEG = 45.0                                      # Table 1: range of motion ±45°
RATE_CEILING_DEG_S = TABLE.readings["rate_deg_s"][1]  # Table 1 says only ≥ 90°/s: the table's ceiling

PURE = settings(max_examples=400, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
PTY = settings(max_examples=30, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])


class ScriptedPort:
    """A `serial.Serial` stand-in: each write queues the next scripted reply (bytes; b"" is
    silence) as received input; `read_until` behaves like pyserial's, stopping at the terminator,
    at `size` bytes, or when the input runs out (the timeout)."""

    def __init__(self):
        self.replies = deque()
        self._input = bytearray()
        self.writes = []

    timeout = 0.05

    @property
    def in_waiting(self):
        return len(self._input)

    def read(self, size=1):
        data = bytes(self._input[:size])
        del self._input[:size]
        return data

    def write(self, data):
        self.writes.append(bytes(data))
        self._input += self.replies.popleft() if self.replies else b""
        return len(data)

    def read_until(self, expected=b"\n", size=None):
        line = bytearray()
        while self._input:
            line.append(self._input.pop(0))
            if line.endswith(expected) or (size is not None and len(line) >= size):
                break
        return bytes(line)

    def close(self):
        pass


@pytest.fixture(scope="module")
def scripted():
    """The port and a fresh driver on it per example: a reply an earlier example's driver still owed
    (its tries timed out) is no concern of this one's."""
    port = ScriptedPort()

    def fresh():
        with mock.patch.object(serial_turntable, "open_port", lambda *args, **kwargs: port):
            return port, TurntableDriver("/dev/fuzz-turntable", timeout_s=0.05, retries=RETRIES, table=TABLE)
    return fresh


def bounded(call):
    return hang_guard.bounded(call, CALL_S, "the driver on a reply")


def _number_text():
    return st.one_of(st.floats().map(repr), st.integers().map(str),
                     st.sampled_from(["nan", "inf", "-inf", "1e999", "1_000", " 12 ", "0x10", "", "+", "."]),
                     st.text(st.sampled_from(list("0123456789+-.eE_ naif")), max_size=20))


def _plausible_number():
    """Numbers that pass as readings unless checked: near and beyond the ranges, in every notation."""
    return st.one_of(st.floats(-2000.0, 2000.0).map(repr), st.floats(-2000.0, 2000.0).map(lambda v: f"{v:.6f}"),
                     st.floats(-2000.0, 2000.0).map(lambda v: f"{v:E}"), st.integers(-200, 200).map(str),
                     st.sampled_from(["45.000000", "45.000001", "-45.0000001", "4.5E+01", "1e300", "99999",
                                      "90", "89.999999", "150", "149.9", "3.7", "-1", "31", "32", "0", "+7"]))


line = st.one_of(
    _number_text(),
    _plausible_number(),
    st.builds(lambda *f: ",".join(f), _number_text(), _number_text(), _number_text(), _number_text()),
    st.builds(lambda *f: ",".join(f), *[_plausible_number()] * 4),
    st.sampled_from([TABLE.ok, "OPEN", "CLOSED", "CLOSE", *TABLE.modes, "ok", "OK OK", "open", "closed",
                     "OPENED", "Closed", "0", "1", "?", "WHEEE", "pos", "POS ", "OFF,OFF", "\x00CLOSED"]),
    st.builds(lambda code, msg: f"ERR {code},{msg}", st.one_of(st.integers(-5, 999), _number_text()),
              st.text(max_size=30)),
    st.text(max_size=2 * TABLE.max_line_bytes),
)
reply = st.one_of(
    line.map(lambda text: text.encode("utf-8") + b"\n"),
    line.map(lambda text: text.encode("utf-8") + b"\r\n"),
    st.binary(max_size=3 * TABLE.max_line_bytes),
    st.just(b""),
)

CALLS = {
    "identify": lambda d: d.identify(),
    "mode": lambda d: d.mode("roll"),
    "read_position": lambda d: d.read_position("pitch"),
    "read_rate": lambda d: d.read_rate("roll"),
    "read_status": lambda d: d.read_status("pitch"),
    "limits": lambda d: d.limits("roll"),
    "interlock_state": lambda d: d.interlock_state(),
    "set_mode": lambda d: d.set_mode("roll", "POS"),
    "move_to": lambda d: d.move_to("pitch", 0.1, rate_rad_s=0.2),
    "interlock": lambda d: d.interlock("close"),
    "stop": lambda d: d.stop(),
}


def _finite(x):
    return isinstance(x, float) and math.isfinite(x)


def _used_line(replies, tries):
    """The reply line the driver read on its last try (what a value must have been read from)."""
    raw = replies[tries - 1]
    return raw[: raw.index(b"\n")].decode("ascii").strip()


def _check_result(name, result, text):
    """`result` of call `name` is a value inside the physical range, read exactly from reply `text`."""
    if name == "identify":
        assert set(result) == {"maker", "model", "serial", "firmware", "port"}
        assert all(isinstance(v, str) and v.isprintable() for v in result.values())
        assert ",".join(result[k] for k in ("maker", "model", "serial", "firmware")) == text
    elif name == "mode":
        assert result in TABLE.modes and result == text
    elif name in ("read_position", "read_rate"):
        limit = ANGLE_DEG if name == "read_position" else RATE_CEILING_DEG_S
        assert _finite(result) and abs(rad_to_deg(result)) <= limit * (1 + 1e-12)
        assert result == deg_to_rad(float(text))
    elif name == "read_status":
        bits = int(text)
        assert 0 <= bits < 1 << (max(TABLE.status_bits.values()) + 1)
        assert result == {flag: bool(bits >> bit & 1) for flag, bit in TABLE.status_bits.items()}
    elif name == "limits":
        assert set(result) == {"min_rad", "max_rad", "max_rate_rad_s", "accel_rad_s2"}
        low, high, rate, accel = (rad_to_deg(result[k]) for k in ("min_rad", "max_rad", "max_rate_rad_s",
                                                                  "accel_rad_s2"))
        assert -ANGLE_DEG * (1 + 1e-12) <= low < high <= ANGLE_DEG * (1 + 1e-12)
        assert rate >= 90.0 * (1 - 1e-12) and accel >= 150.0 * (1 - 1e-12)  # Table 1's "at least"
        assert [result[k] for k in ("min_rad", "max_rad", "max_rate_rad_s", "accel_rad_s2")] == [
            deg_to_rad(float(v)) for v in text.split(",")]
    elif name == "interlock_state":
        assert result == {"OPEN": "open", "CLOSED": "closed"}[text]  # exactly these words, nothing else
    else:
        assert result is None and text == TABLE.ok


def _check_error(exc, replies, tries):
    """A typed error that fits what came back: silence → DeviceTimeout, an error line → CommandRefused."""
    used = replies[:tries]
    if isinstance(exc, DeviceTimeout):
        assert all(r == b"" for r in used)
    elif isinstance(exc, CommandRefused):
        assert _used_line(replies, tries).startswith("ERR ")
    else:
        assert isinstance(exc, ProtocolViolation) and "/dev/fuzz-turntable" in str(exc)


@PURE
@given(name=st.sampled_from(sorted(CALLS)), replies=st.lists(reply, max_size=RETRIES + 2))
@pytest.mark.slow
def test_any_reply_bytes_give_the_value_or_a_typed_error(scripted, name, replies):
    port, driver = scripted()
    port.replies = deque(replies)
    port.writes.clear()
    try:
        result = bounded(lambda: CALLS[name](driver))
    except TYPED as exc:
        if name != "move_to":  # two commands: which replies each used is not tracked here
            _check_error(exc, [*replies, *[b""] * (RETRIES + 1)], len(port.writes))
        return
    assert len(port.writes) <= (2 if name == "move_to" else 1) * (RETRIES + 1)
    if name != "move_to":
        _check_result(name, result, _used_line(replies, len(port.writes)))


@PURE
@given(value_deg=st.floats(-ANGLE_DEG, ANGLE_DEG), garbled=st.lists(reply, max_size=RETRIES))
@pytest.mark.slow
def test_a_good_position_reply_after_garbage_is_read_exactly(scripted, value_deg, garbled):
    port, driver = scripted()
    attempts = [r for r in garbled if b"\n" not in r]  # silence or no line at all
    port.replies = deque([*attempts, f"{value_deg!r}\n".encode()])
    assert bounded(lambda: driver.read_position("roll")) == deg_to_rad(value_deg)


@PURE
@given(magnitude_deg=st.floats(ANGLE_DEG, 1e60, exclude_min=True), sign=st.sampled_from([1.0, -1.0]),
       notation=st.sampled_from(["{!r}", "{:.6f}", "{:E}"]))
def test_a_position_beyond_the_range_of_motion_is_never_a_reading(scripted, magnitude_deg, sign, notation):
    port, driver = scripted()
    text = notation.format(sign * magnitude_deg)
    assume(abs(float(text)) > ANGLE_DEG)  # not rounded back onto the limit by the notation
    port.replies = deque([f"{text}\n".encode()] * (RETRIES + 1))
    port.writes.clear()
    with pytest.raises(ProtocolViolation, match=r"/dev/fuzz-turntable: reply .* to 'POS\? 1' .* outside its range"):
        bounded(lambda: driver.read_position("roll"))
    assert len(port.writes) == RETRIES + 1  # retried, then raised


def _peer(master, replies, stop, answered):
    """The pty master's side: answer each line the driver sends with the next scripted reply;
    `answered[0]` counts the lines dealt with."""
    pending = bytearray()
    while not stop.is_set():
        try:
            data = os.read(master, 4096)
        except OSError:
            return
        pending += data
        while b"\n" in pending:
            del pending[:pending.index(b"\n") + 1]
            if replies:
                os.write(master, replies.popleft())
            answered[0] += 1


@pytest.fixture(scope="module")
def pty_driver():
    master, slave = os.openpty()
    driver = TurntableDriver(os.ttyname(slave), timeout_s=0.05, retries=RETRIES, table=TABLE)
    replies, stop, answered = deque(), threading.Event(), [0]
    peer = threading.Thread(target=_peer, args=(master, replies, stop, answered), daemon=True)
    peer.start()

    def idle(timeout_s=CALL_S):
        """Every line the driver sent has been answered: nothing of an earlier example can still
        reach the driver (whose next command flushes what already arrived)."""
        deadline = time.monotonic() + timeout_s
        while answered[0] < driver.counters["commands"] + driver.counters["resends"]:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.001)
        return True
    yield driver, replies, idle
    stop.set()
    driver.close()
    os.close(slave)
    os.close(master)
    peer.join(CALL_S)


@PTY
@given(name=st.sampled_from(["identify", "read_position", "read_status", "limits", "stop"]),
       replies=st.lists(reply.filter(bool), max_size=RETRIES + 1))
@pytest.mark.slow
def test_real_driver_over_a_pty_gives_the_value_or_a_typed_error(pty_driver, name, replies):
    """On a loaded host a reply can arrive after the driver's 50 ms timeout and be read as the answer
    to its resend: the value must then be one that a reply sent for this call gives exactly."""
    driver, queue, peer_idle = pty_driver
    assert peer_idle(), "the peer still answers an earlier example's line"
    queue.clear()
    queue.extend(replies)
    before = driver.counters["commands"] + driver.counters["resends"]
    try:
        result = bounded(lambda: CALLS[name](driver))
    except TYPED:
        return
    tries = driver.counters["commands"] + driver.counters["resends"] - before
    failures = []
    for used in range(tries, 0, -1):  # the last try's reply first, then earlier ones arriving late
        if b"\n" not in replies[used - 1]:
            continue
        try:
            _check_result(name, result, _used_line(replies, used))
            return
        except AssertionError as exc:
            failures.append(exc)
    raise failures[0] if failures else AssertionError(f"{name} returned {result!r} with no reply line sent")
