"""The backend kinds and how a run stops when an external backend's devices are not there."""

import threading

import pytest

from arssp_hil.cli import main
from arssp_hil.profile import load_profile
from arssp_hil.runtime.presence import missing_can
from conftest import HAVE_VCAN


def test_lab_profile_with_nothing_connected_names_every_missing_device(tmp_path, capsys):
    """Refused before the run directory exists (exit 3: a device problem, one line); `devices check` says why."""
    code = main(["run", "pointing-accuracy", "--profile", "lab", "--quiet", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" not in err and not (tmp_path / "run").exists()
    assert err.count("\n") == 1  # one message
    for device in ("CAN channel socketcan:can0", "CAN channel socketcan:can1", "turntable /dev/ttyUSB0",
                   "autocollimator /dev/ttyUSB1", "arssp-hil devices check --profile lab"):
        assert device in err
    assert not [t.name for t in threading.enumerate() if t.name.startswith("Notifier")]
    why = " ".join(why for _, why in missing_can(load_profile("lab").data))   # devices check's details
    assert "amplifier nodes 1 (roll), 2 (pitch), 3 (azimuth)" in why
    assert "sensor boards 1 (roll), 2 (pitch), 3 (azimuth)" in why


@pytest.mark.skipif(HAVE_VCAN, reason="vcan0 exists here")
def test_vcan_profile_without_vcan_or_sim_serve_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))  # no `sim serve` state file there
    code = main(["run", "tracking", "--profile", "vcan", "--quiet", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" not in err and not (tmp_path / "run").exists()
    assert "CAN channel socketcan:vcan0" in err and "CAN channel socketcan:vcan1" in err
    assert "turntable" in err and "autocollimator" in err


def test_a_virtual_port_on_an_external_profile_is_a_profile_error(tmp_path, capsys):
    code = main(["run", "pointing-accuracy", "--profile", "lab", "--set", "devices.turntable.port=virtual",
                 "--quiet", "--out", str(tmp_path / "run")])
    assert code == 2 and "devices.turntable.port is 'virtual'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_faults_are_refused_on_an_external_backend(capsys):
    code = main(["run", "paper-sim", "--profile", "lab", "--fault", "board-mute:at_s=0.1", "--quiet",
                 "--out", "/nonexistent/never-written"])
    assert code == 2 and "external backend" in capsys.readouterr().err
