"""`arssp-hil rig jog` on the sim profile: each axis passes and the twins' drives end disabled and
NMT pre-operational; an encoder or gyro counting backwards on the board stops the jog (exit 3)
naming what to flip, the drives disabled just the same."""

import math

import numpy as np
import pytest

from arssp_hil.cli import main
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.rig.jog import judge
from arssp_hil.sim.can_sensor_board import VirtualSensorBoard

pytestmark = pytest.mark.usefixtures("no_can_threads_left")

JOG = ["--torque-limit", "1", "--seconds", "0.4"]


@pytest.fixture
def twins(amplifier_twins):
    """The amplifier twins (by axis) of every virtual bench the jog builds."""
    return amplifier_twins


def reversed_on_board(monkeypatch, axis: str, *, encoder: bool = False, gyro: bool = False):
    """The board of `axis` reports its encoder angle and/or gyro rate with the wrong sign."""
    frame = VirtualSensorBoard.frame

    def flipped(self, counter, angle_rad, rate_rad_s):
        if self.axis == axis:
            angle_rad, rate_rad_s = (-angle_rad if encoder else angle_rad), (-rate_rad_s if gyro else rate_rad_s)
        return frame(self, counter, angle_rad, rate_rad_s)
    monkeypatch.setattr(VirtualSensorBoard, "frame", flipped)


def assert_disabled(rigs):
    assert len(rigs) == 1
    for axis, amp in rigs[0].items():
        assert cia402.state_of(amp.statusword) == cia402.SWITCH_ON_DISABLED, (axis, amp.state)
        assert amp.node.nmt.state == "PRE-OPERATIONAL", axis
        assert amp.target_mV == 0, axis


@pytest.mark.parametrize("axis", ["roll", "pitch", "azimuth"])
def test_jog_passes_on_each_axis_and_leaves_the_drives_disabled(axis, twins, capsys):
    assert main(["rig", "jog", axis, *JOG]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.startswith(axis)]
    assert [row[-1] for row in rows] == ["ok", "ok"]
    assert rows[0][1].startswith("+") and rows[1][1].startswith("-")
    if axis == "azimuth":
        assert "turntable axis against platform axis: not checked (the turntable has no azimuth axis)" in out
        assert "pacing lockstep: 400 SYNCs" in out
    else:  # the table's phase after the jog's 400 cycles
        (line,) = [line for line in out.splitlines() if line.startswith(f"turntable {axis} +2.000 °/s")]
        assert line.endswith(": ok") and "pacing lockstep: 600 SYNCs" in out
    assert_disabled(twins)


def reversed_table(monkeypatch, axis: str):
    """The turntable twin turns its `axis` the other way round from its command."""
    from arssp_hil.sim import serial_turntable

    k = ("roll", "pitch").index(axis)
    build = serial_turntable.euler_base_state

    def flipped(angles, rates, accels):
        angles, rates, accels = (np.array(v, dtype=float) for v in (angles, rates, accels))
        for v in (angles, rates, accels):
            v[k] = -v[k]
        return build(angles, rates, accels)
    monkeypatch.setattr(serial_turntable, "euler_base_state", flipped)


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_a_turntable_axis_reversed_against_the_platform_stops_the_jog(axis, twins, capsys, monkeypatch):
    reversed_table(monkeypatch, axis)
    assert main(["rig", "jog", axis, *JOG]) == 3
    stopped = [line for line in capsys.readouterr().err.splitlines() if line.startswith("arssp-hil: stopped:")]
    assert len(stopped) == 1
    assert f"turntable {axis} turns the platform's base about -{axis}" in stopped[0]
    assert "point opposite ways" in stopped[0]
    assert_disabled(twins)


def test_no_table_skips_the_turntable_check(twins, capsys, monkeypatch):
    reversed_table(monkeypatch, "roll")
    assert main(["rig", "jog", "roll", *JOG, "--no-table"]) == 0
    out = capsys.readouterr().out
    assert "turntable axis against platform axis: not checked (--no-table)" in out
    assert "pacing lockstep: 400 SYNCs" in out
    assert_disabled(twins)


def test_an_encoder_counting_backwards_stops_the_jog_naming_the_key(twins, capsys, monkeypatch):
    reversed_on_board(monkeypatch, "pitch", encoder=True)
    assert main(["rig", "jog", "pitch", *JOG]) == 3
    err = capsys.readouterr().err
    stopped = [line for line in err.splitlines() if line.startswith("arssp-hil: stopped:")]
    assert len(stopped) == 1
    assert "pitch encoder sign is reversed" in stopped[0]
    assert "set devices.sensor_boards.encoder_sign.pitch: -1 (it is +1)" in stopped[0]
    assert_disabled(twins)


@pytest.mark.parametrize("axis, reading, key", [("pitch", "encoder", "encoder_sign"), ("roll", "gyro", "gyro_sign")])
def test_the_sign_key_the_message_names_fixes_the_reversed_reading(axis, reading, key, twins, capsys, monkeypatch):
    reversed_on_board(monkeypatch, axis, **{reading: True})
    assert main(["rig", "jog", axis, *JOG, "--set", f"devices.sensor_boards.{key}.{axis}=-1"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.startswith(axis)]
    assert [row[-1] for row in rows] == ["ok", "ok"]
    assert_disabled(twins)


def test_a_sign_key_reverses_a_correct_reading_and_the_jog_says_to_set_it_back(twins, capsys):
    assert main(["rig", "jog", "azimuth", *JOG, "--set", "devices.sensor_boards.gyro_sign.azimuth=-1"]) == 3
    assert "set devices.sensor_boards.gyro_sign.azimuth: +1 (it is -1)" in capsys.readouterr().err
    assert_disabled(twins)


def test_a_sign_key_of_zero_is_refused_naming_it(twins, capsys):
    assert main(["rig", "jog", "roll", *JOG, "--set", "devices.sensor_boards.encoder_sign.roll=0"]) == 2
    assert "devices.sensor_boards.encoder_sign.roll: expected 1 or -1, got 0" in capsys.readouterr().err
    assert twins == []


def test_the_pulses_keep_the_axis_within_its_travel_window_from_limits_deg(twins, capsys, monkeypatch):
    """Pitch limited to ±0.4°: the window is ±0.1° (a quarter). A 20 % pulse would go far beyond it
    in the pulse's time: it is commanded only while the axis is inside the window, or outside and
    pushed back towards it (the second pulse, begun in the first one's coast)."""
    from arssp_hil.runtime.backend import CanIO

    collect, send, cycles = CanIO.collect, CanIO.send_voltages, []

    def recording(self, cycle):
        sample = collect(self, cycle)
        cycles.append([float(sample.encoder_rad[1]), 0.0])
        return sample

    def sending(self, u_V, targets=None):
        cycles[-1][1] = float(u_V[1])
        send(self, u_V, targets)
    monkeypatch.setattr(CanIO, "collect", recording)
    monkeypatch.setattr(CanIO, "send_voltages", sending)
    assert main(["rig", "jog", "pitch", "--torque-limit", "20", "--seconds", "0.4",
                 "--set", "axes.pitch.limits_deg=[-0.4,0.4]"]) == 0
    capsys.readouterr()
    window = math.radians(0.1)
    commanded = [(angle, u) for angle, u in cycles if u]
    assert 0 < len(commanded) < 150  # of the two pulses' 200 cycles: both cut short
    for angle, u in commanded:
        assert abs(angle) < window or np.sign(angle) == -np.sign(u), (angle, u)
    assert_disabled(twins)


def test_a_motor_turning_against_its_command_names_the_drive_polarity():
    verdict = judge("azimuth", 0.24, -0.05, -0.05, 0.1)
    assert "flip the motor's direction at the drive" in verdict and "0x607E" in verdict
    assert judge("azimuth", 0.24, 0.05, 0.05, 0.1) == "ok"
    assert "did not move" in judge("azimuth", 0.24, 1e-6, 1e-6, 0.1)


@pytest.mark.parametrize("args, named", [
    (["pitch", "--torque-limit", "0"], "--torque-limit"),
    (["pitch", "--torque-limit", "150"], "--torque-limit"),
    (["pitch", "--torque-limit", "1", "--seconds", "0.001"], "--seconds"),
])
def test_bad_jog_arguments_are_one_line_and_exit_2(args, named, twins, capsys):
    assert main(["rig", "jog", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0]
    assert twins == []


def test_an_error_mid_jog_leaves_the_drives_disabled(twins, capsys, monkeypatch):
    from arssp_hil.errors import DeviceFault
    from arssp_hil.runtime.backend import CanIO

    send = CanIO.send_voltages
    sent = []

    def failing(self, u_V, targets=None):
        sent.append(u_V[1])
        if len(sent) == 50:
            raise DeviceFault("pitch drive: injected mid-jog")
        send(self, u_V, targets)
    monkeypatch.setattr(CanIO, "send_voltages", failing)
    assert main(["rig", "jog", "pitch", *JOG]) == 3
    assert sent[-1] > 0  # it failed while the pulse was commanded
    assert "injected mid-jog" in capsys.readouterr().err
    assert_disabled(twins)


def test_sigterm_mid_jog_stops_it_with_the_drives_disabled(twins, capsys, monkeypatch):
    import os
    import signal

    from arssp_hil.runtime.backend import CanIO

    send = CanIO.send_voltages
    calls = []
    before = signal.getsignal(signal.SIGTERM)

    def terminating(self, u_V, targets=None):
        calls.append(u_V[1])
        if len(calls) == 50:
            os.kill(os.getpid(), signal.SIGTERM)
        send(self, u_V, targets)
    monkeypatch.setattr(CanIO, "send_voltages", terminating)
    assert main(["rig", "jog", "pitch", *JOG]) == 3
    assert len(calls) < 100  # stopped at the signal, not at the jog's end
    assert "SIGTERM received" in capsys.readouterr().err
    assert_disabled(twins)
    assert signal.getsignal(signal.SIGTERM) is before  # the jog's handler is gone again


def test_jog_warns_about_lockstep_and_refuses_a_missing_channel_as_a_run_does(capsys):
    """An external profile whose CAN channel does not exist: the lockstep warning, then the refusal
    naming the channel and the `devices check` to run (exit 3), before anything is opened."""
    args = ["rig", "jog", "pitch", *JOG, "--profile", "vcan", "--pacing", "lockstep",
            "--set", "devices.can.actuators.channel=arsspnone0", "--set", "devices.can.sensors.channel=arsspnone1"]
    assert main(args) == 3
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("arssp-hil: warning: --pacing lockstep against devices on the wall clock")
    assert "devices not found, nothing was started" in err[1] and "arsspnone0" in err[1]
    assert "arssp-hil devices check --profile vcan" in err[1]
