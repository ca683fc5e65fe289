"""Fuzzing the autocollimator's line parser (the driver's background reader): whatever bytes arrive,
each line becomes a Sample read exactly from it and inside the ±1500″ acquisition range, the info
reply, one counted garbage line or one counted impossible reading (which past its threshold raises
ProtocolViolation from the next call, never passes as a value); the reader thread never dies, and
valid lines after the garbage are still read (hypothesis, derandomized)."""

import math
import os
import threading
import time
from collections import deque
from unittest import mock

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arssp_hil.drivers import serial_autocollimator
from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_tables import LineFormat
from arssp_hil.errors import ProtocolViolation
from arssp_hil.units import arcsec_to_rad

FORMAT = LineFormat.load("elcomat")
MAX_LINE = FORMAT.max_line_bytes
ACQUISITION_ARCSEC = 1500.0  # Table 2: the 3000″ × 3000″ acquisition range
WAIT_S = 10.0  # generous bound for the reader to drain what was fed; reaching it means a hang

PURE = settings(max_examples=300, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
PTY = settings(max_examples=40, derandomize=True, deadline=None,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


class ScriptedPort:
    """Stands in for the `serial.Serial` under the reader thread: hands out the chunks fed to it.

    `wait_idle` returns once the reader has asked for more with nothing left, i.e. it has handled
    every chunk fed so far."""

    def __init__(self):
        self.timeout = None
        self._chunks = deque()
        self._cond = threading.Condition()
        self._idle = False

    @property
    def in_waiting(self):
        with self._cond:
            return len(self._chunks[0]) if self._chunks else 0

    def read(self, size=1):
        with self._cond:
            if not self._chunks:
                self._idle = True
                self._cond.notify_all()
                self._cond.wait(self.timeout)
                if not self._chunks:
                    return b""
            self._idle = False
            chunk = self._chunks.popleft()
            if len(chunk) > size:
                self._chunks.appendleft(chunk[size:])
                chunk = chunk[:size]
            return chunk

    def write(self, data):
        return len(data)

    def close(self):
        pass

    def feed(self, chunks):
        with self._cond:
            self._idle = False
            self._chunks.extend(c for c in chunks if c)
            self._cond.notify_all()

    def wait_idle(self, reader):
        """True once `reader` (a thread) has drained every chunk; False if it died or WAIT_S passed."""
        deadline = time.monotonic() + WAIT_S
        with self._cond:
            while not (self._idle and not self._chunks):
                if not reader.is_alive() or time.monotonic() > deadline:
                    return False
                self._cond.wait(0.05)
            return True


class Drivers:
    """One driver reused across examples; a fresh one after a failure killed its reader (so
    hypothesis shrinks against a live reader, not a dead one)."""

    def __init__(self, make):
        self._make, self._current = make, None

    def get(self):
        """(port or pty master, driver)."""
        if self._current is None or not self._current[1]._thread.is_alive():
            self.close()
            self._current = self._make()
        return self._current[:2]

    def close(self):
        if self._current is not None:
            self._current[2]()
            self._current = None


def _scripted_driver():
    port = ScriptedPort()
    with mock.patch.object(serial_autocollimator, "open_port", lambda *args, **kwargs: port):
        driver = AutocollimatorDriver("/dev/fuzz-autocollimator", history=100_000)
    return port, driver, driver.close


@pytest.fixture(scope="module")
def scripted():
    drivers = Drivers(_scripted_driver)
    yield drivers
    drivers.close()


def measurement(kind, status, x_arcsec, y_arcsec):
    return FORMAT.measurement.format(type=FORMAT.types[kind], status=status, x_arcsec=x_arcsec,
                                     y_arcsec=y_arcsec)


arcsec = st.floats(min_value=-ACQUISITION_ARCSEC, max_value=ACQUISITION_ARCSEC)
beyond = st.floats(ACQUISITION_ARCSEC + 0.005, 99_999.0).flatmap(lambda v: st.sampled_from([v, -v]))
well_formed = st.builds(measurement, st.sampled_from(sorted(FORMAT.types)), st.sampled_from(sorted(FORMAT.status)),
                        arcsec, arcsec)
impossible_number = st.one_of(beyond.map(lambda v: f"{v:+08.2f}"),  # beyond the range; then not the template's form:
                              arcsec.map(lambda v: f"{v:+09.3f}"), arcsec.map(lambda v: f"{abs(v):.2f}"),
                              st.sampled_from(["-1e300", "+5000.00", "+1500.01", "1e3", "+0012.3", "+12"]))
impossible = st.builds(lambda kind, status, x, y, swap: " ".join([str(FORMAT.types[kind]), str(status),
                                                                   *((y, x) if swap else (x, y))]),
                       st.sampled_from(sorted(FORMAT.types)), st.sampled_from(sorted(FORMAT.status)),
                       impossible_number, arcsec.map(lambda v: f"{v:+08.2f}"), st.booleans())
line_chars = st.sampled_from(list("0123456789+-.eE_ infaINFOn,\t\r\x0b\x0c"))


def _mutate(text, data):
    i = data.draw(st.integers(0, len(text)))
    return text[:i] + data.draw(st.text(line_chars, max_size=3)) + text[i + data.draw(st.integers(0, 3)):]


def chunked(data, payload):
    """`payload` cut at hypothesis-chosen points (partial lines, one byte at a time, all at once)."""
    cuts = sorted(data.draw(st.lists(st.integers(0, len(payload)), max_size=12)))
    return [payload[a:b] for a, b in zip([0, *cuts], [*cuts, len(payload)])]


any_line = st.one_of(
    st.binary(max_size=3 * MAX_LINE),
    st.text(line_chars, max_size=2 * MAX_LINE).map(str.encode),
    st.text(max_size=MAX_LINE).map(lambda s: s.encode("utf-8")),
    well_formed.map(str.encode),
    impossible.map(str.encode),
).map(lambda raw: raw.replace(b"\n", b" "))


def _blank(raw):
    try:
        return raw.decode("ascii").strip() == ""
    except UnicodeDecodeError:
        return False


def _check_sample(sample):
    limit = arcsec_to_rad(ACQUISITION_ARCSEC)
    assert math.isfinite(sample.x_rad) and math.isfinite(sample.y_rad)
    assert abs(sample.x_rad) <= limit and abs(sample.y_rad) <= limit
    assert sample.status in FORMAT.status and sample.kind in FORMAT.types
    assert sample.valid == (sample.status in FORMAT.valid_status)


def raised(call):
    """(result, None) or (None, the ProtocolViolation the call raised)."""
    try:
        return call(), None
    except ProtocolViolation as exc:
        return None, exc


def settle(driver):
    """Take any violation an earlier example left pending, so each example starts clean."""
    raised(driver.latest)


@PURE
@given(data=st.data(), line=any_line, mutate=st.booleans())
@pytest.mark.slow
def test_any_line_becomes_a_sample_the_info_reply_or_one_garbage_count(scripted, data, line, mutate):
    port, driver = scripted.get()
    if mutate:
        line = _mutate(line.decode("latin-1"), data).replace("\n", " ").encode("latin-1")
    settle(driver)
    before_counter, before = driver.counter, dict(driver.counters)
    port.feed(chunked(data, line + b"\r\n"))
    assert port.wait_idle(driver._thread), "the reader did not drain one line"
    assert driver._thread.is_alive()
    new = {key: driver.counters[key] - before[key] for key in ("lines", "garbage", "bad_readings")}
    sample, violation = raised(driver.latest)
    if not _blank(line):
        assert sum(new.values()) == 1
    elif len(line) + 1 <= MAX_LINE:
        assert sum(new.values()) == 0
    else:  # an overlong blank run: skipped if it came in one piece, one garbage count if cut up
        assert new["lines"] == new["bad_readings"] == 0 and new["garbage"] in (0, 1)
    if violation is not None:  # raised only when this line was an impossible reading past the threshold
        assert new["bad_readings"] == 1 and "/dev/fuzz-autocollimator" in str(violation)
        sample = driver.latest()
    new_samples = driver.status()["samples"] - before_counter
    assert new_samples <= new["lines"]
    if new_samples:
        _check_sample(sample)
        fields = FORMAT.measurement.parse(line.decode("ascii"))
        assert sample.x_rad == arcsec_to_rad(float(fields["x_arcsec"]))
        assert sample.y_rad == arcsec_to_rad(float(fields["y_arcsec"]))
        assert sample.status == int(fields["status"])


@PURE
@given(well_formed)
def test_every_well_formed_measurement_line_is_read_back(scripted, line):
    port, driver = scripted.get()
    settle(driver)
    before = driver.counter
    port.feed([line.encode() + b"\r\n"])
    assert port.wait_idle(driver._thread)
    fields = FORMAT.measurement.parse(line)
    assert driver.counter == before + 1
    sample = driver.latest()
    _check_sample(sample)
    assert (sample.x_rad, sample.y_rad) == (arcsec_to_rad(float(fields["x_arcsec"])),
                                            arcsec_to_rad(float(fields["y_arcsec"])))


garbage_line = st.tuples(st.binary(max_size=MAX_LINE - 4), st.integers(0x80, 0xFF)).map(
    lambda t: (t[0][: len(t[0]) // 2] + bytes([t[1]]) + t[0][len(t[0]) // 2:]).replace(b"\n", b"?"))
overlong_run = st.tuples(st.integers(MAX_LINE + 1, 100_000),  # no whitespace: never blank, never parses
                         st.lists(st.integers(0x21, 0xFF), min_size=1, max_size=16).map(bytes)).map(
    lambda t: (t[1] * (t[0] // len(t[1]) + 1))[: t[0]])
stream_item = st.one_of(
    well_formed.map(lambda line: ("sample", line)),
    garbage_line.map(lambda raw: ("garbage", raw)),
    overlong_run.map(lambda raw: ("garbage", raw)),
    st.sampled_from([b"", b" ", b"\r", b"\t \x0b"]).map(lambda raw: ("blank", raw)),
)


def test_an_overlong_run_cut_between_its_cr_and_lf_still_ends_at_that_terminator(scripted):
    """The run is dropped while its CR has come and its LF not yet: the CR is kept, so the line
    after it is its own line (one more garbage count), not the tail of the dropped run."""
    port, driver = scripted.get()
    settle(driver)
    before = driver.counters["garbage"]
    port.feed([b"X" * (MAX_LINE + 10) + b"\r", b"\n\x90junk\r\n"])
    assert port.wait_idle(driver._thread)
    assert driver.counters["garbage"] - before == 2


@PURE
@given(data=st.data(), items=st.lists(stream_item, max_size=12))
@pytest.mark.slow
def test_a_stream_of_lines_garbage_and_overlong_runs_in_any_chunking(scripted, data, items):
    port, driver = scripted.get()
    settle(driver)
    before_counter, before_garbage = driver.counter, driver.counters["garbage"]
    payload = b"".join((raw.encode() if isinstance(raw, str) else raw) + b"\r\n" for _, raw in items)
    port.feed(chunked(data, payload))
    assert port.wait_idle(driver._thread), "the reader did not drain the stream"
    assert driver._thread.is_alive() and raised(driver.latest)[1] is None
    expected = [FORMAT.measurement.parse(raw) for what, raw in items if what == "sample"]
    got = driver.samples_since(before_counter)
    assert len(got) == len(expected)
    for sample, fields in zip(got, expected):
        _check_sample(sample)
        assert sample.x_rad == arcsec_to_rad(float(fields["x_arcsec"]))
    assert driver.counters["garbage"] - before_garbage == sum(what == "garbage" for what, _ in items)


continuous_impossible = impossible.filter(lambda line: line.startswith(f"{FORMAT.types['continuous']} "))


@settings(PURE, max_examples=60)
@given(items=st.lists(st.one_of(continuous_impossible.map(lambda line: (True, line)),
                                well_formed.map(lambda line: (False, line))), max_size=12))
@pytest.mark.slow
def test_impossible_readings_are_never_samples_and_past_the_threshold_raise_once(items):
    port, driver, close = _scripted_driver()  # a fresh driver: the thresholds count from zero
    try:
        port.feed([line.encode() + b"\r\n" for _, line in items])
        assert port.wait_idle(driver._thread)
        run = total = 0
        tripped = False
        for bad, _ in items:  # drivers/autocollimator_lines.yaml bad_readings: 3 in a row or 5 in 250 lines
            run, total = (run + 1, total + 1) if bad else (0, total)
            if bad and (run >= 3 or total >= 5):
                tripped, run, total = True, 0, 0
        samples, violation = raised(lambda: driver.samples_since(0))
        assert (violation is not None) == tripped
        if violation is not None:
            assert "/dev/fuzz-autocollimator" in str(violation)
            assert "acquisition range" in str(violation) or "not a reading like" in str(violation)
            samples = driver.samples_since(0)  # raised once; what was received stays readable
        assert [s.x_rad for s in samples] == [arcsec_to_rad(float(FORMAT.measurement.parse(line)["x_arcsec"]))
                                              for bad, line in items if not bad]
        assert driver.counters["bad_readings"] == sum(bad for bad, _ in items)
    finally:
        close()


def _pty_driver():
    master, slave = os.openpty()
    driver = AutocollimatorDriver(os.ttyname(slave), timeout_s=WAIT_S)

    def close():
        driver.close()
        os.close(master)
        os.close(slave)

    return master, driver, close


@pytest.fixture(scope="module")
def pty_driver():
    drivers = Drivers(_pty_driver)
    yield drivers
    drivers.close()


def _write_all(fd, payload):
    """Write `payload` to the pty master from a helper thread; fail if it blocks for WAIT_S."""
    def push():
        view = memoryview(payload)
        while view:
            view = view[os.write(fd, view):]

    writer = threading.Thread(target=push, daemon=True)
    writer.start()
    writer.join(WAIT_S)
    assert not writer.is_alive(), "writing to the pty blocked: the reader stopped reading"


@PTY
@given(garbage=st.binary(max_size=4096), x_arcsec=st.lists(arcsec, min_size=1, max_size=3))
def test_real_driver_over_a_pty_survives_garbage_and_reads_the_lines_after_it(pty_driver, garbage, x_arcsec):
    master, driver = pty_driver.get()
    lines = [measurement("continuous", 0, x, -x) for x in x_arcsec]
    _write_all(master, garbage + b"\r\n" + "".join(line + "\r\n" for line in lines).encode())
    expected = [arcsec_to_rad(float(FORMAT.measurement.parse(line)["x_arcsec"])) for line in lines]
    deadline = time.monotonic() + WAIT_S
    while [s.x_rad for s in list(driver._samples)[-len(lines):]] != expected:
        assert driver._thread.is_alive() and driver.read_error is None, driver.read_error
        assert time.monotonic() < deadline, "valid lines after the garbage were not read"
        time.sleep(0.002)
    assert driver._thread.is_alive() and driver.read_error is None
    assert all(s.valid and s.kind == "continuous" for s in list(driver._samples)[-len(lines):])
