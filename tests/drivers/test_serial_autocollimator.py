"""The autocollimator driver against its twin over real ptys (SPEC §4, §9; paper Table 2)."""

import os
import tty

import numpy as np
import pytest

from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.errors import DeviceError, DeviceFault, DeviceTimeout, ProtocolViolation, UsageError
from arssp_hil.sim.serial_autocollimator import AutocollimatorTwin
from arssp_hil.sim.serial_autocollimator_optics import Optics
from arssp_hil.drivers.serial_tables import LineFormat
from arssp_hil.units import arcsec_to_rad, rad_to_arcsec


class Mirror:
    """A settable residual (x, y) in arcsec, as the plant's boresight error would be."""

    def __init__(self, x_arcsec=0.0, y_arcsec=0.0):
        self.x_arcsec, self.y_arcsec = x_arcsec, y_arcsec

    def __call__(self):
        return arcsec_to_rad(self.x_arcsec), arcsec_to_rad(self.y_arcsec)


@pytest.fixture
def rig():
    mirror = Mirror(5.0, -300.0)
    twin = AutocollimatorTwin(mirror, seed=11)
    driver = AutocollimatorDriver(twin.slave_path, baudrate=115200, timeout_s=1.0)
    yield mirror, twin, driver
    driver.close()
    twin.close()


def _run(twin, driver, seconds, dt_s=0.001):
    for _ in range(round(seconds / dt_s)):
        twin.advance(dt_s)
    driver.wait_for_count(twin.lines_written)


def test_identify_and_status(rig):
    _, twin, driver = rig
    ident = driver.identify()
    assert ident["model"] == "NORMAT5000" and float(ident["rate_hz"]) == 25.0 and ident["port"] == twin.slave_path
    status = driver.status()
    assert status["line_format"] == "elcomat" and status["streaming"] is False and status["last"] is None


def test_single_shot_reads_the_residual_in_radians(rig):
    _, _, driver = rig
    sample = driver.single()
    assert sample.kind == "single" and sample.valid and sample.counter == 1
    assert rad_to_arcsec(sample.x_rad) == pytest.approx(5.0, abs=0.1)
    assert rad_to_arcsec(sample.y_rad) == pytest.approx(-300.0, abs=0.5)


def test_continuous_mode_streams_at_25_hz_of_virtual_time(rig):
    mirror, twin, driver = rig
    driver.start_continuous()
    driver.identify()  # the twin has seen the start command before time moves
    _run(twin, driver, 2.0)
    samples = driver.samples_since(0)
    assert len(samples) == 50 and [s.counter for s in samples] == list(range(1, 51))
    assert all(s.kind == "continuous" and s.valid for s in samples)
    mirror.x_arcsec = 12.0
    _run(twin, driver, 0.4)
    window = driver.samples_since(50)
    assert len(window) == 10
    mean = driver.mean(window)
    assert rad_to_arcsec(mean.x_rad) == pytest.approx(12.0, abs=0.2) and mean.n_valid == 10
    assert 0.0 < rad_to_arcsec(mean.std_x_rad) < 0.1
    driver.stop()
    driver.identify()
    _run(twin, driver, 1.0)
    assert driver.counter == 60 and driver.counters["garbage"] == 0


def test_out_of_range_and_no_signal_are_flagged_and_never_averaged(rig):
    mirror, twin, driver = rig
    driver.start_continuous()
    driver.identify()
    mirror.x_arcsec = 1200.0  # inside acquisition, outside the accuracy range
    _run(twin, driver, 0.2)
    mirror.x_arcsec = 2000.0  # beyond acquisition
    _run(twin, driver, 0.2)
    mirror.x_arcsec = 1.0
    twin.set_signal(False)
    _run(twin, driver, 0.2)
    twin.set_signal(True)
    _run(twin, driver, 0.2)
    samples = driver.samples_since(0)
    assert [s.status for s in samples] == [1] * 5 + [2] * 5 + [2] * 5 + [0] * 5
    assert driver.counters["invalid"] == 15
    mean = driver.mean(samples)
    assert mean.n_valid == 5 and mean.n_invalid == 15
    assert rad_to_arcsec(mean.x_rad) == pytest.approx(1.0, abs=0.1)
    with pytest.raises(DeviceFault, match="no valid reading.*no signal"):
        driver.mean(samples[5:15])


def _fake_device():
    """A raw pty whose far end the test writes itself; returns (path, send(bytes), close)."""
    master, slave = os.openpty()
    tty.setraw(slave)

    def close():
        os.close(master)
        os.close(slave)

    return os.ttyname(slave), lambda data: os.write(master, data), close


def test_garbage_and_partial_lines_are_counted_and_skipped_and_the_stream_goes_on():
    good = b"2 0 +0001.00 -0002.00\r\n"
    chunks = [
        good,
        b"\xff\xfe\x00\x13\r\n",                 # binary garbage
        b"2 0 +00",                              # a line cut short, run into the next
        good,
        b"7 0 +0001.00 -0002.00\r\n",            # unknown type
        b"2 0 +0001.00\r\n",                     # a field missing
        b"#" * 100, b"#" * 100,                  # a long run with no terminator, in two writes
        b"\r\n" + good + good,
    ]
    path, send, close = _fake_device()
    try:
        with AutocollimatorDriver(path, timeout_s=1.0) as driver:
            for chunk in chunks:
                send(chunk)
            driver.wait_for_count(3)
            assert driver.counter == 3
            assert driver.counters["garbage"] == 5
            assert all(rad_to_arcsec(s.y_rad) == pytest.approx(-2.0) for s in driver.samples_since(0))
    finally:
        close()


def test_port_that_does_not_exist_is_a_usage_error_naming_it():
    with pytest.raises(UsageError, match="/dev/no-such-autocollimator") as excinfo:
        AutocollimatorDriver("/dev/no-such-autocollimator")
    assert excinfo.value.exit_code == 2


def test_unknown_line_format_is_a_usage_error_naming_the_profile_key():
    with pytest.raises(UsageError, match="line_format.*nope"):
        LineFormat.load("nope")


def test_silent_device_times_out_naming_the_port():
    path, _, close = _fake_device()
    try:
        with AutocollimatorDriver(path, timeout_s=0.1) as driver:
            with pytest.raises(DeviceTimeout, match=path):
                driver.identify()
            with pytest.raises(DeviceTimeout, match="single-shot"):
                driver.single()
    finally:
        close()


def test_wrong_baud_rate_is_silent_to_commands_and_the_stream_is_garbage():
    mirror = Mirror()
    with AutocollimatorTwin(mirror, baudrate=115200) as twin:
        with AutocollimatorDriver(twin.slave_path, baudrate=115200, timeout_s=0.2) as driver:
            driver.start_continuous()
            driver.identify()
        with AutocollimatorDriver(twin.slave_path, baudrate=19200, timeout_s=0.2) as driver:
            for _ in range(400):
                twin.advance(0.001)
            with pytest.raises(DeviceTimeout, match=rf"{twin.slave_path}.*garbage lines seen.*19200 baud"):
                driver.identify()
            assert driver.counter == 0 and driver.counters["garbage"] >= 1


def test_twin_noise_matches_the_precision_bands_of_table_2():
    """Fixed seed: readings swept over each band stay within its precision bound (bar the 3σ tail), the
    outer band's errors are visibly larger than the inner's, and repeated readings at one angle
    scatter with the 0.04″ repeatability (±2σ) at the 0.01″ resolution."""
    fmt = LineFormat.load("elcomat")
    optics = Optics(fmt.instrument, np.random.default_rng(5))
    noise = np.random.default_rng(6)
    worst = {}
    for low, high, bound in ((0.0, 10.0, 0.1), (10.0, 20.0, 0.2), (20.0, 1000.0, 0.5)):
        errors = []
        for angle in np.random.default_rng(7).uniform(low, high, 2000) * np.random.default_rng(8).choice([-1, 1], 2000):
            status, x, y = optics.read(angle, -angle, True, noise)
            assert status == "valid"
            errors += [x - angle, y + angle]
        errors = np.abs(errors)
        assert np.mean(errors <= bound + 1e-9) >= 0.99
        worst[bound] = np.quantile(errors, 0.99)
    assert worst[0.1] < 0.1 < worst[0.5]  # the bands are modelled, not one noise level everywhere
    repeated = np.array([optics.read(3.0, 3.0, True, noise)[1] for _ in range(4000)])
    assert 0.016 < np.std(repeated) < 0.024
    assert np.allclose(np.round(repeated / 0.01) * 0.01, repeated, atol=1e-9)


def test_twin_reading_ranges_follow_table_2():
    optics = Optics(LineFormat.load("elcomat").instrument, np.random.default_rng(0))
    noise = np.random.default_rng(1)
    assert optics.read(999.0, -999.0, True, noise)[0] == "valid"
    assert optics.read(1001.0, 0.0, True, noise)[0] == "outside accuracy range"
    assert optics.read(0.0, -1499.0, True, noise)[0] == "outside accuracy range"
    assert optics.read(0.0, 1501.0, True, noise) == ("no signal", 0.0, 0.0)
    assert optics.read(0.0, 0.0, False, noise) == ("no signal", 0.0, 0.0)


def test_twin_stream_is_repeatable_with_a_seed():
    def stream(seed):
        mirror = Mirror(7.0, 7.0)
        with AutocollimatorTwin(mirror, seed=seed) as twin, AutocollimatorDriver(twin.slave_path) as driver:
            driver.start_continuous()
            driver.identify()
            _run(twin, driver, 0.4)
            return [(s.x_rad, s.y_rad) for s in driver.samples_since(0)]

    assert stream(4) == stream(4) != stream(5)


def _reads(*readings):
    """An optics stand-in: each reading the next (status meaning, x, y) in arcsec, the last one repeated."""
    queue = list(readings)
    return lambda *args: queue.pop(0) if len(queue) > 1 else queue[0]


def test_readings_beyond_the_acquisition_range_are_never_samples(rig):
    _, twin, driver = rig
    twin.optics.read = _reads(("valid", 5000.0, 0.0), ("valid", 0.0, -1e300), ("no signal", 0.0, 0.0),
                              ("valid", 2.0, -3.0))
    driver.start_continuous()
    driver.identify()
    for _ in range(4):  # four lines: two impossible, then one without signal and one valid
        twin.advance(0.04)
    driver.wait_for_count(2)
    samples = driver.samples_since(0)
    assert [(s.status, s.valid) for s in samples] == [(2, False), (0, True)]  # "no signal" stays a reading
    assert driver.counters["bad_readings"] == 2 and driver.counters["garbage"] == 0
    assert rad_to_arcsec(driver.mean(samples).x_rad) == pytest.approx(2.0)


def test_three_impossible_readings_in_a_row_raise_from_the_next_call_naming_port_and_line(rig):
    _, twin, driver = rig
    twin.optics.read = _reads(("valid", 1.0, 1.0), ("valid", 5000.0, 0.0))
    driver.start_continuous()
    driver.identify()
    _run(twin, driver, 0.04)
    for _ in range(3):
        twin.advance(0.04)
    with pytest.raises(ProtocolViolation, match=rf"autocollimator on {twin.slave_path}: impossible reading "
                                                r"'2 0 \+5000.00 \+0000.00' in reply to 'a' \(continuous\): x_arcsec "
                                                r"\+5000.00 beyond the ±1500″ acquisition range; 3 in a row"):
        driver.wait_for_count(2)  # the stream's next line never comes: the error does
    assert [s.counter for s in driver.samples_since(0)] == [1]  # raised once; the good sample stays readable


def test_impossible_readings_scattered_in_the_stream_raise_past_the_window_threshold(rig):
    _, twin, driver = rig
    good, bad = ("valid", 1.0, 1.0), ("valid", 1.0, 1600.0)
    twin.optics.read = _reads(*[bad, good] * 4, bad, good)  # 5 impossible of 10, never 2 in a row
    driver.start_continuous()
    driver.identify()
    for _ in range(8):
        twin.advance(0.04)
    driver.wait_for_count(4)
    assert driver.counters["bad_readings"] == 4  # counted, ridden through
    twin.advance(0.04)
    with pytest.raises(ProtocolViolation, match=r"y_arcsec \+1600.00 beyond .* 5 among the last 9 measurement lines"):
        driver.wait_for_count(5)


def test_an_impossible_single_shot_reply_fails_its_call_at_once(rig):
    _, twin, driver = rig
    twin.optics.read = _reads(("outside accuracy range", 1499.99, -0.5), ("valid", 0.0, 1500.01))
    assert driver.single().status == 1  # at the edge of the acquisition range: a reading
    with pytest.raises(ProtocolViolation, match=r"impossible reading '1 0 \+0000.00 \+1500.01' in reply to 'r' "):
        driver.single()


def test_a_lost_port_reaches_the_caller_and_stops_every_command(rig):
    _, twin, driver = rig
    driver.start_continuous()
    driver.identify()
    _run(twin, driver, 0.2)
    twin.close()  # the instrument loses power
    with pytest.raises(DeviceError, match=rf"autocollimator on {twin.slave_path}: port lost reading") as excinfo:
        driver.wait_for_count(10**6, timeout_s=30.0)  # returns as soon as the reader sees the port fail
    assert type(excinfo.value) is DeviceError and "port lost" in driver.status()["error"]
    assert len(driver.samples_since(0)) == driver.counter == 5  # what was received stays readable
    for command in (driver.start_continuous, driver.stop, driver.identify, driver.single):
        with pytest.raises(DeviceError, match=rf"{twin.slave_path}: port lost"):
            command()


@pytest.mark.parametrize("call", ["samples_since", "counter", "latest", "mean"])
def test_a_port_lost_between_calls_is_raised_once_by_the_next_data_call(rig, call):
    """What the runtime polls between control cycles: the first poll after the loss raises it."""
    _, twin, driver = rig
    driver.single()
    twin.close()
    driver._thread.join(30.0)  # the reader ends when the port fails under it
    read = {"samples_since": lambda: driver.samples_since(0), "counter": lambda: driver.counter,
            "latest": driver.latest, "mean": lambda: driver.mean(1)}[call]
    with pytest.raises(DeviceError, match=rf"autocollimator on {twin.slave_path}: port lost"):
        read()
    assert driver.samples_since(0)[0].kind == "single" and driver.counter == 1  # raised once, data kept
