"""`arssp-hil rig jog` on the sim profile: each axis passes and the twins' drives end disabled and
NMT pre-operational; an encoder or gyro counting backwards on the board stops the jog (exit 3)
naming what to flip, the drives disabled just the same."""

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
    assert "not checked" in out and "pacing lockstep: 400 SYNCs" in out
    assert_disabled(twins)


def test_an_encoder_counting_backwards_stops_the_jog_naming_the_key(twins, capsys, monkeypatch):
    reversed_on_board(monkeypatch, "pitch", encoder=True)
    assert main(["rig", "jog", "pitch", *JOG]) == 3
    err = capsys.readouterr().err
    stopped = [line for line in err.splitlines() if line.startswith("arssp-hil: stopped:")]
    assert len(stopped) == 1
    assert "pitch encoder sign is reversed" in stopped[0]
    assert "devices.sensor_boards.encoder_sign.pitch" in stopped[0]
    assert_disabled(twins)


def test_a_gyro_reversed_against_its_encoder_stops_the_jog_naming_the_gyro(twins, capsys, monkeypatch):
    reversed_on_board(monkeypatch, "roll", gyro=True)
    assert main(["rig", "jog", "roll", *JOG]) == 3
    err = capsys.readouterr().err
    assert "roll gyro sign is reversed" in err and "devices.sensor_boards.gyro_sign.roll" in err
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
