"""The turntable driver against its twin over real ptys (SPEC §4, §9; paper Table 1)."""

import math
import os
import re
import select
import threading
import tty

import numpy as np
import pytest

from arssp_hil.drivers.serial_turntable import CommandRefused, DemandOutOfRange, TurntableDriver
from arssp_hil.errors import DeviceError, DeviceTimeout, ProtocolViolation, UsageError
from arssp_hil.sim.serial_turntable import TurntableTwin
from arssp_hil.units import arcsec_to_rad, deg_to_rad, rad_to_deg

MAX_RATE = deg_to_rad(90.0)
MAX_ACCEL = deg_to_rad(150.0)


@pytest.fixture
def rig():
    twin = TurntableTwin(seed=3)
    driver = TurntableDriver(twin.slave_path, baudrate=115200, timeout_s=0.5, retries=1)
    yield twin, driver
    driver.close()
    twin.close()


def _ready(driver, axis, mode):
    driver.interlock("close")
    driver.set_mode(axis, mode)


def _run(twin, seconds, dt_s=0.001):
    """Advance the twin, returning the encoder angle history {axis: array}."""
    history = {"roll": [], "pitch": []}
    for _ in range(round(seconds / dt_s)):
        twin.advance(dt_s)
        for name, angle in twin.encoder_angles_rad().items():
            history[name].append(angle)
    return {name: np.array(values) for name, values in history.items()}


def test_identify_and_status_are_plain_dicts(rig):
    twin, driver = rig
    ident = driver.identify()
    assert ident["model"] == "TURNTABLE-TWIN-2AX" and ident["port"] == twin.slave_path
    status = driver.status()
    assert status["interlock"] == "open"  # power-up state
    assert set(status["axes"]) == {"roll", "pitch"}
    assert status["axes"]["pitch"]["mode"] == "OFF" and status["axes"]["pitch"]["interlock_open"]


def test_position_move_reaches_demand_in_virtual_time(rig):
    twin, driver = rig
    _ready(driver, "pitch", "POS")
    driver.move_to("pitch", deg_to_rad(5.0), rate_rad_s=deg_to_rad(20.0))
    assert not driver.read_status("pitch")["in_position"]
    _run(twin, 0.2)
    assert 0.0 < driver.read_position("pitch") < deg_to_rad(5.0)
    assert driver.read_rate("pitch") == pytest.approx(deg_to_rad(20.0), abs=1e-6)
    _run(twin, 0.3)  # 5° at 20°/s with 150°/s² ramps: 0.383 s
    assert driver.read_position("pitch") == pytest.approx(deg_to_rad(5.0), abs=1e-8)
    flags = driver.read_status("pitch")
    assert flags["in_position"] and not flags["moving"] and flags["enabled"]
    assert driver.read_position("roll") == 0.0


def test_motion_respects_rate_and_acceleration_limits(rig):
    twin, driver = rig
    _ready(driver, "roll", "POS")
    driver.move_to("roll", deg_to_rad(40.0))  # slew at the 90°/s maximum
    history = _run(twin, 0.5)
    driver.move_to("roll", deg_to_rad(-40.0))  # reverse while still moving
    history = np.concatenate([history["roll"], _run(twin, 2.5)["roll"]])
    rate = np.diff(history) / 0.001
    accel = np.diff(rate) / 0.001
    assert np.max(np.abs(rate)) == pytest.approx(MAX_RATE, rel=1e-9)  # reached, never exceeded
    assert np.max(np.abs(accel)) <= MAX_ACCEL * (1 + 1e-6)
    assert history[-1] == pytest.approx(deg_to_rad(-40.0), abs=1e-9)
    assert np.min(history) >= deg_to_rad(-40.0) - 1e-9  # no overshoot


def test_rate_mode_brakes_to_a_stop_at_the_angle_limit(rig):
    twin, driver = rig
    _ready(driver, "pitch", "RATE")
    driver.set_rate("pitch", MAX_RATE)
    history = _run(twin, 1.5)["pitch"]
    assert np.max(history) <= deg_to_rad(45.0) + 1e-9
    assert driver.read_status("pitch")["at_limit"]
    assert driver.read_rate("pitch") == 0.0


def test_sine_mode_follows_its_demand_after_the_start_transient(rig):
    twin, driver = rig
    _ready(driver, "roll", "SINE")
    driver.set_sine("roll", deg_to_rad(2.0), 0.5)
    history = _run(twin, 4.0)["roll"]
    t = np.arange(1, len(history) + 1) * 0.001
    demand = deg_to_rad(2.0) * np.sin(2 * math.pi * 0.5 * t)
    late = t > 1.0
    assert np.max(np.abs(history[late] - demand[late])) < deg_to_rad(0.02)


def test_base_state_is_the_true_table_top_within_rotation_accuracy(rig):
    twin, driver = rig
    driver.interlock("close")
    for axis, angle_deg in (("roll", 3.0), ("pitch", -7.0)):
        driver.set_mode(axis, "POS")
        driver.move_to(axis, deg_to_rad(angle_deg))
    _run(twin, 1.0)
    state = twin.base_state()
    encoder = np.array([deg_to_rad(3.0), deg_to_rad(-7.0), 0.0])
    error = state.angles_rad - encoder
    assert np.all(np.abs(error) <= arcsec_to_rad(15.0))
    assert np.any(np.abs(error) > arcsec_to_rad(1.0))  # the accuracy error is modelled, not zero
    assert error[2] == 0.0 and np.all(state.omega_b == 0.0)


def test_base_rate_follows_the_table_during_a_rate_move(rig):
    twin, driver = rig
    _ready(driver, "pitch", "RATE")
    driver.set_rate("pitch", deg_to_rad(10.0))
    _run(twin, 0.5)
    state = twin.base_state()
    assert state.rates_rad_s[1] == pytest.approx(deg_to_rad(10.0), rel=0.01)
    assert state.omega_b[0] == pytest.approx(deg_to_rad(10.0), rel=0.01)  # inner axis turns about base X


def test_demand_beyond_limits_is_refused_by_the_driver_naming_the_limit(rig):
    twin, driver = rig
    _ready(driver, "pitch", "POS")
    with pytest.raises(DemandOutOfRange, match=r"±45°") as excinfo:
        driver.move_to("pitch", deg_to_rad(50.0))
    assert excinfo.value.exit_code == 2
    with pytest.raises(DemandOutOfRange, match=r"±90°/s"):
        driver.set_rate("pitch", deg_to_rad(120.0))
    with pytest.raises(DemandOutOfRange, match=r"minimum rate 0.01°/s"):
        driver.set_rate("pitch", deg_to_rad(0.001))
    with pytest.raises(DemandOutOfRange, match=r"acceleration"):
        driver.set_sine("pitch", deg_to_rad(10.0), 1.0)  # peak 395°/s²
    assert twin.lines_answered == 2  # ILK CLOSE and MODE: nothing out of range reached the wire


def test_motion_with_the_interlock_open_is_refused_by_the_device(rig):
    twin, driver = rig
    with pytest.raises(CommandRefused, match="interlock open") as excinfo:
        driver.set_mode("pitch", "POS")
    assert excinfo.value.code == 201 and twin.slave_path in str(excinfo.value)
    driver.set_mode("pitch", "OFF")  # always allowed


def test_opening_the_interlock_mid_move_brakes_every_axis_to_off(rig):
    twin, driver = rig
    _ready(driver, "roll", "RATE")
    driver.set_rate("roll", deg_to_rad(30.0))
    _run(twin, 0.4)
    driver.interlock("open")
    history = _run(twin, 0.4)["roll"]
    assert driver.mode("roll") == "OFF" and driver.read_rate("roll") == 0.0
    assert np.max(np.abs(np.diff(np.diff(history)))) / 1e-6 <= MAX_ACCEL * (1 + 1e-6)
    with pytest.raises(CommandRefused, match="interlock"):
        driver.set_rate("roll", deg_to_rad(1.0))


def test_stop_brings_every_axis_to_rest(rig):
    twin, driver = rig
    driver.interlock("close")
    for axis in ("roll", "pitch"):
        driver.set_mode(axis, "RATE")
        driver.set_rate(axis, deg_to_rad(-20.0))
    _run(twin, 0.3)
    driver.stop()
    _run(twin, 0.3)
    assert all(driver.read_rate(axis) == 0.0 and driver.mode(axis) == "OFF" for axis in ("roll", "pitch"))


def test_demand_in_the_wrong_mode_is_refused(rig):
    twin, driver = rig
    _ready(driver, "pitch", "RATE")
    with pytest.raises(CommandRefused, match="mode") as excinfo:
        driver.move_to("pitch", deg_to_rad(1.0))
    assert excinfo.value.code == 202


def test_unknown_axis_and_mode_are_usage_errors(rig):
    _, driver = rig
    with pytest.raises(UsageError, match="azimuth"):
        driver.read_position("azimuth")
    with pytest.raises(UsageError, match="HOLD"):
        driver.set_mode("roll", "hold")


def test_port_that_does_not_exist_is_a_usage_error_naming_it():
    with pytest.raises(UsageError, match="/dev/does-not-exist-7") as excinfo:
        TurntableDriver("/dev/does-not-exist-7")
    assert excinfo.value.exit_code == 2


def test_silent_device_times_out_naming_the_port():
    master, slave = os.openpty()
    path = os.ttyname(slave)
    try:
        with TurntableDriver(path, timeout_s=0.1, retries=1) as driver:
            with pytest.raises(DeviceTimeout, match=path) as excinfo:
                driver.identify()
            assert "2 tries" in str(excinfo.value) and driver.counters["timeouts"] == 2
    finally:
        os.close(master)
        os.close(slave)


def test_wrong_baud_rate_gets_no_answer_and_a_clear_error():
    with TurntableTwin(baudrate=115200) as twin, TurntableDriver(twin.slave_path, baudrate=9600,
                                                                  timeout_s=0.1, retries=0) as driver:
        with pytest.raises(DeviceTimeout, match=rf"{twin.slave_path}.*9600 baud 8N1"):
            driver.identify()
        assert twin._pty.garbled_bytes_in > 0 and twin.lines_answered == 0


def _fake_device(replies):
    """A pty whose far end answers each line with the next reply (None: stay silent)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def serve():
        queue = list(replies)
        buffer = b""
        while not stop.is_set() and queue:
            if not select.select([master], [], [], 0.05)[0]:
                continue
            buffer += os.read(master, 256)
            while b"\n" in buffer and queue:
                _, buffer = buffer.split(b"\n", 1)
                reply = queue.pop(0)
                if reply is not None:
                    os.write(master, reply)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()

    def close():
        stop.set()
        thread.join()
        os.close(master)
        os.close(slave)

    return os.ttyname(slave), close


def test_a_lost_reply_is_retried():
    path, close = _fake_device([None, b"MAKER,MODEL,1,2\n"])
    try:
        with TurntableDriver(path, timeout_s=0.2, retries=2) as driver:
            assert driver.identify()["model"] == "MODEL"
            assert driver.counters["resends"] == 1
    finally:
        close()


def test_garbled_replies_end_in_a_protocol_violation():
    path, close = _fake_device([b"\xfe\xff\x13garbage\n", b"#?!\n"])
    try:
        with TurntableDriver(path, timeout_s=0.2, retries=1) as driver:
            with pytest.raises(ProtocolViolation, match=rf"{path}: reply '#\?!' to '\*IDN\?'"):
                driver.identify()
            assert driver.counters["garbage_replies"] == 1  # not a line of ASCII text
            assert driver.counters["bad_replies"] == 1      # text, but not a reply to *IDN?
    finally:
        close()


def test_twin_answers_garbage_and_overlong_lines_with_errors_and_goes_on(rig):
    twin, driver = rig
    port = driver._serial
    port.write(b"\x00\xff\xfe junk\n" + b"X" * 300 + b"\n")
    assert port.readline() == b"ERR 100,not ASCII\n"
    assert port.readline() == b"ERR 101,line longer than 128 bytes\n"
    assert driver.identify()["maker"] == "ARSSP-HIL"
    assert rad_to_deg(driver.read_position("roll")) == 0.0


def test_wrong_stop_bits_get_no_answer_either():
    # (data bits and parity cannot be checked on a pty: Linux forces CS8, no parity)
    with TurntableTwin() as twin, TurntableDriver(twin.slave_path, framing="8N2", timeout_s=0.1,
                                                  retries=0) as driver:
        with pytest.raises(DeviceTimeout, match="8N2"):
            driver.identify()


@pytest.mark.parametrize("word", ["open", "OPENED", "0", "?", "closed", "CLOSE", "CLOSED OK"])
def test_the_interlock_reads_neither_closed_nor_open_on_any_other_reply(word):
    """The supervisor takes "closed" as safe to move: only exactly CLOSED may read so."""
    path, close = _fake_device([f"{word}\n".encode()] * 2)
    try:
        with TurntableDriver(path, timeout_s=0.2, retries=1) as driver:
            with pytest.raises(ProtocolViolation, match=rf"{path}: reply {re.escape(repr(word))} to 'ILK\?'.*"
                                                        r"not one of OPEN, CLOSED \(2 tries\)"):
                driver.interlock_state()
            assert driver.counters["bad_replies"] == 2  # resent once, then raised
    finally:
        close()


def test_the_interlock_reads_open_and_closed_on_exactly_those_words():
    path, close = _fake_device([b"OPEN\n", b"CLOSED\r\n"])
    try:
        with TurntableDriver(path, timeout_s=0.2, retries=0) as driver:
            assert [driver.interlock_state(), driver.interlock_state()] == ["open", "closed"]
    finally:
        close()


IMPOSSIBLE = [
    ("read_position", "1e300", r"'POS\? 2'.*angle_deg 1e300 outside its range \[-45, 45\]"),
    ("read_position", "99999", r"'POS\? 2'.*angle_deg 99999 outside its range \[-45, 45\]"),
    ("read_position", "45.000001", r"angle_deg 45.000001 outside its range"),
    ("read_position", "nan", r"angle_deg 'nan' is not a decimal number"),
    ("read_position", "1_000", r"angle_deg '1_000' is not a decimal number"),
    ("read_rate", "1500.0", r"'RATE\? 2'.*rate_deg_s 1500.0 outside its range"),
    ("read_status", "-1", r"'STAT\? 2'.*status -1 sets bits the table does not define"),
    ("read_status", "32", r"status 32 sets bits the table does not define \(status_bits: 0 enabled"),
    ("read_status", "3.7", r"bits '3.7' is not an integer"),
    ("limits", "10.0,-10.0,90.0,150.0", r"'LIM\? 2'.*min_deg 10.0 is not below max_deg -10.0"),
    ("limits", "-45.0,45.0,60.0,150.0", r"max_rate_deg_s 60.0 outside its range \[90, 1000\]"),
    ("limits", "-45.0,45.0,90.0,15.0", r"accel_deg_s2 15.0 outside its range \[150, 10000\]"),
    ("limits", "-45.0,45.0,90.0", r"not like '\{min_deg\},\{max_deg\},"),
    ("mode", "WHEEE", r"'MODE\? 2'.*mode 'WHEEE' is not one of OFF, POS, RATE, SINE"),
    ("mode", "pos", r"mode 'pos' is not one of"),
    ("identify", "ACME,TT\x01,1,2", r"model 'TT\\x01' is not printable ASCII text"),
]


@pytest.mark.parametrize("call, reply, why", IMPOSSIBLE)
def test_an_impossible_reading_is_retried_then_a_protocol_violation_naming_port_command_and_reply(call, reply, why):
    path, close = _fake_device([f"{reply}\n".encode()] * 3)
    try:
        with TurntableDriver(path, timeout_s=0.2, retries=2) as driver:
            with pytest.raises(ProtocolViolation, match=rf"turntable on {path}: reply .*{why}.*\(3 tries\)") as excinfo:
                getattr(driver, call)(*(() if call == "identify" else ("pitch",)))
            assert repr(reply)[1:-1][:20] in str(excinfo.value)  # the reply as received
            assert excinfo.value.exit_code == 3
            assert (driver.counters["bad_replies"], driver.counters["resends"]) == (3, 2)
    finally:
        close()


def test_an_impossible_reading_followed_by_a_good_one_is_ridden_through():
    path, close = _fake_device([b"99999\n", b"-12.500000\n"])
    try:
        with TurntableDriver(path, timeout_s=0.2, retries=1) as driver:
            assert driver.read_position("roll") == deg_to_rad(-12.5)
            assert (driver.counters["bad_replies"], driver.counters["resends"]) == (1, 1)
    finally:
        close()


def test_a_hung_up_port_is_a_device_error_naming_the_port(rig):
    twin, driver = rig
    assert driver.identify()["maker"] == "ARSSP-HIL"
    twin.close()  # the device loses power: its end of the line hangs up
    for call in (driver.interlock_state, lambda: driver.read_position("roll"), driver.stop):
        with pytest.raises(DeviceError, match=rf"turntable on {twin.slave_path}: port lost") as excinfo:
            call()
        assert type(excinfo.value) is DeviceError  # not a timeout: no use waiting, no termios.error
