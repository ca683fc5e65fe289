"""`arssp-hil run` (external backend) against the independent CiA 402 drives (tests/peers/cia402_drive.py)
in another process over udp_multicast: the actuators on the peer's group with the standard object
map, the sensors on a group of their own where no board answers (a run that gets past its start-up
stops on the missing sensor frames, exit 3). paper-sim: no serial devices; roll and azimuth in CSP,
pitch in CST."""

from __future__ import annotations

import json
import subprocess
import sys

from peers.udp import unique_group


def run_args(peer, out, *sets: str) -> list[str]:
    """The command line of a short paper-sim run on `peer`'s drives, its run directory `out`."""
    group, port = unique_group()
    overrides = ["devices.amplifiers.object_map=cia402", "devices.amplifiers.mode=cst",
                 "devices.can.actuators.interface=udp_multicast", f"devices.can.actuators.channel={peer.group}",
                 f"devices.can.actuators.bus_kwargs={{port: {peer.port}}}",
                 "devices.can.actuators.bitrate=2000000",  # CSP's 8-byte PDOs on a 1 ms cycle
                 "devices.can.sensors.interface=udp_multicast", f"devices.can.sensors.channel={group}",
                 f"devices.can.sensors.bus_kwargs={{port: {port}}}",
                 "protocols.paper-sim.duration_s=0.3", "protocols.paper-sim.coupling_window_s=[0.2,0.3]", *sets]
    return [sys.executable, "-m", "arssp_hil", "run", "paper-sim", "--profile", "vcan", "--quiet",
            "--out", str(out), *(a for s in overrides for a in ("--set", s))]


def run_on(peer, tmp_path, *sets: str, timeout_s: float = 180.0):
    """Run to its end; (exit code, stderr, record.json or None)."""
    out = tmp_path / "run"
    proc = subprocess.run(run_args(peer, out, *sets), cwd=tmp_path, capture_output=True, text=True,
                          timeout=timeout_s)
    record = out / "record.json"
    return proc.returncode, proc.stderr, json.loads(record.read_text()) if record.exists() else None
