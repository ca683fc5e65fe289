"""`arssp-hil devices check` on a profile of `sim serve`'s devices with no `sim serve` running: exit 3
and the command that serves them."""

from __future__ import annotations

import socket

from arssp_hil.cli import main


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return s.getsockname()[1]


def test_no_sim_serve_running_names_the_command_that_serves_the_devices(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))  # no other `sim serve`'s state file here
    ports = [_free_udp_port(), _free_udp_port()]
    profile = tmp_path / "mine.yaml"
    profile.write_text(f"""name: mine
extends: udp
devices:
  can:
    actuators: {{bus_kwargs: {{port: {ports[0]}}}}}
    sensors: {{bus_kwargs: {{port: {ports[1]}}}}}
  amplifiers: {{boot_timeout_s: 0.1}}
""")
    assert main(["devices", "check", "--profile", str(profile)]) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"start `arssp-hil sim serve --profile {profile}` in another terminal" in err

