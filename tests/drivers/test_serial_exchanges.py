"""The turntable driver against serial peers with real devices' quirks (tests/peers/serial_peers.py,
written from drivers/SERIAL.md) on real pseudo-terminals: every reply matched to the line it answers
(a late one never taken for another axis's), echo, terminators per direction, reply-less SCPI
settings confirmed by *OPC? and never resent, device text shown escaped; the autocollimator's
lines split on the whole terminator and its info line validated as an identity."""

import copy
import math
import time

import pytest
import yaml

from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_tables import turntable_table
from arssp_hil.drivers.serial_turntable import CommandRefused, TurntableDriver
from arssp_hil.errors import DeviceTimeout, ProtocolViolation, UsageError
from peers.serial_peers import ANGLES_DEG, AutocollimatorPeer, TurntablePeer

ROLL, PITCH = (math.radians(ANGLES_DEG[n]) for n in (1, 2))


def _exchange(counters: dict) -> dict:
    """The counters the bytes exchanged decide (all but `HOST_TIMED`)."""
    return {name: n for name, n in counters.items() if name not in TurntableDriver.HOST_TIMED}


def test_a_reply_late_but_in_order_is_its_own_lines_never_another_axis():
    counters = {}
    for delay_s in (0.0, 0.7):
        with TurntablePeer(delay_s=delay_s) as peer, TurntableDriver(peer.path, timeout_s=0.5, retries=2) as driver:
            assert driver.read_position("pitch") == PITCH
            assert driver.read_position("roll") == ROLL
            assert driver.read_position("pitch") == PITCH
            assert peer.received == ["POS? 2", "POS? 1", "POS? 2"]
            counters[delay_s] = dict(driver.counters)
    assert counters[0.7]["late_replies"] == 3 and counters[0.7]["resends"] == 0
    assert counters[0.0]["late_replies"] == 0
    # when the host read the replies moved only the host-timed counters
    assert _exchange(counters[0.7]) == _exchange(counters[0.0]) and _exchange(counters[0.0])["commands"] == 3


def test_a_late_window_shorter_than_the_timeout_is_refused_before_the_port_opens(tmp_path):
    with pytest.raises(UsageError, match="devices.turntable.late_reply_s: 0.2 s is shorter than timeout_s 0.5 s"):
        TurntableDriver(str(tmp_path / "no-port"), timeout_s=0.5, late_reply_s=0.2)


def test_a_late_reply_split_phase_is_taken_for_its_own_query():
    with TurntablePeer(delay_s=0.7) as peer, TurntableDriver(peer.path, timeout_s=0.5, retries=2) as driver:
        values = []
        for axis in ("roll", "pitch"):
            driver.send_query("position", axis)
            while (value := driver.take_reply()) is None:
                time.sleep(0.005)
            values.append(value)
        assert values == [ROLL, PITCH] and driver.counters["resends"] == 0


def test_a_reply_owed_to_a_failed_line_is_discarded_and_counted_never_returned():
    with TurntablePeer(delay_s=1.5) as peer, \
            TurntableDriver(peer.path, timeout_s=0.4, retries=0, late_reply_s=0.8) as driver:
        with pytest.raises(DeviceTimeout, match="no reply to 'POS\\? 1'"):
            driver.read_position("roll")
        with pytest.raises(DeviceTimeout, match="no reply to 'POS\\? 2'"):  # roll's angle came meanwhile
            driver.read_position("pitch")
        assert driver.counters["discarded_replies"] == 1


def test_an_echoing_controller_works_with_echo_and_is_named_without():
    with TurntablePeer(echo=True) as peer:
        with TurntableDriver(peer.path, timeout_s=0.2, retries=1, echo=True) as driver:
            assert driver.read_position("roll") == ROLL and driver.read_position("pitch") == PITCH
            driver.set_mode("roll", "POS")
            assert driver.mode("roll") == "POS" and driver.counters["resends"] == 0
        with TurntableDriver(peer.path, timeout_s=0.2, retries=1) as driver:
            with pytest.raises(ProtocolViolation, match=r"reply 'POS\? 1' to 'POS\? 1'.*echoes.*"
                                                        r"devices\.turntable\.echo: true"):
                driver.read_position("roll")


def test_cr_only_replies_name_the_terminator_and_read_with_it_configured():
    with TurntablePeer(reply_end=b"\r") as peer:
        with TurntableDriver(peer.path, timeout_s=0.1, retries=0) as driver:
            with pytest.raises(ProtocolViolation) as excinfo:
                driver.read_position("roll")
            message = str(excinfo.value)
            assert ("turntable reply ended with CR, expected LF (devices.turntable.reply_terminator)" in message
                    and r"'10.000000\r'" in message and "baud" not in message)
        with TurntableDriver(peer.path, timeout_s=0.2, reply_terminator="CR", command_terminator="CR") as driver:
            assert driver.read_position("roll") == ROLL and driver.read_position("pitch") == PITCH


def test_crlf_replies_read_with_crlf_and_an_lf_only_line_is_named():
    with TurntablePeer(reply_end=b"\r\n") as peer, \
            TurntableDriver(peer.path, timeout_s=0.2, reply_terminator="CRLF") as driver:
        assert driver.read_position("pitch") == PITCH
    with TurntablePeer() as peer, TurntableDriver(peer.path, timeout_s=0.1, retries=0,
                                                  reply_terminator="CRLF") as driver:
        with pytest.raises(ProtocolViolation, match="ended with LF, expected CRLF"):
            driver.read_position("pitch")


def _scpi_table(tmp_path):
    """The built-in table with every setting reply-less and confirmed by *OPC? (answers 1)."""
    data = copy.deepcopy(turntable_table().data)
    for spec in data["commands"].values():
        if spec["reply"] == "ok":
            spec.update(reply="none", confirm="opc")
    data["commands"]["opc"] = {"send": "*OPC?", "reply": "1"}
    path = tmp_path / "scpi.yaml"
    path.write_text(yaml.safe_dump(data))
    return turntable_table({"commands": str(path)})


def test_reply_less_settings_are_confirmed_by_opc_and_never_resent(tmp_path):
    table = _scpi_table(tmp_path)
    assert turntable_table({"commands": str(tmp_path / "scpi.yaml")}) is table  # built once
    with TurntablePeer(scpi=True) as peer, TurntableDriver(peer.path, timeout_s=0.2, table=table) as driver:
        driver.interlock("close")
        driver.set_mode("pitch", "POS")
        driver.move_to("pitch", math.radians(1.0), math.radians(10.0))
        assert driver.mode("pitch") == "POS" and driver.interlock_state() == "closed"
        assert peer.received == ["ILK CLOSE", "*OPC?", "MODE 2,POS", "*OPC?", "VLIM 2,10.000000", "*OPC?",
                                 "POS 2,1.000000", "*OPC?", "MODE? 2", "ILK?"]
        assert driver.counters["timeouts"] == driver.counters["resends"] == 0
        assert driver.setting_lines("stop") == [("stop", {}), ("opc", {})]  # split phase confirms too


def test_a_reply_less_device_on_a_table_expecting_ok_is_told_what_to_configure():
    with TurntablePeer(scpi=True) as peer, TurntableDriver(peer.path, timeout_s=0.1, retries=0) as driver:
        with pytest.raises(DeviceTimeout, match=r"no reply to 'MODE 1,POS'.*SCPI style.*reply: none.*confirm:"):
            driver.set_mode("roll", "POS")


def test_a_reply_less_setting_without_its_confirmation_is_refused_in_the_table(tmp_path):
    data = copy.deepcopy(turntable_table().data)
    data["commands"]["stop"]["reply"] = "none"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(UsageError, match="commands.stop: reply: none needs confirm"):
        turntable_table({"commands": str(path)})
    data["commands"]["stop"]["confirm"] = "read_status"  # STAT? {axis}: STOP names no axis
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(UsageError, match="commands.stop: its confirm: read_status asks for axis"):
        turntable_table({"commands": str(path)})
    with pytest.raises(UsageError, match="devices.turntable.commands: .*no such file"):
        turntable_table({"commands": str(tmp_path / "missing.yaml")})
    with pytest.raises(UsageError, match="devices.turntable.commands: /dev/zero: not a regular file"):
        turntable_table({"commands": "/dev/zero"})


def test_a_command_table_is_never_read_through_a_symbolic_link(tmp_path):
    (tmp_path / "real.yaml").write_text(yaml.safe_dump(turntable_table().data))
    (tmp_path / "link.yaml").symlink_to(tmp_path / "real.yaml")
    real = turntable_table({"commands": str(tmp_path / "real.yaml")})
    assert real.commands.keys() == turntable_table().commands.keys()
    with pytest.raises(UsageError, match="devices.turntable.commands: .*link.yaml: a symbolic link, not a regular"):
        turntable_table({"commands": str(tmp_path / "link.yaml")})


def test_an_error_reply_with_terminal_escapes_is_shown_escaped_and_bounded():
    hostile = b"ERR 5,\x1b]0;x\x07\x1b[2J\x01" + b"A" * 100 + b"\n"
    with TurntablePeer(refuse=hostile) as peer, TurntableDriver(peer.path, timeout_s=0.2) as driver:
        with pytest.raises(CommandRefused) as excinfo:
            driver.set_mode("roll", "POS")
    message = str(excinfo.value)
    assert "\x1b" not in message and "\x07" not in message and "\x01" not in message
    assert r"\x1b]0;x\x07\x1b[2J\x01" in message and "(111 characters)" in message and len(message) < 200
    assert excinfo.value.code == 5


INFO = b"INFO NORMAT5000,SN7,1.2,300,25.0\r\n"


def test_an_autocollimator_info_line_with_control_characters_is_no_identity():
    with AutocollimatorPeer(b"INFO NORMAT\x1b[2J5000,SN\x01,1.2,300,25.0\r\n") as peer, \
            AutocollimatorDriver(peer.path, timeout_s=0.5) as driver:
        with pytest.raises(ProtocolViolation, match=r"is no identity: model, serial not printable") as excinfo:
            driver.identify()
        assert "\x1b" not in str(excinfo.value) and r"\x1b[2J" in str(excinfo.value)
    with AutocollimatorPeer(INFO) as peer, AutocollimatorDriver(peer.path, timeout_s=0.5) as driver:
        assert driver.identify()["model"] == "NORMAT5000"


def _wait_lines(driver, n):
    deadline = time.monotonic() + 5.0
    while driver.counters["lines"] + driver.counters["garbage"] < n and time.monotonic() < deadline:
        time.sleep(0.01)


def test_autocollimator_lines_end_only_on_the_whole_terminator():
    with AutocollimatorPeer(INFO) as peer, AutocollimatorDriver(peer.path, timeout_s=0.5) as driver:
        peer.send(b"2 0 +0001.00 +0002.00\n2 0 +0003.00 +0004.00\r\n")  # an LF alone ends no line
        peer.send(b"2 0 +0005.00 +0006.00\r\n")
        _wait_lines(driver, 2)
        assert driver.counters["garbage"] == 1 and driver.counter == 1
        assert driver.latest().x_rad == pytest.approx(math.radians(5.0 / 3600.0))
    with AutocollimatorPeer(b"INFO NORMAT5000,SN7,1.2,300,25.0\r") as peer, \
            AutocollimatorDriver(peer.path, timeout_s=0.5, reply_terminator="CR") as driver:
        assert driver.identify()["serial"] == "SN7"
        peer.send(b"2 0 +0001.00 +0002.00\r2 0 +0003.00 +0004.00\r")
        _wait_lines(driver, 3)
        assert driver.counter == 2 and driver.counters["garbage"] == 0


def test_the_profile_section_sets_echo_terminators_and_the_table(tmp_path):
    table = _scpi_table(tmp_path)
    section = {"port": "virtual", "baudrate": 115200, "timeout_s": 0.2, "retries": 1, "echo": True,
               "command_terminator": "CRLF", "reply_terminator": "CR", "commands": str(tmp_path / "scpi.yaml")}
    with TurntablePeer(echo=True, reply_end=b"\r", scpi=True) as peer, \
            TurntableDriver.from_config(section, port=peer.path) as driver:
        assert driver.table is table
        driver.set_mode("roll", "POS")
        assert driver.mode("roll") == "POS" and driver.read_position("roll") == ROLL
        assert peer.received == ["MODE 1,POS", "*OPC?", "MODE? 1", "POS? 1"]
        assert driver.counters["resends"] == 0


def test_a_reply_less_axis_setting_may_be_confirmed_by_the_axis_status_query(tmp_path):
    data = copy.deepcopy(turntable_table().data)
    data["commands"]["set_mode"].update(reply="none", confirm="read_status")
    path = tmp_path / "status.yaml"
    path.write_text(yaml.safe_dump(data))
    with TurntablePeer() as peer, TurntableDriver(peer.path, timeout_s=0.2,
                                                  table=turntable_table({"commands": str(path)})) as driver:
        peer.scpi = True
        driver.set_mode("pitch", "POS")
        assert peer.received == ["MODE 2,POS", "STAT? 2"] and driver.counters["resends"] == 0


def test_the_runs_queue_gives_each_query_its_own_late_reply_in_realtime():
    from types import SimpleNamespace

    from arssp_hil.runtime.turntable_queue import TurntableQueue

    with TurntablePeer(delay_s=0.7) as peer, TurntableDriver(peer.path, timeout_s=0.5, retries=2) as driver:
        queue = TurntableQueue(driver, wait=False)
        replies = [queue.query("position", axis) for axis in ("roll", "pitch", "roll")]
        status = queue.query("status", "pitch")
        loop = SimpleNamespace(cycle=0)
        while not queue.idle and loop.cycle < 10_000:
            queue.before_sync(loop)
            queue.after_io(loop)
            loop.cycle += 1
            time.sleep(0.001)
        assert [r.value for r in replies] == [ROLL, PITCH, ROLL]
        assert status.value["interlock_open"] and not status.value["enabled"]
        assert driver.counters["resends"] == 0 and driver.counters["late_replies"] == 4
