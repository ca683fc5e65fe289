"""Plain pyserial scripts, not our drivers, talk to each twin following only the data files (SPEC §9):
the YAML is read with yaml.safe_load, commands are built with str.format, replies split by hand."""

import yaml
import serial

from arssp_hil.drivers import files
from arssp_hil.sim.serial_autocollimator import AutocollimatorTwin
from arssp_hil.sim.serial_turntable import TurntableTwin


def _load(name):
    with open(files.path(name), encoding="utf-8") as stream:
        return yaml.safe_load(stream)


def test_pyserial_script_drives_the_turntable_twin_from_the_command_table():
    table = _load("turntable_commands.yaml")
    commands = table["commands"]
    end = table["terminator"].encode()
    pitch = next(number for number, name in table["axes"].items() if name == "pitch")

    with TurntableTwin() as twin, serial.Serial(twin.slave_path, 115200, timeout=1.0) as port:
        def ask(name, **fields):
            port.write(commands[name]["send"].format(**fields).encode("ascii") + end)
            return port.read_until(end).decode("ascii").strip()

        assert len(ask("identify").split(",")) == 4
        assert ask("read_interlock") == table["interlock_words"]["open"]
        refused = ask("set_mode", axis=pitch, mode="POS")
        code = int(refused.removeprefix("ERR ").split(",")[0])
        assert table["errors"][code] == "interlock open"
        assert ask("interlock", state=table["interlock_words"]["close"]) == table["ok"]
        assert ask("set_mode", axis=pitch, mode="POS") == table["ok"]
        assert ask("position", axis=pitch, angle_deg=2.5) == table["ok"]
        for _ in range(1000):  # one virtual second
            twin.advance(0.001)
        assert float(ask("read_position", axis=pitch)) == 2.5
        bits = int(ask("read_status", axis=pitch))
        assert bits >> table["status_bits"]["in_position"] & 1
        low, high, max_rate, accel = map(float, ask("read_limits", axis=pitch).split(","))
        assert (low, high, max_rate, accel) == (-45.0, 45.0, 90.0, 150.0)
        beyond = ask("position", axis=pitch, angle_deg=46.0)
        assert table["errors"][int(beyond.removeprefix("ERR ").split(",")[0])] == "demand beyond limit"
        assert "45.000000" in beyond


def test_pyserial_script_reads_the_autocollimator_twin_from_the_line_format():
    spec = _load("autocollimator_lines.yaml")
    fmt = spec["formats"]["elcomat"]
    end = fmt["line_terminator"].encode()

    def send(port, command):
        port.write((fmt["commands"][command] + fmt["command_terminator"]).encode("ascii"))

    residual = (2.0e-5, -1.0e-5)  # rad: 4.13″, -2.06″
    with AutocollimatorTwin(lambda: residual, seed=2) as twin, \
            serial.Serial(twin.slave_path, 115200, timeout=1.0) as port:
        send(port, "info")
        info = port.read_until(end).decode("ascii").strip()
        assert info.startswith("INFO ") and "NORMAT5000" in info
        send(port, "single")
        kind, status, x, y = port.read_until(end).decode("ascii").split()
        assert int(kind) == fmt["types"]["single"] and int(status) in fmt["valid_status"]
        assert abs(float(x) - 4.13) < 0.1 and abs(float(y) + 2.06) < 0.1
        send(port, "continuous")
        send(port, "info")  # its reply shows the twin has the start command before time moves
        port.read_until(end)
        for _ in range(200):  # 0.2 s of virtual time: five lines at 25 Hz
            twin.advance(0.001)
        lines = [port.read_until(end).decode("ascii").split() for _ in range(5)]
        assert [int(line[0]) for line in lines] == [fmt["types"]["continuous"]] * 5
        send(port, "stop")
